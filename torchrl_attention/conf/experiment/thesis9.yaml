# @package _global_
# The thesis's nine tasks x seeds 0-4 x five (variant, reward_norm) cells, 100k frames in batches of 2,000:
# reward normalisation on for ppo, att_critic and att_ppo, off for ppo and att_ppo (conf/cell/: each cell
# picks its variant and sets reward_norm, so the five are one sweep axis). 9 x 5 x 5 = 225 runs.
# Run folders have fixed names and skip_complete is on: rerunning the same command after an interruption
# skips the finished runs and continues the partial ones from their last checkpoint.
#   python scripts/train.py -m experiment=thesis9 hydra/launcher=local
# Tasks run in this order, the seven the project had never run first (the pendulums are in experiment=quick).
total_frames: 100000
frames_per_batch: 2000
memory_sample: null  # the exact critic (the whole memory), as this preset's committed runs were made
skip_complete: true
hydra:
  sweeper:
    params:
      env: hopper,walker2d,half_cheetah,ant,humanoid,reacher,pusher,inverted_double_pendulum,inverted_pendulum
      cell: ppo_rn,att_critic_rn,att_ppo_rn,ppo_raw,att_ppo_raw
      seed: range(5)
  sweep:
    dir: multirun/thesis9
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/seed${seed}
