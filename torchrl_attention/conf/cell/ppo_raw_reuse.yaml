# @package _global_
# A cell of experiment=reuse_confirm: ppo on raw rewards (reward normalisation off), the last 2 batches in the
# policy update (docs/reuse.md): the baseline of att_ppo_raw_reuse.
defaults:
  - override /variant: ppo
reward_norm: false
reuse:
  batches: 2
