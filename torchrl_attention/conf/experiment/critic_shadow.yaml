# @package _global_
# Where ppo loses data: ppo and att_ppo (cells ppo_rn, att_ppo_rn, the defaults, reward normalisation on) with
# shadow_critic=true, the other kind of critic trained beside each run's own on the same minibatches and value
# targets, both critics' held-out explained variance logged (against the value targets and against the Monte
# Carlo returns of the episodes that end in the batch). The shadow changes nothing the run computes, so each
# run's own columns are those of the same run without it. Nine tasks, seeds 0-2, at the thesis protocol:
# 9 x 2 x 3 = 54 runs; add ratio=fpb500 (the ratio ratio_screen chose) for the second protocol.
# Run folders have fixed names and skip_complete is on: rerunning the same command resumes the sweep.
#   python scripts/train.py -m experiment=critic_shadow hydra/launcher=local
#   python scripts/train.py -m experiment=critic_shadow hydra/launcher=local ratio=fpb500
# Table: python -m torchrl_attention.experiments critic_table multirun/critic_shadow --out <dir> (attention minus
# MLP, held out, over the iterations at frames 20,000-60,000).
total_frames: 100000
shadow_critic: true
skip_complete: true
hydra:
  sweeper:
    params:  # seed outermost: a sweep cut short has every task at the same seeds
      seed: range(3)
      env: hopper,walker2d,half_cheetah,ant,humanoid,reacher,pusher,inverted_double_pendulum,inverted_pendulum
      cell: ppo_rn,att_ppo_rn
  sweep:
    dir: multirun/critic_shadow
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/fpb${frames_per_batch}/seed${seed}
