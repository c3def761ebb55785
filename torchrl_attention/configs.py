"""The attention parts as TorchRL trainer configs: dataclasses with ``_target_``, in Hydra's ConfigStore.

TorchRL 0.15 configures its trainers from Hydra config dataclasses
(:mod:`torchrl.trainers.algorithms.configs`, registered in the ConfigStore under groups such as
``model``, ``network``, ``value``, ``loss`` and ``trainer``) and builds them with
:func:`torchrl.trainers.algorithms.configs.entrypoint.instantiate_trainer`.  Importing this module
stores the attention parts beside TorchRL's:

=================  =========================  ==============================================
group              name                       builds
=================  =========================  ==============================================
``network``        ``attention_encoder``      :func:`~torchrl_attention.make_encoder`
``temperature``    ``fixed``, ``learned``,    :mod:`~torchrl_attention.temperature`'s objects (the critic's
                   ``calibrated``             ``temperature``, attention-GAE's ``ret_temperature``)
``kernel``         ``rbf``, ``gaussian``      :mod:`~torchrl_attention.kernel`'s objects (the critic's and
                                              attention-GAE's ``kernel``)
``memory``         ``attention``              :class:`~torchrl_attention.AttentionMemory`
``model``          ``attention_value``        :class:`~torchrl_attention.AttentionValueOperator`
``value``          ``attention_gae``          :class:`~torchrl_attention.AttentionGAE`
``trainer``        ``attention_ppo``          TorchRL's ``PPOTrainer`` with the three above
=================  =========================  ==============================================

The critic, its estimator and the memory's store must share one memory and one critic, which
Hydra's instantiation (a new object per config node) cannot do by interpolation.  So
``trainer=attention_ppo`` builds them itself, in order, from its ``memory``, ``critic`` and
``estimator`` nodes: the memory, the critic over it (also the loss's ``critic_network``),
attention-GAE over that critic (the trainer's ``gae``), and the memory's store after each
update (:class:`~torchrl_attention.hooks.AttentionMemoryHook`, appended to ``hooks``); every other
field is ``PPOTrainerConfig``'s and goes to TorchRL's own factory.

Importing this module imports TorchRL's trainer configs, which fill Hydra's global ConfigStore
(``logger/csv`` among them). The training app (``torchrl-attention-train``) is another Hydra app
whose ``logger`` group has files of the same names, so the two are composed in separate
processes: the app never imports this module.

Examples:
    The parts as dataclasses (a TorchRL YAML selects them as ``model@models.value_model:
    attention_value`` and so on):

    >>> from hydra.utils import instantiate
    >>> memory = instantiate(AttentionMemoryConfig(capacity=1000))
    >>> critic = instantiate(AttentionValueConfig(encoder=AttentionEncoderConfig(obs_dim=4)), memory=memory)
    >>> estimator = instantiate(AttentionGAEConfig(), value_network=critic)
    >>> type(critic).__name__, estimator.memory is memory, estimator.beta_ret
    ('AttentionValueOperator', True, 100.0)
    >>> learned = instantiate(AttentionValueConfig(encoder=AttentionEncoderConfig(obs_dim=4),
    ...                                            temperature=LearnedTemperatureConfig(beta=3.0)), memory=memory)
    >>> learned.learn_beta, round(learned.beta, 4)
    (True, 3.0)
    >>> gaussian = instantiate(AttentionValueConfig(encoder=AttentionEncoderConfig(obs_dim=4),
    ...                                             kernel=GaussianKernelConfig(beta_ker=0.5)), memory=memory)
    >>> gaussian.kernel
    GaussianKernel(beta_ker=0.5)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from torchrl.trainers.algorithms.configs.common import ConfigBase
from torchrl.trainers.algorithms.configs.trainers import PPOTrainerConfig


@dataclass
class AttentionEncoderConfig(ConfigBase):
    """:func:`~torchrl_attention.make_encoder`: the encoder phi, an MLP ``obs_dim -> embed_dim``."""

    obs_dim: int = 0
    embed_dim: int = 16
    num_cells: list[int] = field(default_factory=lambda: [64, 64])
    init: str = "default"
    _target_: str = "torchrl_attention.make_encoder"

    def __post_init__(self) -> None:
        pass


@dataclass
class FixedTemperatureConfig(ConfigBase):
    """:class:`~torchrl_attention.temperature.FixedTemperature`: one beta."""

    beta: float = 10.0
    _target_: str = "torchrl_attention.temperature.FixedTemperature"

    def __post_init__(self) -> None:
        pass


@dataclass
class LearnedTemperatureConfig(ConfigBase):
    """:class:`~torchrl_attention.temperature.LearnedTemperature`: ``exp(log_beta)``, trained by the critic
    loss from ``beta`` (the critic's only)."""

    beta: float = 10.0
    _target_: str = "torchrl_attention.temperature.LearnedTemperature"

    def __post_init__(self) -> None:
        pass


@dataclass
class CalibratedTemperatureConfig(ConfigBase):
    """:class:`~torchrl_attention.temperature.CalibratedTemperature`: beta from the data, ``effective_keys``
    effective keys (per query for the critic, one scalar over ``max_rows`` rows for attention-GAE)."""

    effective_keys: float = 64.0
    max_rows: int = 512
    _target_: str = "torchrl_attention.temperature.CalibratedTemperature"

    def __post_init__(self) -> None:
        pass


@dataclass
class RBFKernelConfig(ConfigBase):
    """:class:`~torchrl_attention.kernel.RBFKernel`: the thesis's kernel, logits ``beta * exp(-beta_ker d^2)``."""

    beta_ker: float = 1.0
    _target_: str = "torchrl_attention.kernel.RBFKernel"

    def __post_init__(self) -> None:
        pass


@dataclass
class GaussianKernelConfig(ConfigBase):
    """:class:`~torchrl_attention.kernel.GaussianKernel`: logits ``-beta * beta_ker * d^2``."""

    beta_ker: float = 1.0
    _target_: str = "torchrl_attention.kernel.GaussianKernel"

    def __post_init__(self) -> None:
        pass


@dataclass
class AttentionMemoryConfig(ConfigBase):
    """:class:`~torchrl_attention.AttentionMemory`: the N most recent transitions."""

    capacity: int = 6000
    terminal_capacity: int = 0
    keys: Any = None  # the memory's key names, as its set_keys takes them ({observation: pixels}); None: the defaults
    device: Any = "cpu"
    _target_: str = "torchrl_attention.configs.make_memory"

    def __post_init__(self) -> None:
        pass


@dataclass
class AttentionValueConfig(ConfigBase):
    """:class:`~torchrl_attention.AttentionValueOperator`: V(s) attended over the memory (``memory``
    is left ``None`` here and given when built: ``trainer=attention_ppo`` passes its own)."""

    encoder: Any = None
    memory: Any = None
    temperature: Any = None  # a temperature node (group ``temperature``); None: fixed at 10
    kernel: Any = None  # a kernel node (group ``kernel``); None: rbf at beta_ker 1
    in_keys: Any = None
    empty_value: float = 0.0
    empty_memory: str = "constant"
    memory_sample: int | None = None
    _target_: str = "torchrl_attention.AttentionValueOperator"

    def __post_init__(self) -> None:
        pass


@dataclass
class AttentionGAEConfig(ConfigBase):
    """:class:`~torchrl_attention.AttentionGAE`: attention-GAE over the critic's memory and the batch
    (``value_network`` is given when built: ``trainer=attention_ppo`` passes its critic)."""

    gamma: float = 0.99
    lmbda: float = 0.95
    value_network: Any = None
    ret_temperature: Any = None  # a temperature node (``fixed`` or ``calibrated``); None: fixed at 100
    kernel: Any = None  # a kernel node (group ``kernel``); None: rbf at beta_ker 1
    recursion: str = "implicit"
    average_gae: bool = False
    _target_: str = "torchrl_attention.AttentionGAE"

    def __post_init__(self) -> None:
        pass


@dataclass
class AttentionPPOTrainerConfig(PPOTrainerConfig):
    """TorchRL's ``PPOTrainerConfig`` whose critic, estimator and memory are the attention parts.

    ``memory``, ``critic`` and ``estimator`` are the nodes of :class:`AttentionMemoryConfig`,
    :class:`AttentionValueConfig` and :class:`AttentionGAEConfig`; the loss (``loss_module``) gets
    the attention critic as its ``critic_network`` (its own critic node, if any, is not built).
    """

    memory: Any = None
    critic: Any = None
    estimator: Any = None
    _recursive_: bool = False  # the factory builds the shared parts in order, then the rest
    _target_: str = "torchrl_attention.configs.make_attention_ppo_trainer"


def make_memory(*, capacity: int, terminal_capacity: int = 0, keys=None, device="cpu"):
    """The factory of :class:`AttentionMemoryConfig`: the memory, then its key names by ``set_keys``.

    Args:
        capacity, terminal_capacity, device: :class:`~torchrl_attention.AttentionMemory`'s.
        keys: a mapping of ``set_keys``'s names to keys (``{"observation": "pixels"}``), or ``None``.

    Returns:
        The memory, empty.

    Examples:
        >>> make_memory(capacity=10, keys={"observation": "pixels"}).tensor_keys.observation
        'pixels'
    """
    from torchrl_attention.memory import AttentionMemory

    memory = AttentionMemory(capacity, terminal_capacity=terminal_capacity, device=device)
    if keys:
        memory.set_keys(**dict(keys))
    return memory


def make_attention_ppo_trainer(*, memory, critic, estimator, loss_module, **kwargs):
    """The factory of :class:`AttentionPPOTrainerConfig` (``trainer=attention_ppo``).

    Args:
        memory: the memory's config node.
        critic: the critic's config node (its ``memory`` is this memory).
        estimator: attention-GAE's config node (its ``value_network`` is this critic).
        loss_module: the loss's config node (its ``critic_network`` is this critic).
        **kwargs: every other ``PPOTrainerConfig`` field, built as TorchRL builds them.

    Returns:
        TorchRL's ``PPOTrainer``, its ``gae`` the attention estimator and the memory's store among
        its hooks.
    """
    from hydra.utils import instantiate
    from omegaconf import DictConfig, ListConfig
    from torchrl.trainers.algorithms.configs.trainers import _make_ppo_trainer

    from torchrl_attention.hooks import AttentionMemoryHook

    for name, node in (("memory", memory), ("critic", critic), ("estimator", estimator), ("loss_module", loss_module)):
        if node is None:
            raise ValueError(f"trainer=attention_ppo needs its {name} node (got None)")
    if kwargs.pop("gae", None) is not None:
        raise ValueError("trainer=attention_ppo builds its gae from its estimator node: leave gae null")
    if not kwargs.get("add_gae", True):
        raise ValueError("trainer=attention_ppo estimates with attention-GAE: add_gae must be true")
    memory = instantiate(memory)
    critic = instantiate(critic, memory=memory)
    gae = instantiate(estimator, value_network=critic)
    loss = instantiate(loss_module, critic_network=critic)
    kwargs.pop("critic_network", None)  # the loss's critic is the attention critic
    rest = {k: instantiate(v) if isinstance(v, (DictConfig, ListConfig)) else v for k, v in kwargs.items()}
    hooks = list(rest.pop("hooks", None) or []) + [AttentionMemoryHook(memory)]
    return _make_ppo_trainer(loss_module=loss, gae=gae, hooks=hooks, **rest)


def register_configs() -> None:
    """Store the attention configs in Hydra's ConfigStore (done when this module is imported)."""
    cs = ConfigStore.instance()
    cs.store(group="network", name="attention_encoder", node=AttentionEncoderConfig)
    cs.store(group="temperature", name="fixed", node=FixedTemperatureConfig)
    cs.store(group="temperature", name="learned", node=LearnedTemperatureConfig)
    cs.store(group="temperature", name="calibrated", node=CalibratedTemperatureConfig)
    cs.store(group="kernel", name="rbf", node=RBFKernelConfig)
    cs.store(group="kernel", name="gaussian", node=GaussianKernelConfig)
    cs.store(group="memory", name="attention", node=AttentionMemoryConfig)
    cs.store(group="model", name="attention_value", node=AttentionValueConfig)
    cs.store(group="value", name="attention_gae", node=AttentionGAEConfig)
    cs.store(group="trainer", name="attention_ppo", node=AttentionPPOTrainerConfig)


register_configs()
