# @package _global_
# The encoder objective, screened where the attention critic predicts worse than ppo's MLP (critic_shadow's table):
# att_ppo with bisim.coeff=1 (cell att_ppo_rn_bisim, docs/method.md#the-encoder-objective) against ppo, ppo with
# the last 2 batches reused and att_ppo (the defaults), all with reward normalisation, on Hopper, Walker2d,
# HalfCheetah, InvertedDoublePendulum, Pusher and InvertedPendulum, seeds 0-2: 6 x 4 x 3 = 72 runs.
# Give the update-to-data ratio that ratio_screen chose (conf/ratio/), the same for every cell:
#   python scripts/train.py -m experiment=bisim_screen hydra/launcher=local ratio=fpb500
# Run folders have fixed names and skip_complete is on: rerunning the same command resumes the sweep.
total_frames: 100000
skip_complete: true
hydra:
  sweeper:
    params:  # seed outermost: a sweep cut short has every task at the same seeds
      seed: range(3)
      env: hopper,walker2d,half_cheetah,inverted_double_pendulum,pusher,inverted_pendulum
      cell: ppo_rn,ppo_rn_reuse,att_ppo_rn,att_ppo_rn_bisim
  sweep:
    dir: multirun/bisim_screen
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/reuse${reuse.batches}_bisim${bisim.coeff}/fpb${frames_per_batch}/seed${seed}
