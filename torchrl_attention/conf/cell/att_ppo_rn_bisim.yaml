# @package _global_
# A cell of experiment=bisim_screen: att_ppo with reward normalisation and the encoder objective, the attention
# critic's embedding distances regressed onto a sampled on-policy bisimulation metric (docs/method.md#the-encoder-objective).
defaults:
  - override /variant: att_ppo
reward_norm: true
bisim:
  coeff: 1.0
