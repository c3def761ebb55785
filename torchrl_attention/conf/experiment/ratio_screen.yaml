# @package _global_
# The update-to-data ratio as an axis: ppo and att_ppo (the defaults), reward normalisation on (cells ppo_rn and
# att_ppo_rn), at 1,000 and 500 frames per iteration with the same 320 gradient steps per iteration as the
# thesis's 2,000 (conf/ratio/: frames_per_batch, optim.epochs, num_envs, eval/checkpoint cadence per 20,000
# frames), the memory's capacity unchanged (6,000 transitions), on the nine tasks, seeds 0-2: 9 x 2 x 2 x 3 = 108
# runs. The 2,000-frame ratio is ratio=fpb2000 (thesis9's protocol); ratio=fpb250 is the next step down.
# Run folders have fixed names and skip_complete is on: rerunning the same command after an interruption skips
# the finished runs and continues the partial ones from their last checkpoint.
#   python scripts/train.py -m experiment=ratio_screen hydra/launcher=local
#   python scripts/train.py -m experiment=ratio_screen hydra/launcher=local cell=ppo_rn   # ppo only
# One ratio for all tasks is chosen by ppo's aggregate (IQM of normalised AUC), not per task.
total_frames: 100000
skip_complete: true
hydra:
  sweeper:
    params:  # seed outermost: a sweep cut short has every task at the same seeds
      seed: range(3)
      ratio: fpb1000,fpb500
      env: hopper,walker2d,half_cheetah,ant,humanoid,reacher,pusher,inverted_double_pendulum,inverted_pendulum
      cell: ppo_rn,att_ppo_rn
  sweep:
    dir: multirun/ratio_screen
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/fpb${frames_per_batch}/seed${seed}
