# @package _global_
# A cell of experiment=reuse_screen: att_ppo with reward normalisation and the residual critic, ppo's MLP
# corrected by attention over its residuals at the memory's states (docs/method.md#the-residual-critic).
defaults:
  - override /variant: att_ppo
reward_norm: true
residual_critic: true
