# @package _global_
# A cell of experiment=temperature_screen (issue #25): att_ppo with reward normalisation and no temperature
# to set: the critic's beta calibrated per query to 64 effective keys (gaussian kernel, as
# att_ppo_rn_calibrated) and attention-GAE's beta_ret calibrated per call to 8 effective successors
# (docs/temperatures.md, designs 3 and 4). beta_critic and beta_ret are unused.
defaults:
  - override /variant: att_ppo
reward_norm: true
critic_kernel: gaussian
critic_target_keys: 64
ret_target_keys: 8
