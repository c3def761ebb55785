# @package _global_
# A cell of experiment=temperature_confirm: att_ppo_rn_learned_ret on raw rewards (reward
# normalisation off): the critic's beta learned from beta_critic, beta_ret calibrated per call to 8
# effective successors (docs/temperatures.md, designs 1 and 4).
defaults:
  - override /variant: att_ppo
reward_norm: false
learn_beta_critic: true
ret_target_keys: 8
