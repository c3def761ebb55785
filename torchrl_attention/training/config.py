"""Training configuration: its schema (Hydra structured configs), the variants, and the range checks.

The types of every key of ``torchrl_attention/conf/config.yaml`` come from the dataclasses here, registered in
Hydra's ConfigStore as ``train_schema`` (``torchrl_attention/conf/config.yaml`` lists it first in its defaults):
Hydra refuses a value of the wrong type while composing (``optim.epochs=true``, ``seed=abc``),
naming the key.  The defaults are the dataclasses' (the thesis protocol, standard MuJoCo PPO
otherwise); a config group file holds only what differs.  What a type cannot say (ranges,
choices, relations between keys, a registered environment) :func:`validate_config` checks, each
key once, before anything is built, raising one ``ValueError`` that names the key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional

import gymnasium as gym
import torch
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from torchrl_attention.training.progress import MODES as PROGRESS_MODES
from torchrl_attention.training.removed_keys import REMOVED_KEYS, removed_key, removed_keys_in  # noqa: F401
from torchrl_attention.training.variants import VARIANTS

__all__ = ["EVAL_SEED_OFFSET", "GRAD_CLIP_MODES", "OBS_NORM_MODES", "TrainConfig", "VARIANTS", "validate_config"]

#: ``optim.clip_grad``: clip the actor's and the critic's gradients each to ``max_grad_norm``
#: on its own (thesis Algorithm 1, lines 10-11: two updates), or all of them together.
GRAD_CLIP_MODES = ("per_module", "joint")

#: ``obs_norm``: statistics fixed after the warm-up (in the env), or updated after every
#: iteration (in the networks, raw observations stored: :mod:`torchrl_attention.training.obs_norm`).
OBS_NORM_MODES = ("frozen", "running")

#: ``loss.loss_critic_type``: the critic regression losses of ``ClipPPOLoss``.
CRITIC_LOSSES = ("l1", "l2", "smooth_l1")

#: ``variant.encoder.init``: see :func:`torchrl_attention.encoder.make_encoder`.
ENCODER_INITS = ("default", "orthogonal")

#: The evaluation environment's seeds are ``seed + EVAL_SEED_OFFSET`` (+ the iteration for the
#: periodic evaluations): never the training environment's.
EVAL_SEED_OFFSET = 10_000


# --------------------------------------------------------------- schema


@dataclass
class EnvConfig:
    """``env=<file>`` (``torchrl_attention/conf/env/``): the gymnasium id of a MuJoCo task."""

    name: str = MISSING


@dataclass
class VariantConfig:
    """``variant=<file>`` (``torchrl_attention/conf/variant/``): what to build, as Hydra ``_partial_`` targets.

    ``encoder``, ``memory_capacity`` and ``memory_terminal_capacity`` are the attention variants'
    (``None`` for ``ppo``).
    """

    name: str = MISSING
    memory_capacity: Optional[int] = None
    memory_terminal_capacity: Optional[int] = None
    encoder: Any = None
    critic: Any = MISSING
    estimator: Any = MISSING


@dataclass
class NetworkConfig:
    num_cells: list[int] = field(default_factory=lambda: [64, 64])  # actor and MLP critic hidden layers (tanh)


@dataclass
class OptimConfig:
    lr: float = 3.0e-4
    eps: float = 1.0e-5
    max_grad_norm: float = 0.5
    # per_module: actor and critic each clipped to max_grad_norm (Algorithm 1) | joint: all together
    clip_grad: str = "per_module"
    epochs: int = 10
    minibatch_size: int = 64


@dataclass
class LossConfig:
    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.0
    critic_coeff: float = 0.5
    loss_critic_type: str = "l2"
    normalize_advantage: bool = True


@dataclass
class ReuseConfig:
    """The last collected batches in the policy update (GePPO's sample reuse, docs/reuse.md)."""

    # the last `batches` collected batches join each iteration's clipped objective beside the new one, their
    # advantages recomputed under the current critic; 0: none (PPO as it is)
    batches: int = 0
    # the band around the starting policy's ratio, clip(r, r_k - clip_epsilon, r_k + clip_epsilon), for every
    # sample; null: GePPO's loss.clip_epsilon * 2 / (batches + 2) (the bound's average distance PPO's)
    clip_epsilon: Optional[float] = None
    # after an update whose total-variation distance exceeds clip_epsilon / 2, the actor's lr / (1 + adapt_factor)
    adapt_lr: bool = True
    adapt_factor: float = 0.03


@dataclass
class BisimConfig:
    """The encoder objective (docs/method.md#the-encoder-objective): the attention critic's embedding distances
    regressed onto a sampled on-policy bisimulation metric, a term beside the critic's loss."""

    # the term's weight; 0: off (the critic's loss alone shapes the encoder)
    coeff: float = 0.0
    # the metric's discount; null: the run's gamma
    gamma: Optional[float] = None
    # embedding distance per unit of reward difference (of the rewards as the loss sees them: scaled with reward_norm)
    reward_scale: float = 1.0


@dataclass
class TrainConfig:
    """``torchrl_attention/conf/config.yaml``: every key of a training run, its type and its default."""

    env: EnvConfig = field(default_factory=EnvConfig)
    variant: VariantConfig = field(default_factory=VariantConfig)
    logger: Any = MISSING  # torchrl_attention/conf/logger/: metrics.csv is always written; backend: a TorchRL logger too

    seed: int = 0
    device: str = "cpu"
    threads: int = 1  # torch intra-op threads (one per sweep job)

    # budget (thesis 5.2)
    total_frames: int = 100_000
    frames_per_batch: int = 2000
    num_envs: int = 8  # vectorised copies per collector step (frames_per_batch % num_envs == 0)

    # returns
    gamma: float = 0.99
    lmbda: float = 0.95
    reward_norm: bool = False  # divide rewards by a running std of the discounted return (CleanRL / Tianshou)

    # attention (att_critic / att_ppo; thesis 5.3). Top level, so one sweep over all variants sets them.
    memory_capacity: int = 6000  # transitions the attention memory keeps (>= frames_per_batch)
    # room, besides, for transitions the memory evicts whose episode ended in termination (a fall): kept in a
    # second FIFO that the critic and attention-GAE read too (AttentionMemory(terminal_capacity=)); 0: none
    memory_terminal_capacity: int = 0
    # the softmax temperatures (docs/temperatures.md), each an object chosen by a config group:
    # critic_temperature=fixed (beta 10, the thesis's beta_critic) | learned (beta = exp(log_beta), a
    # critic parameter initialised at beta, trained by the critic loss) | calibrated (per query, each
    # query's effective number of keys 1/sum(w^2) is effective_keys; no gradient); ret_temperature (the
    # soft transitions of attention-GAE, att_ppo) = fixed (beta 100, the thesis's beta_ret) | calibrated
    # (one scalar per estimate: W''s rows get effective_keys effective successors 1/sum(W'^2)).
    # Set their numbers as critic_temperature.beta=3, ret_temperature.effective_keys=8.
    critic_temperature: Any = None
    ret_temperature: Any = None
    beta_ker: float = 1.0  # the kernels' inverse width: critic_kernel's and ret_kernel's (their beta_ker: ${beta_ker})
    # memory entries the critic attends over in each minibatch step (a uniform random subset, drawn
    # anew each step: a sampled softmax; a quarter of the 6,000 cut att_ppo's cost with learning as with
    # the whole memory, docs/results/memory_sample/); null: the whole memory (the thesis's exact critic).
    # The estimate phase always uses all of it.
    memory_sample: Optional[int] = 1500
    # the kernels (docs/temperatures.md), each an object chosen by a config group: critic_kernel (the critic's)
    # and ret_kernel (attention-GAE's soft transitions', att_ppo) = rbf (the thesis's, logits
    # beta * exp(-beta_ker d^2) in [0, beta]) | gaussian (logits -beta * beta_ker * d^2). Set one's width
    # as critic_kernel.beta_ker=0.3 (both: beta_ker=0.3).
    critic_kernel: Any = None
    ret_kernel: Any = None
    # run the attention critic's minibatch step (encoder over queries and keys, attention, their backward)
    # through torch.compile(critic_step, fullgraph=True); false: eagerly (attention variants only; not with
    # critic_temperature=calibrated). What it costs and saves: docs/benchmarks.md
    compile: bool = False

    # the attention variants' critic corrects an MLP critic (ppo's network) by attention over the memory's residuals,
    # V(s) = V_theta(s) + sum_j w_j(s) (v_j - V_theta(s_j)), both trained by the critic loss (docs/method.md)
    residual_critic: bool = False

    # train the other kind of critic beside the run's (ppo: an attention critic over its own memory; the
    # attention variants: ppo's MLP critic) on the same minibatches and value targets, and log its held-out
    # explained variance (training/shadow.py); it changes nothing the run computes
    shadow_critic: bool = False

    obs_norm_warmup: int = 1000  # frames of random actions that fix (then freeze) the observation statistics
    obs_norm: str = "frozen"  # frozen (after the warm-up, in the env) | running (updated every iteration)
    obs_clip: Optional[float] = None  # clamp normalised observations to [-obs_clip, obs_clip] (None: no clamp)

    network: NetworkConfig = field(default_factory=NetworkConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    reuse: ReuseConfig = field(default_factory=ReuseConfig)
    bisim: BisimConfig = field(default_factory=BisimConfig)

    # evaluation: deterministic (mean action) episodes on a separate env copy
    eval_every: int = 10  # iterations between evaluations; 0 = only the final one
    eval_episodes: int = 5

    # checkpoint / resume
    checkpoint_every: int = 10  # iterations between checkpoints; 0 = never (a final one is still written)
    resume: Optional[str] = None  # a checkpoint (or a run's checkpoints/ folder) to continue from
    # a run folder that already holds a complete result: exit at once; one with checkpoints but no
    # complete result (an interrupted run): continue it from its last checkpoint (experiment=thesis9)
    skip_complete: bool = False

    progress: str = "auto"  # auto (bar on a terminal, lines otherwise) | bar | lines | none


ConfigStore.instance().store(name="train_schema", node=TrainConfig)


def check_types(cfg: DictConfig) -> None:
    """Check a config that did not come through Hydra's composition (a resumed run's saved one)
    against :class:`TrainConfig`'s types; its keys are left as they are (absent ones stay absent).

    Raises:
        ValueError: a value of the wrong type (omegaconf's ``ValidationError``, naming the key).
    """
    schema = OmegaConf.structured(TrainConfig)
    OmegaConf.set_struct(schema, False)
    OmegaConf.merge(schema, cfg)


# --------------------------------------------------------------- range checks


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_positive(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


def _one_of(choices):
    return lambda v: v in choices, f"is not one of {list(choices)}"


_POSITIVE_INT = (lambda v: _is_int(v) and v > 0, "must be a positive int")
_NON_NEGATIVE_INT = (lambda v: _is_int(v) and v >= 0, "must be an int >= 0 (0: never)")
_POSITIVE_NUMBER = (_is_positive, "must be a positive number")
_POSITIVE = (_is_positive, "must be positive")
_UNIT = (lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0, "must be in [0, 1]")


#: (key, check, what the value must be), each key once; a key that is absent or null is skipped
#: but for the required ones (the relations below need them).  The types are the schema's.
_RULES = (
    ("variant.name", *_one_of(VARIANTS)),
    ("seed", lambda v: _is_int(v) and v >= 0, "must be an int >= 0 (gymnasium seeds are non-negative)"),
    ("total_frames", *_POSITIVE_INT),
    ("frames_per_batch", *_POSITIVE_INT),
    ("num_envs", *_POSITIVE_INT),
    ("gamma", *_UNIT),
    ("lmbda", *_UNIT),
    ("beta_ker", *_POSITIVE),
    ("memory_sample", *_POSITIVE_INT),
    ("memory_terminal_capacity", *_NON_NEGATIVE_INT),
    ("compile", lambda v: isinstance(v, bool), "must be true or false"),
    ("residual_critic", lambda v: isinstance(v, bool), "must be true or false"),
    ("eval_every", *_NON_NEGATIVE_INT),
    ("checkpoint_every", *_NON_NEGATIVE_INT),
    ("obs_clip", _is_positive, "must be a positive number or null (no clipping)"),
    ("eval_episodes", *_POSITIVE_INT),
    ("obs_norm_warmup", *_POSITIVE_INT),
    ("obs_norm", *_one_of(OBS_NORM_MODES)),
    ("optim.epochs", *_POSITIVE_INT),
    ("optim.minibatch_size", *_POSITIVE_INT),
    ("optim.clip_grad", *_one_of(GRAD_CLIP_MODES)),
    ("optim.lr", *_POSITIVE_NUMBER),
    ("optim.eps", *_POSITIVE_NUMBER),
    ("optim.max_grad_norm", *_POSITIVE_NUMBER),
    ("threads", *_POSITIVE_INT),
    ("loss.clip_epsilon", *_POSITIVE_NUMBER),
    ("loss.critic_coeff", lambda v: _is_positive(v) or v == 0, "must be a number >= 0"),
    ("loss.loss_critic_type", *_one_of(CRITIC_LOSSES)),
    ("reuse.batches", *_NON_NEGATIVE_INT),
    ("reuse.clip_epsilon", *_POSITIVE_NUMBER),
    ("reuse.adapt_lr", lambda v: isinstance(v, bool), "must be true or false"),
    ("reuse.adapt_factor", *_POSITIVE_NUMBER),
    ("bisim.coeff", lambda v: _is_positive(v) or v == 0, "must be a number >= 0 (0: off)"),
    ("bisim.gamma", *_UNIT),
    ("bisim.reward_scale", *_POSITIVE_NUMBER),
    ("network.num_cells", lambda v: len(v) > 0 and all(_is_int(c) and c > 0 for c in v),
     "must be a non-empty list of positive ints"),
    ("variant.encoder.embed_dim", *_POSITIVE_INT),
    ("variant.encoder.init", *_one_of(ENCODER_INITS)),
    ("progress", *_one_of(PROGRESS_MODES)),
)
_REQUIRED = ("variant.name", "total_frames", "frames_per_batch", "num_envs")

#: The variant configs' copies of a top-level key (``memory_terminal_capacity: ${memory_terminal_capacity}``):
#: the key's rule checks the value once, under the key a user sets; a copy set on its own
#: (``variant.critic.compile=maybe``) is checked by the same rule, under its own name.
_COPIES = {
    "memory_terminal_capacity": ("variant.memory_terminal_capacity",),
    "compile": ("variant.critic.compile",),
}

#: The temperature groups: each key's node is a temperature object's config (``_target_`` and its
#: arguments), and the object checks its own arguments.
TEMPERATURE_KEYS = ("critic_temperature", "ret_temperature")

#: The kernel groups, likewise: each key's node is a kernel object's config (``_target_``, ``beta_ker``).
KERNEL_KEYS = ("critic_kernel", "ret_kernel")


def _copies(cfg: DictConfig, copy: str, key: str) -> bool:
    """Whether ``cfg``'s ``copy`` is the interpolation ``${key}`` (the variant's copy of a top-level key), not a
    value of its own."""
    parent, _, name = copy.rpartition(".")
    node = OmegaConf.select(cfg, parent)
    return OmegaConf.is_dict(node) and OmegaConf.to_container(node, resolve=False).get(name) == f"${{{key}}}"


def _instantiated(cfg: DictConfig, key: str):
    """The object ``cfg[key]`` configures (a temperature, a kernel: it checks its own arguments), ``None``
    when unset."""
    node = OmegaConf.select(cfg, key)
    if node is None:
        return None
    from hydra.utils import instantiate

    try:
        return instantiate(node)
    except Exception as err:  # the object's ValueError, or a misspelt argument: one line naming the group
        cause = err
        while cause.__cause__ is not None:
            cause = cause.__cause__
        raise ValueError(f"{key}: {str(cause).splitlines()[0]}") from None


def validate_config(cfg: DictConfig) -> None:
    """Check a training config before anything is built; raise one clear error.

    Args:
        cfg (DictConfig): the composed training config (``torchrl_attention/conf/config.yaml``).

    Raises:
        ValueError: naming the offending key: a removed key (:mod:`~torchrl_attention.training.removed_keys`:
            ``variant.critic.beta`` in a config file), unknown environment id or variant,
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
    refusal = removed_keys_in(cfg)
    if refusal is not None:
        raise ValueError(refusal)
    name = OmegaConf.select(cfg, "env.name")
    if name not in gym.registry:
        # the same id but for case, else the newest version of the same task
        same = [k for k in gym.registry if k.lower() == str(name).lower()]
        close = same or sorted((k for k in gym.registry
                                if k.split("-")[0].lower() == str(name).split("-")[0].lower()),
                               key=lambda k: (len(k), k))[-1:]
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"env.name={name!r} is not a registered gymnasium environment{hint}")
    for key, ok, rule in _RULES:
        for checked in (key, *(copy for copy in _COPIES.get(key, ()) if not _copies(cfg, copy, key))):
            value = OmegaConf.select(cfg, checked)
            if (value is not None or checked in _REQUIRED) and not ok(value):
                raise ValueError(f"{checked}={value!r} {rule}")
    if cfg.frames_per_batch > cfg.total_frames:
        raise ValueError(
            f"frames_per_batch={cfg.frames_per_batch} must not exceed total_frames={cfg.total_frames}"
        )
    if cfg.frames_per_batch % cfg.num_envs:
        raise ValueError(
            f"frames_per_batch={cfg.frames_per_batch} must be a multiple of num_envs={cfg.num_envs}"
        )
    temperatures = {key: _instantiated(cfg, key) for key in TEMPERATURE_KEYS}
    for key in KERNEL_KEYS:  # each kernel checks its beta_ker
        _instantiated(cfg, key)
    if cfg.variant.name == "ppo" and OmegaConf.select(cfg, "residual_critic"):
        raise ValueError("residual_critic=true corrects the attention critic's MLP: variant 'ppo' has an MLP critic "
                         "alone (att_critic and att_ppo take it)")
    if cfg.variant.name == "ppo" and OmegaConf.select(cfg, "bisim.coeff"):
        raise ValueError(f"bisim.coeff={cfg.bisim.coeff!r} shapes the attention critic's encoder: variant 'ppo' has "
                         "none (att_critic and att_ppo take it)")
    if cfg.variant.name == "ppo" and OmegaConf.select(cfg, "compile"):
        raise ValueError("compile=true compiles the attention critic's step: variant 'ppo' has none")
    critic_temperature = temperatures["critic_temperature"]
    if critic_temperature is not None:  # the critic's rule, in the config's words
        from torchrl_attention.critic_step import check_compilable

        check_compilable(critic_temperature, bool(OmegaConf.select(cfg, "variant.critic.compile")),
                         compile_name="compile=true", temperature_name="critic_temperature=calibrated")
    minibatch = OmegaConf.select(cfg, "optim.minibatch_size")
    if minibatch is not None and minibatch > cfg.frames_per_batch:
        raise ValueError(
            f"optim.minibatch_size={minibatch} must not exceed frames_per_batch={cfg.frames_per_batch}"
        )
    variant = cfg.variant.name
    if variant != "ppo":
        capacity = OmegaConf.select(cfg, "variant.memory_capacity")
        if not _is_int(capacity) or capacity < cfg.frames_per_batch:
            raise ValueError(
                f"memory_capacity={capacity!r} must be an int >= "
                f"frames_per_batch={cfg.frames_per_batch} for variant {variant!r}"
            )
    reuse = OmegaConf.select(cfg, "reuse.batches") or 0
    if reuse and variant == "att_critic":
        raise ValueError("reuse.batches is for ppo and att_ppo: att_critic's GAE would value the reused batches with "
                         "an attention critic whose memory holds them (each would attend to itself)")
    if reuse and variant == "att_ppo" and reuse * cfg.frames_per_batch > cfg.variant.memory_capacity:
        raise ValueError(f"reuse.batches={reuse} batches of frames_per_batch={cfg.frames_per_batch} must fit in "
                         f"memory_capacity={cfg.variant.memory_capacity}: their advantages are the memory rows'")
    device = OmegaConf.select(cfg, "device")
    if device is not None:
        try:
            device = torch.device(device)
        except (RuntimeError, TypeError) as err:
            raise ValueError(f"device={cfg.device!r} is not a torch device ({err})") from None
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device={cfg.device!r}: CUDA is not available on this machine")
