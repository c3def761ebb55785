# @package _global_
# reuse_screen's best design confirmed: att_ppo with the last 2 batches reused in the policy update, and ppo with
# them (its baseline: a gain both get is reuse's, not attention's), on the nine tasks, reward normalisation on and
# off, seeds 0-4, at 500 frames per iteration (ratio_screen's choice): 9 x 4 x 5 = 180 runs. Without reuse the
# two are ratio_screen's runs at the same ratio and seeds (experiment=ratio_screen ratio=fpb500 'seed=range(5)'
# cell=ppo_rn,att_ppo_rn,ppo_raw,att_ppo_raw).
# Run folders have fixed names and skip_complete is on: rerunning the same command resumes the sweep.
#   python scripts/train.py -m experiment=reuse_confirm hydra/launcher=local
total_frames: 100000
skip_complete: true
hydra:
  sweeper:
    params:  # seed outermost: a sweep cut short has every task at the same seeds
      seed: range(5)
      ratio: fpb500
      env: hopper,walker2d,half_cheetah,ant,humanoid,reacher,pusher,inverted_double_pendulum,inverted_pendulum
      cell: ppo_rn_reuse,att_ppo_rn_reuse,ppo_raw_reuse,att_ppo_raw_reuse
  sweep:
    dir: multirun/reuse_confirm
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/reuse${reuse.batches}/fpb${frames_per_batch}/seed${seed}
