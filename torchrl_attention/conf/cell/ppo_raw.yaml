# @package _global_
# One cell of experiment=thesis9: variant ppo on raw rewards (reward normalisation off).
defaults:
  - override /variant: ppo
reward_norm: false
