"""torchrl_attention.configs' cases: a PPOTrainer from TorchRL's config entrypoint, the attention parts selected in YAML.

Not collected with the suite: importing TorchRL's trainer configs fills Hydra's global ConfigStore
(its ``logger/csv`` among them), which then clashes with the training app's own ``logger/csv.yaml``
in the same process. ``tests/test_configs.py`` runs these, and the module's doctest, in a fresh
interpreter."""

import textwrap

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from hydra.utils import instantiate

import torchrl.trainers.algorithms.configs  # noqa: F401  (TorchRL's groups)
from pipeline import watch_trainer
from torchrl_attention import AttentionGAE, AttentionMemory, AttentionValueOperator
from torchrl_attention.configs import (AttentionEncoderConfig, AttentionGAEConfig, AttentionMemoryConfig,
                                       AttentionValueConfig, CalibratedTemperatureConfig, FixedTemperatureConfig,
                                       GaussianKernelConfig, LearnedTemperatureConfig, RBFKernelConfig,
                                       make_attention_ppo_trainer, make_memory)
from torchrl_attention.kernel import GaussianKernel, RBFKernel
from torchrl_attention.hooks import AttentionMemoryHook

FRAMES_PER_BATCH, ITERATIONS = 200, 3
YAML = """
defaults:
  - env@training_env: gym
  - model@models.policy_model: tanh_normal
  - network@networks.policy_network: mlp
  - network@networks.encoder: attention_encoder
  - model@models.value_model: attention_value
  - memory@memory: attention
  - value@estimator: attention_gae
  - collector@data_collector: sync
  - replay_buffer@replay_buffer: base
  - storage@storage: lazy_tensor
  - sampler@sampler: without_replacement
  - writer@writer: round_robin
  - trainer@trainer: attention_ppo
  - optimizer@optimizer: adam
  - loss@loss: ppo
  - temperature@models.value_model.temperature: learned
  - temperature@estimator.ret_temperature: fixed   # after the parts they go in
  - kernel@models.value_model.kernel: gaussian
  - _self_

networks:
  policy_network: {out_features: 2, in_features: 4, num_cells: [32, 32]}
  encoder: {obs_dim: 4}
models:
  policy_model:
    return_log_prob: true
    in_keys: [observation]
    param_keys: [loc, scale]
    out_keys: [action]
    network: ${networks.policy_network}
    low: -3.0
    high: 3.0
  value_model: {encoder: "${networks.encoder}", temperature: {beta: 3.0}, kernel: {beta_ker: 0.5}}
memory: {capacity: 600}
estimator: {ret_temperature: {beta: 50.0}}
training_env: {env_name: InvertedPendulum-v5, double_to_float: true}
storage: {max_size: 200, device: cpu, ndim: 1}
replay_buffer: {storage: "${storage}", sampler: "${sampler}", writer: "${writer}", batch_size: 64}
loss: {actor_network: "${models.policy_model}", loss_critic_type: l2}
data_collector: {create_env_fn: "${training_env}", policy: "${models.policy_model}", total_frames: 600, frames_per_batch: 200,
                 auto_register_policy_transforms: true}
optimizer: {lr: 0.0003}
trainer:
  collector: ${data_collector}
  optimizer: ${optimizer}
  replay_buffer: ${replay_buffer}
  loss_module: ${loss}
  memory: ${memory}
  critic: ${models.value_model}
  estimator: ${estimator}
  logger: null
  total_frames: 600
  save_trainer_file: null
  optim_steps_per_batch: null
  num_epochs: 2
  progress_bar: false
  enable_logging: false
  seed: 0
"""


def test_the_attention_configs_are_stored_beside_torchrls():
    repo = ConfigStore.instance().repo
    for group, name in (("network", "attention_encoder"), ("memory", "attention"), ("model", "attention_value"),
                        ("value", "attention_gae"), ("trainer", "attention_ppo"), ("trainer", "ppo"),
                        ("temperature", "fixed"), ("temperature", "learned"), ("temperature", "calibrated"),
                        ("kernel", "rbf"), ("kernel", "gaussian"),
                        ("value", "gae")):
        assert f"{name}.yaml" in repo[group], (group, name)


def test_the_memory_config_sets_its_keys_by_set_keys():
    memory = instantiate(AttentionMemoryConfig(capacity=10, keys={"observation": "obs_n", "reward": "r"}))
    assert isinstance(memory, AttentionMemory) and memory.capacity == 10
    assert (memory.tensor_keys.observation, memory.tensor_keys.reward) == ("obs_n", "r")
    assert instantiate(AttentionMemoryConfig(capacity=10)).tensor_keys == AttentionMemory(10).tensor_keys
    with pytest.raises(ValueError, match="'pixel' is not a key of the memory"):
        make_memory(capacity=10, keys={"pixel": "x"})


