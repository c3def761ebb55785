# @package _global_
# A cell of experiment=temperature_screen: att_ppo with reward normalisation, the critic's
# beta calibrated per query to 64 effective keys of the memory (perplexity calibration, the gaussian
# kernel: the well-conditioned pair; docs/temperatures.md, design 3).
defaults:
  - override /variant: att_ppo
  - override /critic_temperature: calibrated
  - override /critic_kernel: gaussian
reward_norm: true
critic_temperature:
  effective_keys: 64
