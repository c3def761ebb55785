# @package _global_
# A cell of experiment=temperature_screen: att_ppo with reward normalisation, both temperatures
# from the data: the critic's beta learned (as att_ppo_rn_learned, starting at beta_critic) and
# attention-GAE's beta_ret calibrated per call to 8 effective successors (docs/temperatures.md, designs 1
# and 4; beta_ret is unused).
defaults:
  - override /variant: att_ppo
reward_norm: true
learn_beta_critic: true
ret_target_keys: 8
