env:
  name: Reacher-v5
variant:
  name: att_ppo
  memory_capacity: ${memory_capacity}
  memory_terminal_capacity: ${memory_terminal_capacity}
  encoder:
    _target_: torchrl_attention.encoder.make_encoder
    _partial_: true
    embed_dim: 16
    num_cells:
    - 64
    - 64
    init: default
  critic:
    _target_: torchrl_attention.critic.AttentionValueOperator
    _partial_: true
    beta: ${beta_critic}
    beta_ker: ${beta_ker}
    empty_memory: constant
    memory_sample: ${memory_sample}
    learn_beta: ${learn_beta_critic}
    kernel: ${critic_kernel}
    target_keys: ${critic_target_keys}
  estimator:
    _target_: torchrl_attention.estimator.AttentionGAE
    _partial_: true
    beta_ret: ${beta_ret}
    beta_ker: ${beta_ker}
    recursion: implicit
    kernel: ${ret_kernel}
    target_keys: ${ret_target_keys}
logger:
  backend: csv
seed: 4
device: cpu
threads: 1
total_frames: 100000
frames_per_batch: 500
num_envs: 4
gamma: 0.99
lmbda: 0.95
reward_norm: false
memory_capacity: 6000
memory_terminal_capacity: 0
beta_critic: 10.0
beta_ret: 100.0
beta_ker: 1.0
memory_sample: 1500
learn_beta_critic: false
critic_kernel: rbf
critic_target_keys: null
ret_kernel: rbf
ret_target_keys: null
obs_norm_warmup: 1000
obs_norm: frozen
obs_clip: null
network:
  num_cells:
  - 64
  - 64
optim:
  lr: 0.0003
  eps: 1.0e-05
  max_grad_norm: 0.5
  clip_grad: per_module
  epochs: 40
  minibatch_size: 64
loss:
  clip_epsilon: 0.2
  entropy_coeff: 0.0
  critic_coeff: 0.5
  loss_critic_type: l2
  normalize_advantage: true
eval_every: 40
eval_episodes: 5
checkpoint_every: 40
resume: null
skip_complete: true
progress: auto
