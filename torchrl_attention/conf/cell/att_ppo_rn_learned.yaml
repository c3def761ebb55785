# @package _global_
# A cell of experiment=temperature_screen: att_ppo with reward normalisation, the critic's
# beta learned (log-parameterised, trained by the critic loss: docs/temperatures.md, design 1), starting
# at beta_critic.
defaults:
  - override /variant: att_ppo
reward_norm: true
learn_beta_critic: true
