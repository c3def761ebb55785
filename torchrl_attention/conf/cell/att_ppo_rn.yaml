# @package _global_
# One cell of experiment=thesis9: variant att_ppo with reward normalisation on.
defaults:
  - override /variant: att_ppo
reward_norm: true
