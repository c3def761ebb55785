"""Training configuration: the variants, the option values and the range checks of ``conf/``.

:func:`validate_config` checks a composed config before anything is built and raises one
``ValueError`` naming the offending key.
"""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import torch
from omegaconf import DictConfig, OmegaConf

__all__ = ["EVAL_SEED_OFFSET", "GRAD_CLIP_MODES", "OBS_NORM_MODES", "VARIANTS", "validate_config"]

#: ``optim.clip_grad``: clip the actor's and the critic's gradients each to ``max_grad_norm``
#: on its own (thesis Algorithm 1, lines 10-11: two updates), or all of them together.
GRAD_CLIP_MODES = ("per_module", "joint")

#: ``obs_norm``: statistics fixed after the warm-up (in the env), or updated after every
#: iteration (in the networks, raw observations stored: :mod:`torchrl_attention.obs_norm`).
OBS_NORM_MODES = ("frozen", "running")

#: The variants of the thesis experiments and what each one needs.
VARIANTS = ("ppo", "att_critic", "att_ppo")

#: The evaluation environment's seeds are ``seed + EVAL_SEED_OFFSET`` (+ the iteration for the
#: periodic evaluations): never the training environment's.
EVAL_SEED_OFFSET = 10_000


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
    from torchrl_attention.training.progress import MODES as progress_modes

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

