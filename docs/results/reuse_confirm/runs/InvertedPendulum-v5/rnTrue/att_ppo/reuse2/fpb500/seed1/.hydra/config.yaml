env:
  name: InvertedPendulum-v5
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
    temperature: ${critic_temperature}
    empty_memory: constant
    memory_sample: ${memory_sample}
    kernel: ${critic_kernel}
    compile: ${compile}
  estimator:
    _target_: torchrl_attention.estimator.AttentionGAE
    _partial_: true
    ret_temperature: ${ret_temperature}
    recursion: implicit
    kernel: ${ret_kernel}
logger:
  backend: csv
seed: 1
device: cpu
threads: 1
total_frames: 100000
frames_per_batch: 500
num_envs: 4
gamma: 0.99
lmbda: 0.95
reward_norm: true
memory_capacity: 6000
memory_terminal_capacity: 0
critic_temperature:
  _target_: torchrl_attention.temperature.FixedTemperature
  beta: 10.0
ret_temperature:
  _target_: torchrl_attention.temperature.FixedTemperature
  beta: 100.0
beta_ker: 1.0
memory_sample: 1500
critic_kernel:
  _target_: torchrl_attention.kernel.RBFKernel
  beta_ker: ${beta_ker}
ret_kernel:
  _target_: torchrl_attention.kernel.RBFKernel
  beta_ker: ${beta_ker}
compile: false
residual_critic: false
shadow_critic: false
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
reuse:
  batches: 2
  clip_epsilon: null
  adapt_lr: true
  adapt_factor: 0.03
eval_every: 40
eval_episodes: 5
checkpoint_every: 40
resume: null
skip_complete: true
progress: auto
