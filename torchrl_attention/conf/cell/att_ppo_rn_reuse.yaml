# @package _global_
# A cell of experiment=reuse_screen: att_ppo with reward normalisation, the last 2 batches in the policy update,
# their advantages the memory rows' of attention-GAE's solve (docs/reuse.md).
defaults:
  - override /variant: att_ppo
reward_norm: true
reuse:
  batches: 2
