# Attention-Augmented PPO (thesis Algorithm 1): attention critic + attention-GAE.
defaults:
  - att_critic
  - _self_
name: att_ppo
estimator:
  _target_: torchrl_attention.estimator.AttentionGAE
  _partial_: true
  ret_temperature: ${ret_temperature}   # conf/ret_temperature/: fixed | calibrated
  recursion: implicit
  kernel: ${ret_kernel}   # conf/ret_kernel/: rbf (beta_ret * k) | gaussian (-beta_ret * beta_ker * d^2)
