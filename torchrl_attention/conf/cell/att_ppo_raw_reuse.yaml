# @package _global_
# A cell of experiment=reuse_confirm: att_ppo on raw rewards (reward normalisation off), the last 2 batches in
# the policy update, their advantages the memory rows' of attention-GAE's solve (docs/reuse.md).
defaults:
  - override /variant: att_ppo
reward_norm: false
reuse:
  batches: 2
