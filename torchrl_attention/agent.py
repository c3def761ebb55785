"""Assembly of an Attention-Augmented PPO agent from a config.

This is the floor that builds, from a Hydra/OmegaConf config (``conf/``), the
objects ``scripts/train.py`` runs: the MuJoCo environment with its transforms,
the actor, the critic of the variant (MLP or attention), its value estimator
(TorchRL ``GAE`` or ``AttentionGAE``), the ``ClipPPOLoss``, the optimiser and
the ``Collector``. A test or a notebook builds the same agent with
:func:`make_agent` without the script.

Three variants (``cfg.variant``):

- ``ppo``: MLP critic + TorchRL GAE (the baseline);
- ``att_critic``: attention critic + TorchRL GAE;
- ``att_ppo``: attention critic + ``AttentionGAE`` (thesis Algorithm 1).

Design choices that matter for speed (the CPU target of the project):

- the environment is a gymnasium *synchronous* vector env of ``num_envs``
  copies inside one :class:`~torchrl.envs.GymEnv` (one collector step = many
  env steps, no worker processes, so a sweep's worker process can run it);
- the collector's policy is the actor only: the critic (MLP or attention) is
  never called while acting, the estimator values the whole batch at once;
- observation normalisation statistics are measured once on a warm-up of
  random actions and then frozen, so a state stored in the attention memory
  and the same state queried later are normalised (and embedded) alike
  (SPEC, third rule of the attention critic).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs import (
    ClipTransform,
    Compose,
    DoubleToFloat,
    ExplorationType,
    GymEnv,
    ObservationNorm,
    RewardSum,
    StepCounter,
    TransformedEnv,
)
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss

from torchrl_attention.obs_norm import RunningObservationNorm
from torchrl_attention.reward_norm import RewardScaler

__all__ = [
    "Agent",
    "SyncGymEnv",
    "VARIANTS",
    "make_agent",
    "mark_segment_ends",
    "finished_episode_returns",
    "evaluate",
    "max_episode_steps",
    "make_env",
    "make_actor",
    "make_mlp_critic",
    "observation_stats",
    "validate_config",
    "seed_everything",
    "adam_step_ratio",
    "clip_gradients",
    "estimate",
    "GRAD_CLIP_MODES",
    "OBS_NORM_MODES",
]

#: ``optim.clip_grad``: clip the actor's and the critic's gradients each to ``max_grad_norm``
#: on its own (thesis Algorithm 1, lines 10-11: two updates), or all of them together.
GRAD_CLIP_MODES = ("per_module", "joint")

#: ``obs_norm``: statistics fixed after the warm-up (in the env), or updated after every
#: iteration (in the networks, raw observations stored: :mod:`torchrl_attention.obs_norm`).
OBS_NORM_MODES = ("frozen", "running")

#: The variants of the thesis experiments and what each one needs.
VARIANTS = ("ppo", "att_critic", "att_ppo")

# Floor of the observation-normalisation scale: a coordinate that barely moves
# during the warm-up (a contact force at rest, say) is not blown up later.
_MIN_OBS_SCALE = 1e-2


class SyncGymEnv(GymEnv):
    """A :class:`~torchrl.envs.GymEnv` whose ``num_envs`` copies step in-process.

    ``GymEnv(..., num_envs=n)`` builds a gymnasium ``AsyncVectorEnv`` (one
    worker process per copy); for MuJoCo tasks of a few microseconds per step
    the inter-process traffic costs more than the physics, and a sweep job must
    not start worker processes of its own. This subclass builds a
    ``SyncVectorEnv`` instead, with gymnasium's ``AutoresetMode.DISABLED`` (the
    mode TorchRL prefers: TorchRL resets finished copies itself, and the true
    final observation of a truncated episode is kept).

    Examples:
        >>> env = SyncGymEnv("InvertedPendulum-v5", num_envs=2)
        >>> env.batch_size
        torch.Size([2])
        >>> env.close()
    """

    def _async_env(self, *args: Any, **kwargs: Any) -> gym.vector.VectorEnv:
        return gym.vector.SyncVectorEnv(
            *args, autoreset_mode=gym.vector.AutoresetMode.DISABLED, **kwargs
        )


@dataclass
class Agent:
    """Everything a training loop needs, built by :func:`make_agent`.

    Attributes:
        env: the training environment (``[num_envs]`` batch, transforms applied).
        eval_env: a separate environment for deterministic evaluation, with the
            same frozen observation normalisation.
        actor: the stochastic policy (the collector's policy).
        critic: the variant's value operator (writes ``"state_value"``).
        estimator: the variant's value estimator (``GAE`` or ``AttentionGAE``).
        loss: ``ClipPPOLoss`` over ``actor`` and ``critic``.
        optimizer: Adam over the loss parameters (actor and critic / encoder).
        collector: ``torchrl.collectors.Collector`` over ``env`` and ``actor``.
        obs_norm: the observation normalisation: the environment's frozen
            ``ObservationNorm`` (``obs_norm=frozen``), or the networks' shared
            :class:`RunningObservationNorm` (``obs_norm=running``: raw observations
            in the env and the memory; call its ``update`` after each optimise phase).
        eval_obs_norm: the evaluation environment's (the same module when running).
        memory: the attention memory (``None`` for ``ppo``).
        encoder: the attention encoder (``None`` for ``ppo``).
        reward_scaler: a :class:`RewardScaler` when ``reward_norm`` is on.
    """

    env: TransformedEnv
    eval_env: TransformedEnv
    actor: ProbabilisticActor
    critic: nn.Module
    estimator: Any
    loss: ClipPPOLoss
    optimizer: torch.optim.Optimizer
    collector: Collector
    obs_norm: nn.Module
    eval_obs_norm: nn.Module
    memory: Any = None
    encoder: nn.Module | None = None
    reward_scaler: RewardScaler | None = None

    def close(self) -> None:
        """Shut the collector and both environments down."""
        self.collector.shutdown()
        for env in (self.env, self.eval_env):
            if not env.is_closed:
                env.close()


# --------------------------------------------------------------- validation
def validate_config(cfg: DictConfig) -> None:
    """Check a training config before anything is built; raise one clear error.

    Args:
        cfg (DictConfig): the composed training config (``conf/config.yaml``).

    Raises:
        ValueError: naming the offending key: unknown environment id or variant,
            ``frames_per_batch`` larger than ``total_frames`` or not a multiple
            of ``num_envs``, a memory capacity smaller than ``frames_per_batch``
            for an attention variant, a non-positive beta, and the like.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> cfg = OmegaConf.create({"env": {"name": "InvertedPendulum-v5"},
        ...     "variant": {"name": "ppo"}, "total_frames": 100, "frames_per_batch": 200,
        ...     "num_envs": 8})
        >>> validate_config(cfg)
        Traceback (most recent call last):
        ...
        ValueError: frames_per_batch=200 must not exceed total_frames=100
    """
    name = OmegaConf.select(cfg, "env.name")
    if name not in gym.registry:
        # the same id but for case, else the newest version of the same task
        same = [k for k in gym.registry if k.lower() == str(name).lower()]
        close = same or sorted((k for k in gym.registry
                                if k.split("-")[0].lower() == str(name).split("-")[0].lower()),
                               key=lambda k: (len(k), k))[-1:]
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"env.name={name!r} is not a registered gymnasium environment{hint}")
    variant = OmegaConf.select(cfg, "variant.name")
    if variant not in VARIANTS:
        raise ValueError(f"variant.name={variant!r} is not one of {list(VARIANTS)}")
    for key in ("total_frames", "frames_per_batch", "num_envs"):
        value = OmegaConf.select(cfg, key)
        if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
            raise ValueError(f"{key}={value!r} must be a positive int")
    if cfg.frames_per_batch > cfg.total_frames:
        raise ValueError(
            f"frames_per_batch={cfg.frames_per_batch} must not exceed total_frames={cfg.total_frames}"
        )
    if cfg.frames_per_batch % cfg.num_envs:
        raise ValueError(
            f"frames_per_batch={cfg.frames_per_batch} must be a multiple of num_envs={cfg.num_envs}"
        )
    for key in ("gamma", "lmbda"):
        value = OmegaConf.select(cfg, key)
        if value is not None and not 0.0 <= value <= 1.0:
            raise ValueError(f"{key}={value!r} must be in [0, 1]")
    for key in ("beta_critic", "beta_ret", "beta_ker", "variant.critic.beta",
                "variant.critic.beta_ker", "variant.estimator.beta_ret", "variant.estimator.beta_ker"):
        value = OmegaConf.select(cfg, key)
        if value is not None and not value > 0:
            raise ValueError(f"{key}={value!r} must be positive")
    if variant != "ppo":
        capacity = OmegaConf.select(cfg, "variant.memory_capacity")
        if not isinstance(capacity, int) or capacity < cfg.frames_per_batch:
            raise ValueError(
                f"memory_capacity={capacity!r} must be an int >= "
                f"frames_per_batch={cfg.frames_per_batch} for variant {variant!r}"
            )
    for key in ("eval_every", "checkpoint_every"):
        value = OmegaConf.select(cfg, key)
        if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 0):
            raise ValueError(f"{key}={value!r} must be an int >= 0 (0: never)")
    obs_clip = OmegaConf.select(cfg, "obs_clip")
    if obs_clip is not None and (isinstance(obs_clip, bool) or not isinstance(obs_clip, (int, float))
                                 or not obs_clip > 0):
        raise ValueError(f"obs_clip={obs_clip!r} must be a positive number or null (no clipping)")
    for key in ("eval_episodes", "obs_norm_warmup"):
        value = OmegaConf.select(cfg, key)
        if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value <= 0):
            raise ValueError(f"{key}={value!r} must be a positive int")
    obs_norm = OmegaConf.select(cfg, "obs_norm")
    if obs_norm is not None and obs_norm not in OBS_NORM_MODES:
        raise ValueError(f"obs_norm={obs_norm!r} is not one of {list(OBS_NORM_MODES)}")
    reward_norm = OmegaConf.select(cfg, "reward_norm")
    if reward_norm is not None and not isinstance(reward_norm, bool):
        raise ValueError(f"reward_norm={reward_norm!r} must be true or false")
    device = OmegaConf.select(cfg, "device")
    if device is not None:
        try:
            device = torch.device(device)
        except (RuntimeError, TypeError) as err:
            raise ValueError(f"device={cfg.device!r} is not a torch device ({err})") from None
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device={cfg.device!r}: CUDA is not available on this machine")
    optim = OmegaConf.select(cfg, "optim")
    if optim is not None:
        for key in ("epochs", "minibatch_size"):
            value = optim.get(key)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise ValueError(f"optim.{key}={value!r} must be a positive int")
        clip = optim.get("clip_grad")
        if clip is not None and clip not in GRAD_CLIP_MODES:
            raise ValueError(f"optim.clip_grad={clip!r} is not one of {list(GRAD_CLIP_MODES)}")
        if optim.minibatch_size > cfg.frames_per_batch:
            raise ValueError(
                f"optim.minibatch_size={optim.minibatch_size} must not exceed "
                f"frames_per_batch={cfg.frames_per_batch}"
            )
    # the remaining keys: each absent key is skipped, each present one checked for type and range
    from torchrl_attention.progress import MODES as progress_modes

    for key, ok, rule in _KEY_RULES + (("progress", lambda v: v in progress_modes,
                                        f"is not one of {list(progress_modes)}"),):
        value = OmegaConf.select(cfg, key)
        if value is not None and not ok(value):
            raise ValueError(f"{key}={value!r} {rule}")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_positive(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


#: (key, check, what the value must be): keys whose bad values would otherwise fail deep inside a run
_KEY_RULES = (
    ("seed", _is_int, "must be an int"),
    ("threads", lambda v: _is_int(v) and v > 0, "must be a positive int"),
    ("optim.lr", _is_positive, "must be a positive number"),
    ("optim.eps", _is_positive, "must be a positive number"),
    ("optim.max_grad_norm", _is_positive, "must be a positive number"),
    ("loss.clip_epsilon", _is_positive, "must be a positive number"),
    ("loss.critic_coeff", lambda v: _is_positive(v) or v == 0, "must be a number >= 0"),
    ("loss.loss_critic_type", lambda v: v in ("l1", "l2", "smooth_l1"), "is not one of ['l1', 'l2', 'smooth_l1']"),
    ("network.num_cells", lambda v: len(v) > 0 and all(_is_int(c) and c > 0 for c in v),
     "must be a non-empty list of positive ints"),
    ("variant.encoder.embed_dim", lambda v: _is_int(v) and v > 0, "must be a positive int"),
    ("variant.encoder.init", lambda v: v in ("default", "orthogonal"), "is not one of ['default', 'orthogonal']"),
)


def seed_everything(seed: int) -> None:
    """Seed Python's, NumPy's and torch's global generators.

    Examples:
        >>> seed_everything(3); a = torch.rand(1)
        >>> seed_everything(3); bool(torch.equal(a, torch.rand(1)))
        True
    """
    import random

    import numpy as np

    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


# --------------------------------------------------------------- environment
def make_env(
    env_name: str,
    *,
    num_envs: int,
    seed: int,
    device: str | torch.device = "cpu",
    obs_loc: torch.Tensor | None = None,
    obs_scale: torch.Tensor | None = None,
    obs_clip: float | None = None,
) -> TransformedEnv:
    """A seeded MuJoCo environment with the training transforms.

    Transforms: ``DoubleToFloat`` (MuJoCo observations are float64),
    ``StepCounter`` (``"step_count"``), ``RewardSum`` (``"episode_reward"``, the
    raw undiscounted return of the running episode), and, when ``obs_loc`` and
    ``obs_scale`` are given, ``ObservationNorm`` with those fixed statistics,
    followed, when ``obs_clip`` is given, by a clamp of the normalised
    observation to ``[-obs_clip, obs_clip]``.

    Args:
        env_name (str): a gymnasium id, e.g. ``"InvertedPendulum-v5"``.

    Keyword Args:
        num_envs (int): copies stepped together (batch size ``[num_envs]``).
        seed (int): seed of the copies (gymnasium seeds copy ``i`` with ``seed + i``).
        device: where the env's tensors live.
        obs_loc, obs_scale (Tensor, optional): normalisation statistics.
        obs_clip (float, optional): bound of the normalised observation (no clamp if None).

    Returns:
        The :class:`~torchrl.envs.TransformedEnv`.

    Examples:
        >>> env = make_env("InvertedPendulum-v5", num_envs=2, seed=0)
        >>> td = env.rollout(3)
        >>> td.batch_size, td["observation"].dtype
        (torch.Size([2, 3]), torch.float32)
        >>> env.close()
    """
    base = SyncGymEnv(env_name, num_envs=num_envs, device=device)
    transforms = [DoubleToFloat(), StepCounter(), RewardSum()]
    if obs_loc is not None:
        transforms.append(
            ObservationNorm(
                loc=obs_loc.to(device), scale=obs_scale.to(device),
                in_keys=["observation"], standard_normal=True,
            )
        )
        if obs_clip is not None:
            transforms.append(ClipTransform(in_keys=["observation"], low=-obs_clip, high=obs_clip))
    env = TransformedEnv(base, Compose(*transforms))
    env.set_seed(seed)
    return env


@torch.no_grad()
def observation_stats(env: TransformedEnv, frames: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and standard deviation of the observations under random actions.

    Args:
        env: an environment without observation normalisation.
        frames (int): how many frames (over all copies) the warm-up runs.

    Returns:
        ``(loc, scale)``, each of the observation's shape; ``scale`` is floored
        at ``1e-2`` so a coordinate that is constant during the warm-up is not
        blown up later.

    Examples:
        >>> env = make_env("InvertedPendulum-v5", num_envs=2, seed=0)
        >>> loc, scale = observation_stats(env, 100)
        >>> loc.shape, bool((scale >= 1e-2).all())
        (torch.Size([4]), True)
        >>> env.close()
    """
    steps = max(1, math.ceil(frames / max(1, env.batch_size.numel())))
    rollout = env.rollout(steps, break_when_any_done=False)
    obs = rollout["observation"].reshape(-1, rollout["observation"].shape[-1])
    return obs.mean(0), obs.std(0).clamp_min(_MIN_OBS_SCALE)


# --------------------------------------------------------------- networks
def _orthogonal_init(module: nn.Module, last_gain: float) -> None:
    """SB3 / CleanRL initialisation: orthogonal weights, zero biases."""
    linears = [m for m in module.modules() if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linears):
        gain = last_gain if i == len(linears) - 1 else math.sqrt(2.0)
        nn.init.orthogonal_(layer.weight, gain=gain)
        nn.init.zeros_(layer.bias)


def make_actor(obs_dim: int, action_spec: Any, *, num_cells: tuple[int, ...] = (64, 64),
               preprocess: nn.Module | None = None) -> ProbabilisticActor:
    """Gaussian MLP policy with a state-independent scale (SB3 / CleanRL style).

    ``observation -> MLP(tanh) -> loc``; ``scale = exp(log_std)`` with
    ``log_std`` a free parameter initialised at 0; the action is an
    :class:`~torchrl.modules.IndependentNormal` sample (not squashed: MuJoCo
    clamps controls to their range, as SB3 clips them). The log-probability is
    written under the key ``ClipPPOLoss`` reads. ``preprocess`` (a
    :class:`~torchrl_attention.obs_norm.RunningObservationNorm`, say) runs first.

    Examples:
        >>> from torchrl.data import Bounded
        >>> actor = make_actor(3, Bounded(-1, 1, shape=(2,)))
        >>> from tensordict import TensorDict
        >>> td = actor(TensorDict({"observation": torch.zeros(5, 3)}, [5]))
        >>> td["action"].shape
        torch.Size([5, 2])
    """
    action_dim = action_spec.shape[-1]
    net = MLP(in_features=obs_dim, out_features=action_dim, num_cells=list(num_cells),
              activation_class=nn.Tanh)
    _orthogonal_init(net, last_gain=0.01)
    layers = [net, AddStateIndependentNormalScale(action_dim, scale_mapping="exp")]
    module = TensorDictModule(
        nn.Sequential(*([preprocess] if preprocess is not None else []), *layers),
        in_keys=["observation"], out_keys=["loc", "scale"],
    )
    return ProbabilisticActor(
        module, in_keys=["loc", "scale"], spec=action_spec,
        distribution_class=IndependentNormal, return_log_prob=True,
        default_interaction_type=ExplorationType.RANDOM,
    )


def make_mlp_critic(obs_dim: int, *, num_cells: tuple[int, ...] = (64, 64),
                    preprocess: nn.Module | None = None) -> ValueOperator:
    """The ``ppo`` critic: ``observation -> [preprocess] -> MLP(tanh) -> "state_value"``.

    Examples:
        >>> from tensordict import TensorDict
        >>> critic = make_mlp_critic(3)
        >>> critic(TensorDict({"observation": torch.zeros(5, 3)}, [5]))["state_value"].shape
        torch.Size([5, 1])
    """
    net = MLP(in_features=obs_dim, out_features=1, num_cells=list(num_cells),
              activation_class=nn.Tanh)
    _orthogonal_init(net, last_gain=1.0)
    return ValueOperator(nn.Sequential(preprocess, net) if preprocess is not None else net,
                         in_keys=["observation"])


def _critic_and_estimator(cfg: DictConfig, obs_dim: int, device: torch.device,
                          preprocess: nn.Module | None = None):
    """The variant's critic, estimator, memory and encoder (``preprocess``: a first layer)."""
    from hydra.utils import instantiate

    variant = cfg.variant
    if variant.name == "ppo":
        critic = instantiate(variant.critic)(obs_dim, preprocess=preprocess)
        estimator = instantiate(variant.estimator)(
            gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=critic
        )
        return critic.to(device), estimator, None, None
    from torchrl_attention.memory import AttentionMemory

    memory = AttentionMemory(variant.memory_capacity, device=device)
    encoder = instantiate(variant.encoder)(obs_dim)
    if preprocess is not None:
        encoder = nn.Sequential(preprocess, encoder)
    encoder = encoder.to(device)
    critic = instantiate(variant.critic)(encoder, memory)
    estimator_kwargs = {}
    if variant.estimator.get("_target_", "").endswith("AttentionGAE"):
        estimator_kwargs = {"memory": memory, "encoder": encoder}
    estimator = instantiate(variant.estimator)(
        gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=critic, **estimator_kwargs
    )
    return critic, estimator, memory, encoder


# --------------------------------------------------------------- the agent
def _observation_norm(env: TransformedEnv) -> ObservationNorm:
    """The ``ObservationNorm`` among ``env``'s transforms."""
    return next(t for t in env.transform if isinstance(t, ObservationNorm))


def make_agent(cfg: DictConfig) -> Agent:
    """Build the whole agent of a training config, seeded by ``cfg.seed``.

    Order (it fixes what the seed reproduces): validate, seed the global
    generators, build and seed the environment, measure and freeze the
    observation statistics on ``cfg.obs_norm_warmup`` frames of random actions,
    build the networks, the loss and the optimiser, and last the collector over
    the seeded environment.

    Args:
        cfg (DictConfig): a composed ``conf/config.yaml``.

    Returns:
        :class:`Agent`.
    """
    validate_config(cfg)
    seed_everything(cfg.seed)
    device = torch.device(cfg.device)
    env_name = cfg.env.name
    warmup = make_env(env_name, num_envs=cfg.num_envs, seed=cfg.seed, device=device)
    loc, scale = observation_stats(warmup, cfg.obs_norm_warmup)
    warmup.close()
    obs_clip = cfg.get("obs_clip")
    if cfg.get("obs_norm", "frozen") == "frozen":  # the env normalises; the memory stores normalised
        norm = {"obs_loc": loc, "obs_scale": scale, "obs_clip": obs_clip}
        normalizer = None
    else:  # raw observations everywhere; the networks normalise with the running statistics
        norm = {}
        normalizer = RunningObservationNorm(loc, scale, count=cfg.obs_norm_warmup, clip=obs_clip).to(device)
    env = make_env(env_name, num_envs=cfg.num_envs, seed=cfg.seed, device=device, **norm)
    eval_env = make_env(env_name, num_envs=cfg.eval_episodes, seed=cfg.seed + 10_000,
                        device=device, **norm)
    obs_dim = env.observation_spec["observation"].shape[-1]
    num_cells = tuple(cfg.network.num_cells)

    actor = make_actor(obs_dim, env.action_spec, num_cells=num_cells, preprocess=normalizer).to(device)
    critic, estimator, memory, encoder = _critic_and_estimator(cfg, obs_dim, device, normalizer)
    loss = ClipPPOLoss(
        actor, critic,
        clip_epsilon=cfg.loss.clip_epsilon,
        entropy_bonus=True,
        entropy_coeff=cfg.loss.entropy_coeff,
        critic_coeff=cfg.loss.critic_coeff,
        loss_critic_type=cfg.loss.loss_critic_type,
        normalize_advantage=cfg.loss.normalize_advantage,
        functional=False,
        log_explained_variance=False,
    )
    # one Adam, one parameter group per module (Adam is per parameter, so this is the same as
    # Algorithm 1's two optimisers); fused: one kernel per step, no per-tensor loop
    groups = [list(actor.parameters()), list(critic.parameters())]
    if {id(p) for g in groups for p in g} != {id(p) for p in loss.parameters()}:
        raise RuntimeError("the loss's parameters are not exactly the actor's and the critic's")
    optimizer = torch.optim.Adam(
        [{"params": groups[0], "name": "actor"}, {"params": groups[1], "name": "critic"}],
        lr=cfg.optim.lr, eps=cfg.optim.eps, fused=True,
    )
    reward_scaler = (
        RewardScaler(cfg.num_envs, gamma=cfg.gamma).to(device) if cfg.reward_norm else None
    )
    collector = Collector(
        env, actor,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=-1,
        device=device,
        exploration_type=ExplorationType.RANDOM,
        trust_policy=True,
        track_traj_ids=False,
        auto_register_policy_transforms=False,
    )
    return Agent(
        env=env, eval_env=eval_env, actor=actor, critic=critic, estimator=estimator,
        loss=loss, optimizer=optimizer, collector=collector,
        obs_norm=normalizer if normalizer is not None else _observation_norm(env),
        eval_obs_norm=normalizer if normalizer is not None else _observation_norm(eval_env),
        memory=memory, encoder=encoder,
        reward_scaler=reward_scaler,
    )


# --------------------------------------------------------------- loop pieces
def estimate(agent: Agent, batch: TensorDictBase) -> TensorDictBase:
    """The estimate phase: scale the rewards (``reward_norm``), end the segments, run the estimator.

    Order matters: the reward scaler reads ``("next", "done")`` *before*
    :func:`mark_segment_ends` sets it at the batch end, so its running
    discounted return is reset at episode ends only and runs on across
    batches; the estimator then sees every row's last step as a segment end.

    Args:
        agent: the :class:`Agent` (its ``reward_scaler`` may be ``None``).
        batch: a collected ``[num_envs, T]`` batch.

    Returns:
        ``batch``, with scaled rewards and ``"advantage"``, ``"value_target"``
        and ``"state_value"`` written in place.
    """
    if agent.reward_scaler is not None:
        batch.set(("next", "reward"),
                  agent.reward_scaler(batch.get(("next", "reward")), batch.get(("next", "done"))))
    mark_segment_ends(batch)
    with torch.no_grad():
        agent.estimator(batch)
    return batch


@torch.no_grad()
def adam_step_ratio(optimizer: torch.optim.Adam) -> torch.Tensor:
    """Adam's latest step of each parameter group, relative to the learning rate.

    Per element, Adam moves a parameter by ``lr * m_hat / (sqrt(v_hat) + eps)``; this returns,
    per group, the mean over its elements of ``|m_hat| / (sqrt(v_hat) + eps)``. A ratio near 1
    is a full step of ``lr``; a ratio far below 1 means the gradient's sign keeps changing, or
    that ``sqrt(v_hat)`` is small next to ``eps`` (gradients scaled down by a clip).

    Returns:
        ``[len(param_groups)]`` ratios (0 for a group not stepped yet).

    Examples:
        >>> w = torch.nn.Parameter(torch.zeros(3))
        >>> opt = torch.optim.Adam([w], lr=0.1, eps=1e-5)
        >>> w.grad = torch.full((3,), 1e-6); opt.step()
        >>> round(adam_step_ratio(opt).item(), 3)  # a gradient far below eps: a tenth of a step
        0.091
    """
    out = []
    for group in optimizer.param_groups:
        beta1, beta2 = group["betas"]
        total, count = 0.0, 0
        for p in group["params"]:
            state = optimizer.state.get(p, {})
            if "step" not in state:
                continue
            t = float(state["step"])
            m_hat = state["exp_avg"] / (1 - beta1 ** t)
            v_hat = state["exp_avg_sq"] / (1 - beta2 ** t)
            total += float((m_hat.abs() / (v_hat.sqrt() + group["eps"])).sum())
            count += p.numel()
        out.append(total / count if count else 0.0)
    return torch.tensor(out)


def clip_gradients(groups: list[list[torch.Tensor]], max_norm: float, *, per_module: bool) -> torch.Tensor:
    """Clip gradients in place to ``max_norm``, per group or over all; return each group's norm.

    Args:
        groups: lists of parameters (here: the actor's, the critic's).
        max_norm: the bound of the gradient norm.

    Keyword Args:
        per_module: clip each group on its own (one group's large gradient
            does not shrink another's step) or all groups as one vector (the
            ``clip_grad_norm_`` of all parameters).

    Returns:
        The ``[len(groups)]`` gradient norms before clipping.

    Examples:
        >>> a, b = torch.zeros(2, requires_grad=True), torch.zeros(1, requires_grad=True)
        >>> a.grad, b.grad = torch.tensor([3.0, 4.0]), torch.tensor([0.1])
        >>> clip_gradients([[a], [b]], 1.0, per_module=True)
        tensor([5.0000, 0.1000])
        >>> a.grad, b.grad
        (tensor([0.6000, 0.8000]), tensor([0.1000]))
    """
    with_grad = [[p for p in g if p.grad is not None] for g in groups]
    norms = torch.stack([
        torch.nn.utils.get_total_norm([p.grad for p in g]) if g else torch.zeros(()) for g in with_grad
    ])
    if per_module:
        for g, norm in zip(with_grad, norms):
            if g:
                torch.nn.utils.clip_grads_with_norm_(g, max_norm, norm)
    else:
        flat = [p for g in with_grad for p in g]
        torch.nn.utils.clip_grads_with_norm_(flat, max_norm, torch.nn.utils.get_total_norm([p.grad for p in flat]))
    return norms


def finished_episode_returns(batch: TensorDictBase) -> torch.Tensor:
    """Undiscounted (raw-reward) returns of the episodes that end in ``batch``.

    Reads ``("next", "episode_reward")`` (``RewardSum``) at the steps where
    ``("next", "done")`` is set; an episode that began in an earlier batch
    counts in full.

    Examples:
        >>> from tensordict import TensorDict
        >>> batch = TensorDict({"next": {
        ...     "episode_reward": torch.tensor([[1.0], [2.0], [1.0]]),
        ...     "done": torch.tensor([[False], [True], [False]])}}, [3])
        >>> finished_episode_returns(batch)
        tensor([2.])
    """
    done = batch.get(("next", "done"))
    return batch.get(("next", "episode_reward"))[done]


def mark_segment_ends(batch: TensorDictBase) -> TensorDictBase:
    """Set ``("next", "done")`` at the last step of every environment's segment.

    A collected batch is ``[num_envs, T]``; the step at ``T - 1`` continues in
    the next batch, but within this batch (and once flattened into the
    attention memory) its successor is not the following row. SPEC: ``done``
    marks termination, truncation *or the end of a collected batch*;
    ``terminated`` is untouched, so every estimator bootstraps there. Call it
    after reading episode statistics (it is not a finished episode).

    Examples:
        >>> from tensordict import TensorDict
        >>> batch = TensorDict({"next": {"done": torch.zeros(2, 3, 1, dtype=torch.bool)}}, [2, 3])
        >>> mark_segment_ends(batch)["next", "done"].squeeze(-1)
        tensor([[False, False,  True],
                [False, False,  True]])
    """
    done = batch.get(("next", "done")).clone()
    done[..., -1, :] = True
    batch.set(("next", "done"), done)
    return batch


def max_episode_steps(env_name: str) -> int:
    """The gymnasium time limit of ``env_name`` (1000 for most MuJoCo tasks).

    Examples:
        >>> max_episode_steps("Reacher-v5")
        50
    """
    steps = gym.spec(env_name).max_episode_steps
    return int(steps) if steps else 1000


@torch.no_grad()
def evaluate(env: TransformedEnv, actor: ProbabilisticActor, *, seed: int, max_steps: int) -> torch.Tensor:
    """Deterministic (mean-action) returns of one episode per copy of ``env``.

    The environment is re-seeded with ``seed`` first, so an evaluation depends
    only on the policy and ``seed`` (not on earlier evaluations: a resumed run
    evaluates as an uninterrupted one). No global random number is drawn.

    Args:
        env: an environment with ``RewardSum`` (``make_env``); one episode per copy.
        actor: the policy, evaluated with ``ExplorationType.DETERMINISTIC``.

    Keyword Args:
        seed (int): seed of the evaluation episodes.
        max_steps (int): an upper bound of the episode length.

    Returns:
        The ``[num_envs]`` raw-reward returns.
    """
    from torchrl.envs.utils import set_exploration_type

    env.set_seed(seed)
    n = env.batch_size.numel()
    returns = torch.zeros(n)
    finished = torch.zeros(n, dtype=torch.bool)
    td = env.reset()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(max_steps + 1):
            td = actor(td)
            out, td = env.step_and_maybe_reset(td)
            done = out.get(("next", "done")).reshape(n)
            new = done & ~finished
            returns[new] = out.get(("next", "episode_reward")).reshape(n)[new].to(returns.dtype)
            finished |= done
            if bool(finished.all()):
                break
    return returns