def test_the_parts_build_from_their_dataclasses_and_share_one_memory():
    memory = instantiate(AttentionMemoryConfig(capacity=100, terminal_capacity=20))
    critic = instantiate(AttentionValueConfig(encoder=AttentionEncoderConfig(obs_dim=3, embed_dim=8),
                                              temperature=FixedTemperatureConfig(beta=5.0)), memory=memory)
    estimator = instantiate(AttentionGAEConfig(gamma=0.9, lmbda=0.5, ret_temperature=FixedTemperatureConfig(beta=50.0)),
                            value_network=critic)
    assert isinstance(memory, AttentionMemory) and (memory.capacity, memory.terminal_capacity) == (100, 20)
    assert isinstance(critic, AttentionValueOperator) and critic.memory is memory and critic.beta == 5.0
    assert critic.encoder(torch.zeros(1, 3)).shape == (1, 8)
    assert isinstance(estimator, AttentionGAE) and estimator.memory is memory
    assert (estimator.gamma, estimator.lmbda, estimator.beta_ret) == (0.9, 0.5, 50.0)
    # the other temperatures, selected the same way
    learned = instantiate(AttentionValueConfig(encoder=AttentionEncoderConfig(obs_dim=3),
                                               temperature=LearnedTemperatureConfig(beta=2.0)), memory=memory)
    assert learned.learn_beta and learned.beta == pytest.approx(2.0)
    calibrated = instantiate(AttentionGAEConfig(ret_temperature=CalibratedTemperatureConfig(effective_keys=8)),
                             value_network=critic)
    assert calibrated.effective_keys == 8.0 and calibrated.ret_temperature.max_rows == 512
    # the kernels: None is rbf at beta_ker 1, the others selected as the temperatures are
    assert critic.kernel == RBFKernel(1.0) and estimator.kernel == RBFKernel(1.0)
    gaussian = instantiate(AttentionValueConfig(encoder=AttentionEncoderConfig(obs_dim=3),
                                                kernel=GaussianKernelConfig(beta_ker=0.5)), memory=memory)
    wide = instantiate(AttentionGAEConfig(kernel=RBFKernelConfig(beta_ker=0.3)), value_network=gaussian)
    assert gaussian.kernel == GaussianKernel(0.5) and gaussian.beta_ker == 0.5
    assert wide.kernel == RBFKernel(0.3) and wide.beta_ker == 0.3


def test_the_trainer_factory_names_a_missing_node_and_a_gae_of_its_own():
    with pytest.raises(ValueError, match="trainer=attention_ppo needs its critic node"):
        make_attention_ppo_trainer(memory={}, critic=None, estimator={}, loss_module={})
    with pytest.raises(ValueError, match="builds its gae from its estimator node: leave gae null"):
        make_attention_ppo_trainer(memory={}, critic={}, estimator={}, loss_module={}, gae={"gamma": 0.9})
    with pytest.raises(ValueError, match="add_gae must be true"):
        make_attention_ppo_trainer(memory={}, critic={}, estimator={}, loss_module={}, add_gae=False)


@pytest.mark.filterwarnings("ignore:.*is an experimental/prototype feature:UserWarning",
                            "ignore:The '(optimizer|post_loss)' hook stage will be replaced:FutureWarning")
def test_a_ppo_trainer_from_torchrls_entrypoint_trains_att_ppo(tmp_path):
    from torchrl.trainers.algorithms import PPOTrainer
    from torchrl.trainers.algorithms.configs.entrypoint import instantiate_trainer

    (tmp_path / "config.yaml").write_text(textwrap.dedent(YAML))
    with initialize_config_dir(config_dir=str(tmp_path), version_base="1.3"):
        cfg = compose("config")
    torch.manual_seed(0)
    trainer = instantiate_trainer(cfg)
    assert isinstance(trainer, PPOTrainer)
    (hook,) = [m for m in trainer._modules.values() if isinstance(m, AttentionMemoryHook)]
    memory, critic = hook.memory, trainer.loss_module.critic_network
    assert isinstance(critic, AttentionValueOperator) and critic.memory is memory and memory.capacity == 600
    estimator = trainer._modules["value_estimator"].value_estimator
    assert isinstance(estimator, AttentionGAE) and estimator.memory is memory and estimator.beta_ret == 50.0
    assert critic.learn_beta and critic.beta == pytest.approx(3.0)  # the temperatures the YAML selected
    assert critic.kernel == GaussianKernel(0.5) and estimator.kernel == RBFKernel(1.0)  # and the kernel

    seen, sizes = watch_trainer(trainer, estimator, critic, memory)
    trainer.train()
    assert sizes == [FRAMES_PER_BATCH, 2 * FRAMES_PER_BATCH, 3 * FRAMES_PER_BATCH]
    assert [n for n, _, _ in seen] == [0, 0, 200, 200, 400, 400]
    assert all(same for _, same, _ in seen) and not any(gae for n, _, gae in seen if n)
