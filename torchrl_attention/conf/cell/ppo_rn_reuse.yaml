# @package _global_
# A cell of experiment=reuse_screen: ppo with reward normalisation, the last 2 batches in the policy update
# (GePPO's clip, its band 0.2 * 2 / 4 = 0.1; docs/reuse.md): the baseline of att_ppo with reuse.
defaults:
  - override /variant: ppo
reward_norm: true
reuse:
  batches: 2
