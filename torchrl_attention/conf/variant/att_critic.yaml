# Attention critic (thesis 4.4) + TorchRL GAE.
name: att_critic
memory_capacity: ${memory_capacity}
memory_terminal_capacity: ${memory_terminal_capacity}
encoder:
  _target_: torchrl_attention.encoder.make_encoder
  _partial_: true
  embed_dim: 16
  num_cells: [64, 64]
  init: default            # default (PyTorch's) | orthogonal (gain sqrt(2), every layer)
critic:
  _target_: torchrl_attention.critic.AttentionValueOperator
  _partial_: true
  temperature: ${critic_temperature}   # conf/critic_temperature/: fixed | learned | calibrated
  empty_memory: constant   # first batch: constant (0) | batch_returns (leave-one-out over its own returns)
  memory_sample: ${memory_sample}   # keys per minibatch step (a random subset of the memory) | null: all
  kernel: ${critic_kernel}   # conf/critic_kernel/: rbf (logits beta*exp(-beta_ker d^2)) | gaussian (-beta*beta_ker*d^2)
  compile: ${compile}   # the minibatch step through torch.compile(fullgraph=True) | false: eager
estimator:
  _target_: torchrl.objectives.value.GAE
  _partial_: true
