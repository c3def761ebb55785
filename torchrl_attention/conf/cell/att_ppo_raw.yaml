# @package _global_
# One cell of experiment=thesis9: variant att_ppo on raw rewards (reward normalisation off).
defaults:
  - override /variant: att_ppo
reward_norm: false
