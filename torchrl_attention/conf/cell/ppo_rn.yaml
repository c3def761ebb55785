# @package _global_
# One cell of experiment=thesis9: variant ppo with reward normalisation on.
defaults:
  - override /variant: ppo
reward_norm: true
