# @package _global_
# A cell of experiment=temperature_screen: att_ppo with reward normalisation, both temperatures
# from the data: the critic's beta learned (as att_ppo_rn_learned, starting at critic_temperature.beta)
# and attention-GAE's beta_ret calibrated per call to 8 effective successors (docs/temperatures.md,
# designs 1 and 4).
defaults:
  - override /variant: att_ppo
  - override /critic_temperature: learned
  - override /ret_temperature: calibrated
reward_norm: true
ret_temperature:
  effective_keys: 8
