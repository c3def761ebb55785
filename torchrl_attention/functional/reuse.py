"""The math of reusing recent batches in PPO's clipped objective (GePPO's correction).

GePPO (Queeney, Paschalidis and Cassandras, 2021, "Generalized Proximal Policy Optimization
with Sample Reuse") trains the policy on the samples of the last M policies. A sample collected
by a behaviour policy ``pi_b`` enters the clipped objective with its ratio taken against
``pi_b``, clipped around the ratio of the policy the update starts from, ``pi_k``:

    r   = pi(a | s) / pi_b(a | s)          r_k = pi_k(a | s) / pi_b(a | s)
    gain = min(r * A, clip(r, r_k - eps, r_k + eps) * A)

A sample of the current batch has ``pi_b = pi_k``, ``r_k = 1``: PPO's clip. In the log space the
loss clamps (``log(pi / pi_k)``), the band is ``[log(1 - eps / r_k), log(1 + eps / r_k)]``, the
lower end ``-inf`` where ``r_k <= eps``. The total-variation distance of an update, estimated
from the same samples, is ``0.5 * mean |r - r_k|``; GePPO keeps it at PPO's (``eps / 2``) by
shrinking the learning rate after an update that exceeds it, and with uniform weights over M
policies it uses ``eps * 2 / (M + 1)`` for PPO's ``eps``: a sample i updates old is i + 1 updates away,
(M + 1) / 2 on average, so the distance its bound charges stays PPO's one update.
"""
from __future__ import annotations

import math
import numbers

import torch
from torch import Tensor

__all__ = ["reuse_clip_bounds", "reuse_clip_epsilon", "reuse_total_variation"]


def _check_epsilon(clip_epsilon) -> float:
    if isinstance(clip_epsilon, bool) or not isinstance(clip_epsilon, numbers.Real) or not (
            0 < clip_epsilon < math.inf):
        raise ValueError(f"clip_epsilon must be a positive finite number, got {clip_epsilon!r}")
    return float(clip_epsilon)


def reuse_clip_epsilon(clip_epsilon: float, *, policies: int) -> float:
    """GePPO's clip for samples of ``policies`` policies with uniform weights: ``clip_epsilon * 2 / (policies + 1)``.

    Args:
        clip_epsilon: PPO's clip (one policy's samples).

    Keyword Args:
        policies: the policies whose samples the update uses (the current batch's, plus one per
            reused batch), >= 1.

    Returns:
        The clip; ``clip_epsilon`` itself for one policy.

    Examples:
        >>> reuse_clip_epsilon(0.2, policies=1), reuse_clip_epsilon(0.2, policies=3)
        (0.2, 0.1)
    """
    clip_epsilon = _check_epsilon(clip_epsilon)
    if isinstance(policies, bool) or not isinstance(policies, numbers.Integral) or policies < 1:
        raise ValueError(f"policies must be an int >= 1, got {policies!r}")
    return clip_epsilon * 2.0 / (int(policies) + 1)


def _check_log_probs(**tensors: Tensor) -> None:
    shape = None
    for name, t in tensors.items():
        if not isinstance(t, Tensor) or not t.is_floating_point():
            raise ValueError(f"{name} must be a floating-point tensor, got {type(t).__name__}")
        if shape is not None and t.shape != shape:
            raise ValueError(f"{name} has shape {tuple(t.shape)}, the others {tuple(shape)}")
        shape = t.shape


def reuse_clip_bounds(proximal_log_ratio: Tensor, *, clip_epsilon: float) -> tuple[Tensor, Tensor]:
    """The band of ``log(pi / pi_k)`` per sample: ``clip(r, r_k - eps, r_k + eps)`` in the loss's log space.

    Args:
        proximal_log_ratio: ``log r_k = log pi_k(a | s) - log pi_b(a | s)``, any shape (0 for a sample
            of the current batch).

    Keyword Args:
        clip_epsilon: the band's half width in ratio units (``eps``).

    Returns:
        ``(low, high)``, each of ``proximal_log_ratio``'s shape: ``log(1 - eps / r_k)`` (``-inf`` where
        ``r_k <= eps``) and ``log(1 + eps / r_k)``; with ``r_k = 1``, PPO's ``log(1 -/+ eps)``.

    Examples:
        >>> low, high = reuse_clip_bounds(torch.tensor([0.0, 0.6931]), clip_epsilon=0.2)
        >>> torch.exp(low), torch.exp(high)  # r_k = 1: [0.8, 1.2]; r_k = 2: [0.9, 1.1] of pi_k's ratio
        (tensor([0.8000, 0.9000]), tensor([1.2000, 1.1000]))
    """
    clip_epsilon = _check_epsilon(clip_epsilon)
    _check_log_probs(proximal_log_ratio=proximal_log_ratio)
    width = clip_epsilon * torch.exp(-proximal_log_ratio)  # eps / r_k
    low = torch.where(width < 1, torch.log1p(-width.clamp(max=1 - torch.finfo(width.dtype).eps)),
                      torch.full_like(width, -math.inf))
    return low, torch.log1p(width)


def reuse_total_variation(log_prob: Tensor, proximal_log_prob: Tensor, behaviour_log_prob: Tensor) -> Tensor:
    """The total-variation distance between ``pi`` and ``pi_k`` estimated on behaviour samples: ``0.5 * mean |r - r_k|``.

    Args:
        log_prob: ``log pi(a | s)``, the policy after the update.
        proximal_log_prob: ``log pi_k(a | s)``, the policy the update started from.
        behaviour_log_prob: ``log pi_b(a | s)``, each sample's behaviour policy.

    Returns:
        A 0-dim tensor.

    Examples:
        >>> lp_b = torch.zeros(2)
        >>> reuse_total_variation(torch.log(torch.tensor([1.2, 0.8])), lp_b, lp_b)
        tensor(0.1000)
    """
    _check_log_probs(log_prob=log_prob, proximal_log_prob=proximal_log_prob, behaviour_log_prob=behaviour_log_prob)
    return 0.5 * (torch.exp(log_prob - behaviour_log_prob) - torch.exp(proximal_log_prob - behaviour_log_prob)).abs().mean()
