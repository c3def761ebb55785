# Attention-Augmented PPO (thesis Algorithm 1): attention critic + attention-GAE.
defaults:
  - att_critic
  - _self_
name: att_ppo
estimator:
  _target_: torchrl_attention.estimator.AttentionGAE
  _partial_: true
  beta_ret: 100.0
  beta_ker: ${variant.critic.beta_ker}
  recursion: implicit
