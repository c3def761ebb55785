# @package _global_
# A first look for a 2-core laptop with the local launcher (two jobs at a time; measured with an earlier commit
# on an earlier session's machine: 2.4 core-hours, ~75 min; the attention variants have got ~1.2x faster since,
# and a slower CPU, an EPYC of the first Zen generation, took ~3.5x longer per run):
# the two inverted pendulums (the thesis's strongest claims) x {ppo, att_critic, att_ppo} x seeds 0-2,
# reward normalisation off and on, at the thesis budget. 2 x 3 x 2 x 3 = 36 runs.
#   python scripts/train.py -m experiment=quick hydra/launcher=local
total_frames: 100000
frames_per_batch: 2000
memory_sample: null  # the exact critic (the whole memory), as this preset's committed runs were made
hydra:
  sweeper:
    params:
      env: inverted_pendulum,inverted_double_pendulum
      variant: ppo,att_critic,att_ppo
      reward_norm: false,true
      seed: range(3)
  sweep:
    dir: multirun/quick/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/seed${seed}
