# @package _global_
# A cell of experiment=temperature_screen: att_ppo with reward normalisation, the critic's
# beta learned (log-parameterised, trained by the critic loss: docs/temperatures.md, design 1), starting
# at critic_temperature.beta.
defaults:
  - override /variant: att_ppo
  - override /critic_temperature: learned
reward_norm: true
