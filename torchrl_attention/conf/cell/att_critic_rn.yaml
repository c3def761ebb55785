# @package _global_
# One cell of experiment=thesis9: variant att_critic with reward normalisation on.
defaults:
  - override /variant: att_critic
reward_norm: true
