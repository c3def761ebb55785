# Baseline PPO: MLP critic + TorchRL GAE.
name: ppo
critic:
  _target_: torchrl_attention.training.networks.make_mlp_critic
  _partial_: true
  num_cells: ${network.num_cells}
estimator:
  _target_: torchrl.objectives.value.GAE
  _partial_: true
