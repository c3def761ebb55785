# @package _global_
# A cell of experiment=temperature_confirm: att_ppo_rn_learned_ret on raw rewards (reward
# normalisation off): the critic's beta learned (from critic_temperature.beta), beta_ret calibrated per
# call to 8 effective successors (docs/temperatures.md, designs 1 and 4).
defaults:
  - override /variant: att_ppo
  - override /critic_temperature: learned
  - override /ret_temperature: calibrated
reward_norm: false
ret_temperature:
  effective_keys: 8
