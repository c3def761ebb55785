# @package _global_
# A cell of experiment=temperature_screen: att_ppo with reward normalisation, the critic's
# kernel gaussian (logits -beta * beta_ker * d^2, sharpness not capped by beta: the encoder's scale
# sets the bandwidth; docs/temperatures.md, design 2). beta_ret and attention-GAE's kernel as the thesis's.
defaults:
  - override /variant: att_ppo
  - override /critic_kernel: gaussian
reward_norm: true
