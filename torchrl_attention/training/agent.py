"""Assembly of an Attention-Augmented PPO agent from a config.

This is the floor that builds, from a Hydra/OmegaConf config (``torchrl_attention/conf/``), the
objects ``scripts/train.py`` runs: the MuJoCo environment with its transforms
(:mod:`~torchrl_attention.training.envs`), the actor, the critic of the variant
(MLP or attention), its value estimator (TorchRL ``GAE`` or ``AttentionGAE``), the
``ClipPPOLoss``, the optimiser and the ``Collector``. A test or a notebook builds
the same agent with :func:`make_agent` without the script.

Three variants (``cfg.variant``, :data:`~torchrl_attention.training.variants.VARIANTS`):

- ``ppo``: MLP critic + TorchRL GAE (the baseline);
- ``att_critic``: attention critic + TorchRL GAE;
- ``att_ppo``: attention critic + ``AttentionGAE`` (thesis Algorithm 1).

Design choices that matter for speed (the CPU target of the project):

- the collector's policy is the actor only: the critic (MLP or attention) is
  never called while acting, the estimator values the whole batch at once;
- observation normalisation statistics are measured once on a warm-up of
  random actions and then frozen, so a state stored in the attention memory
  and the same state queried later are normalised (and embedded) alike
  (docs/method.md#what-is-stored).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs import ExplorationType, ObservationNorm, TransformedEnv
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import ClipPPOLoss

from torchrl_attention.bisimulation import BisimulationLoss
from torchrl_attention.functional.reuse import reuse_clip_epsilon
from torchrl_attention.loss import ReuseClipPPOLoss
from torchrl_attention.memory import RecentBatches
from torchrl_attention.training.config import EVAL_SEED_OFFSET, validate_config
from torchrl_attention.training.envs import make_env, observation_stats
from torchrl_attention.training.networks import make_actor, make_mlp_critic
from torchrl_attention.training.obs_norm import RunningObservationNorm
from torchrl_attention.training.reward_norm import RewardScaler
from torchrl_attention.training.shadow import ShadowCritic

__all__ = ["Agent", "make_agent", "reuse_band", "seed_everything"]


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
        shadow: a :class:`~torchrl_attention.training.shadow.ShadowCritic` when ``shadow_critic`` is on.
        recent: the last collected batches (a :class:`~torchrl_attention.memory.RecentBatches`) when
            ``reuse.batches`` > 0; ``loss`` is then a :class:`~torchrl_attention.loss.ReuseClipPPOLoss`.
        bisim: the encoder objective (a :class:`~torchrl_attention.bisimulation.BisimulationLoss` over
            ``encoder``) when ``bisim.coeff`` > 0.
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
    shadow: Any = None
    recent: Any = None
    bisim: Any = None

    def close(self) -> None:
        """Shut the collector and both environments down."""
        self.collector.shutdown()
        for env in (self.env, self.eval_env):
            if not env.is_closed:
                env.close()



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


#: Factories that configs saved by earlier runs (their ``.hydra/config.yaml``, their checkpoints)
#: name by the module they lived in then.
_MOVED_TARGETS = {
    "torchrl_attention.critic.make_encoder": "torchrl_attention.encoder.make_encoder",
    "torchrl_attention.agent.make_mlp_critic": "torchrl_attention.training.networks.make_mlp_critic",
}


def _shadow_beta(cfg: DictConfig) -> float:
    """The shadow attention critic's fixed beta: the run's critic temperature's (its initial one where it is
    learned), 10 (the thesis's) where that has none (calibrated)."""
    beta = OmegaConf.select(cfg, "critic_temperature.beta")
    return 10.0 if beta is None else float(beta)


def _critic_and_estimator(cfg: DictConfig, obs_dim: int, device: torch.device,
                          preprocess: nn.Module | None = None):
    """The variant's critic, estimator, memory and encoder (``preprocess``: a first layer)."""
    from hydra.utils import instantiate

    variant = cfg.variant
    for part in ("encoder", "critic"):
        node = variant.get(part)
        if node is not None and node.get("_target_") in _MOVED_TARGETS:
            node._target_ = _MOVED_TARGETS[node._target_]
    if variant.name == "ppo":
        critic = instantiate(variant.critic)(obs_dim, preprocess=preprocess)
        estimator = instantiate(variant.estimator)(
            gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=critic
        )
        return critic.to(device), estimator, None, None
    from torchrl_attention.memory import AttentionMemory

    memory = AttentionMemory(variant.memory_capacity, terminal_capacity=variant.get("memory_terminal_capacity") or 0,
                             device=device)
    encoder = instantiate(variant.encoder)(obs_dim)
    if preprocess is not None:
        encoder = nn.Sequential(preprocess, encoder)
    encoder = encoder.to(device)
    base = None
    if cfg.get("residual_critic", False):  # the MLP critic's network, corrected by attention over its residuals
        base = make_mlp_critic(obs_dim, num_cells=tuple(cfg.network.num_cells), preprocess=preprocess).module.to(device)
    critic = instantiate(variant.critic)(encoder, memory, **({"base": base} if base is not None else {}))
    # an estimator over an attention critic (AttentionGAE) takes the critic's memory and encoder
    estimator = instantiate(variant.estimator)(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=critic)
    return critic, estimator, memory, encoder


def reuse_band(cfg: DictConfig) -> float:
    """The clip of a run that reuses batches: ``reuse.clip_epsilon``, else GePPO's ``loss.clip_epsilon * 2 / (K + 2)``
    for its ``K + 1`` policies (:func:`~torchrl_attention.functional.reuse.reuse_clip_epsilon`)."""
    band = OmegaConf.select(cfg, "reuse.clip_epsilon")
    return float(band) if band is not None else reuse_clip_epsilon(cfg.loss.clip_epsilon, policies=cfg.reuse.batches + 1)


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
        cfg (DictConfig): a composed ``torchrl_attention/conf/config.yaml``.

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
    eval_env = make_env(env_name, num_envs=cfg.eval_episodes, seed=cfg.seed + EVAL_SEED_OFFSET,
                        device=device, **norm)
    obs_dim = env.observation_spec["observation"].shape[-1]
    num_cells = tuple(cfg.network.num_cells)

    actor = make_actor(obs_dim, env.action_spec, num_cells=num_cells, preprocess=normalizer).to(device)
    critic, estimator, memory, encoder = _critic_and_estimator(cfg, obs_dim, device, normalizer)
    reuse = OmegaConf.select(cfg, "reuse.batches") or 0  # a config saved before the key existed: none
    loss = (ReuseClipPPOLoss if reuse else ClipPPOLoss)(
        actor, critic,
        clip_epsilon=reuse_band(cfg) if reuse else cfg.loss.clip_epsilon,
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
    recent = RecentBatches(reuse, keys=[*RecentBatches.DEFAULT_KEYS[:2], loss.tensor_keys.sample_log_prob,
                                        *RecentBatches.DEFAULT_KEYS[3:]]) if reuse else None
    shadow = None
    if cfg.get("shadow_critic", False):  # the other kind of critic, in its own random stream
        shadow = ShadowCritic("attention" if cfg.variant.name == "ppo" else "mlp", obs_dim, seed=cfg.seed,
                              num_cells=num_cells, beta=_shadow_beta(cfg), memory_capacity=cfg.memory_capacity,
                              lr=cfg.optim.lr, eps=cfg.optim.eps, max_grad_norm=cfg.optim.max_grad_norm,
                              loss_critic_type=cfg.loss.loss_critic_type, preprocess=normalizer, device=device)
    bisim = None
    if OmegaConf.select(cfg, "bisim.coeff"):  # the encoder objective, beside the critic's loss
        gamma = OmegaConf.select(cfg, "bisim.gamma")
        bisim = BisimulationLoss(encoder, gamma=cfg.gamma if gamma is None else gamma,
                                 reward_scale=cfg.bisim.reward_scale, coeff=cfg.bisim.coeff)
    return Agent(
        env=env, eval_env=eval_env, actor=actor, critic=critic, estimator=estimator,
        loss=loss, optimizer=optimizer, collector=collector,
        obs_norm=normalizer if normalizer is not None else _observation_norm(env),
        eval_obs_norm=normalizer if normalizer is not None else _observation_norm(eval_env),
        memory=memory, encoder=encoder,
        reward_scaler=reward_scaler, shadow=shadow, recent=recent, bisim=bisim,
    )

