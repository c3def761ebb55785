# @package _global_
# Attention where ppo's critic is already good, screened: the memory in the policy update (ppo and att_ppo with
# the last 2 batches reused, GePPO's clip: docs/reuse.md) and the residual critic (an MLP corrected by attention
# over its residuals), against ppo and att_ppo (the defaults), all with reward normalisation, on Hopper,
# Walker2d, HalfCheetah, InvertedDoublePendulum, Pusher and InvertedPendulum, seeds 0-2: 6 x 5 x 3 = 90 runs.
# Give the update-to-data ratio that ratio_screen chooses (conf/ratio/), the same for every cell:
#   python scripts/train.py -m experiment=reuse_screen hydra/launcher=local ratio=fpb500
# ppo with reuse is att_ppo with reuse's baseline: a gain both get is reuse's, not attention's.
# Run folders have fixed names and skip_complete is on: rerunning the same command resumes the sweep.
total_frames: 100000
skip_complete: true
hydra:
  sweeper:
    params:  # seed outermost: a sweep cut short has every task at the same seeds
      seed: range(3)
      env: hopper,walker2d,half_cheetah,inverted_double_pendulum,pusher,inverted_pendulum
      cell: ppo_rn,ppo_rn_reuse,att_ppo_rn,att_ppo_rn_reuse,att_ppo_rn_residual
  sweep:
    dir: multirun/reuse_screen
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/reuse${reuse.batches}_residual${residual_critic}/fpb${frames_per_batch}/seed${seed}
