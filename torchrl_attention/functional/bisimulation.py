"""An encoder objective: embedding distances regressed onto a sampled on-policy bisimulation metric.

The attention critic weighs a memory transition by its embedding's distance to the query's, so it
values a state well where states of similar value lie near each other in the embedding.  Its own loss
shapes the embedding only through the values it averages.  The on-policy bisimulation metric (Castro,
2020; DBC, Zhang et al., 2021; MICo, Castro et al., 2021) says which states should lie near: the fixed
point of

    d(s_i, s_j) = c * |r_i - r_j| + gamma * d(s'_i, s'_j)

over the policy's own transitions, two states near where they earn similar rewards now and move to
states that are near.  Under it ``c * |V(s_i) - V(s_j)| <= d(s_i, s_j)`` for the policy's value ``V``:
states the metric puts near have near values.  One sampled transition per state stands in for the
metric's expectations; with a stochastic policy that gives more on average, not less (MICo's point), so
the bound holds for the sampled fixed point too.

Here ``d`` is the Euclidean distance of the embeddings, ``||phi(s_i) - phi(s_j)||``, the distance the
kernels read.  Each transition ``i`` of a minibatch is paired with transition ``j = pair[i]`` of the same
minibatch (a random permutation, drawn by the caller), and the distance is regressed onto the target
the recursion gives, the successors' distance taken without gradient (the fixed point approached by
regression, as a TD target approaches a value):

    T_ij = c * |r_i - r_j| + gamma * (1 - t_i) (1 - t_j) * ||sg phi(s'_i) - sg phi(s'_j)||
    L    = mean_i (||phi(s_i) - phi(s_j)|| - T_ij)^2

with ``t`` the terminated flags: a transition into termination has no successor state of the task,
and its pair's target is the reward difference alone.  ``c`` (``reward_scale``) is the embedding
distance per unit of reward difference: with rewards divided by the running spread of the discounted
return (reward normalisation), ``c = 1`` puts two states whose values differ by that spread about 1
apart, the scale the default kernel (``beta_ker = 1``) resolves.
"""
from __future__ import annotations

import math
import numbers

import torch
from torch import Tensor

from torchrl_attention.functional.checks import _inspectable

__all__ = ["bisimulation_loss", "bisimulation_targets"]


def _check_unit(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a number in [0, 1], got {value!r}")
    return float(value)


def _check_positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 < value < math.inf:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def _described(t) -> str:
    return f"shape {tuple(t.shape)} of {t.dtype}" if isinstance(t, Tensor) else type(t).__name__


def _check_validate(validate) -> bool:
    if not isinstance(validate, bool):
        raise ValueError(f"validate must be a bool, got {validate!r}")
    return validate


def _check_inputs(embedding: Tensor | None, next_embedding: Tensor, reward: Tensor, terminated: Tensor,
                  pair: Tensor, gamma, reward_scale, validate) -> tuple[float, float]:
    gamma, reward_scale = _check_unit("gamma", gamma), _check_positive("reward_scale", reward_scale)
    named = {"next_embedding": next_embedding} if embedding is None else {"embedding": embedding,
                                                                          "next_embedding": next_embedding}
    for name, t in named.items():
        if not isinstance(t, Tensor) or not t.is_floating_point() or t.ndim != 2:
            raise ValueError(f"{name} must be a floating-point [B, d] tensor, got {_described(t)}")
    n = next_embedding.shape[0]
    if n == 0:
        raise ValueError("next_embedding has no rows: the metric needs at least one transition")
    if embedding is not None and embedding.shape != next_embedding.shape:
        raise ValueError(f"embedding has shape {tuple(embedding.shape)}, next_embedding {tuple(next_embedding.shape)}")
    if not isinstance(reward, Tensor) or not reward.is_floating_point() or reward.shape != (n,):
        raise ValueError(f"reward must be a floating-point [B] tensor with B = {n}, got {_described(reward)}")
    if not isinstance(terminated, Tensor) or terminated.dtype != torch.bool or terminated.shape != (n,):
        raise ValueError(f"terminated must be a bool [B] tensor with B = {n}, got {_described(terminated)}")
    if not isinstance(pair, Tensor) or pair.dtype not in (torch.int32, torch.int64) or pair.shape != (n,):
        raise ValueError(f"pair must be an integer [B] tensor with B = {n}, got {_described(pair)}")
    if _inspectable(pair, _check_validate(validate)):  # the checks that read values
        if not (0 <= int(pair.min()) and int(pair.max()) < n):
            raise ValueError(f"pair holds row indices outside [0, {n - 1}]")
        if not bool(torch.isfinite(reward).all()):
            raise ValueError("reward holds NaN or inf")
    return gamma, reward_scale


def _targets(next_embedding: Tensor, reward: Tensor, terminated: Tensor, pair: Tensor, gamma: float,
             reward_scale: float) -> Tensor:
    nxt = next_embedding.detach()
    successors = torch.linalg.vector_norm(nxt - nxt[pair], dim=-1)
    alive = ~(terminated | terminated[pair])
    return reward_scale * (reward - reward[pair]).abs() + gamma * successors * alive.to(nxt.dtype)


def bisimulation_targets(next_embedding: Tensor, reward: Tensor, terminated: Tensor, pair: Tensor, *,
                         gamma: float, reward_scale: float = 1.0, validate: bool = True) -> Tensor:
    """The sampled metric's targets ``T_i = c |r_i - r_j| + gamma (1 - t_i)(1 - t_j) ||phi(s'_i) - phi(s'_j)||``.

    Args:
        next_embedding: ``[B, d]`` the embeddings of the transitions' next states (taken without gradient).
        reward: ``[B]`` the transitions' rewards.
        terminated: ``[B]`` bool, whether each transition ended its episode in termination.
        pair: ``[B]`` the row ``j`` each row ``i`` is compared with.

    Keyword Args:
        gamma: the metric's discount, in ``[0, 1]``.
        reward_scale: ``c``, embedding distance per unit of reward difference, > 0.
        validate: run the checks that read tensor values (default ``True``): ``pair`` within the
            rows, no NaN or inf in ``reward``. ``False`` skips them (no host sync); types, dtypes and
            shapes are still checked.

    Returns:
        ``[B]``, ``next_embedding``'s dtype, no gradient.

    Examples:
        >>> nxt = torch.tensor([[0.0, 0.0], [3.0, 4.0]])
        >>> r, t = torch.tensor([1.0, 0.5]), torch.tensor([False, False])
        >>> bisimulation_targets(nxt, r, t, torch.tensor([1, 0]), gamma=0.5)  # 0.5 + 0.5 * 5
        tensor([3., 3.])
        >>> bisimulation_targets(nxt, r, torch.tensor([True, False]), torch.tensor([1, 0]), gamma=0.5)
        tensor([0.5000, 0.5000])
    """
    gamma, reward_scale = _check_inputs(None, next_embedding, reward, terminated, pair, gamma, reward_scale,
                                         validate)
    return _targets(next_embedding, reward.to(next_embedding.dtype), terminated, pair, gamma, reward_scale)


def bisimulation_loss(embedding: Tensor, next_embedding: Tensor, reward: Tensor, terminated: Tensor, pair: Tensor,
                      *, gamma: float, reward_scale: float = 1.0, validate: bool = True) -> Tensor:
    """``mean_i (||phi(s_i) - phi(s_j)|| - T_i)^2``: the embedding's distances regressed onto the sampled metric.

    The gradient flows through ``embedding`` only (the distance of each pair; a pair of equal
    embeddings, such as a row paired with itself, gives a zero gradient); the targets
    (:func:`bisimulation_targets`) take ``next_embedding`` without it.

    Args:
        embedding: ``[B, d]`` the embeddings of the transitions' states.
        next_embedding: ``[B, d]`` the embeddings of their next states.
        reward: ``[B]`` the transitions' rewards.
        terminated: ``[B]`` bool, whether each transition ended its episode in termination.
        pair: ``[B]`` the row ``j`` each row ``i`` is compared with (e.g. ``torch.randperm(B)``).

    Keyword Args:
        gamma: the metric's discount, in ``[0, 1]``.
        reward_scale: ``c``, embedding distance per unit of reward difference, > 0.
        validate: run the checks that read tensor values (default ``True``): ``pair`` within the
            rows, no NaN or inf in ``reward``. ``False`` skips them (no host sync); types, dtypes and
            shapes are still checked.

    Returns:
        A 0-dim tensor, ``embedding``'s dtype.

    Examples:
        >>> z = torch.tensor([[0.0, 0.0], [1.0, 0.0]])
        >>> nxt = torch.tensor([[0.0, 0.0], [3.0, 4.0]])
        >>> r, t = torch.tensor([1.0, 0.5]), torch.tensor([False, False])
        >>> bisimulation_loss(z, nxt, r, t, torch.tensor([1, 0]), gamma=0.5)  # distance 1, target 3
        tensor(4.)
    """
    gamma, reward_scale = _check_inputs(embedding, next_embedding, reward, terminated, pair, gamma, reward_scale,
                                         validate)
    target = _targets(next_embedding.to(embedding.dtype), reward.to(embedding.dtype), terminated, pair, gamma,
                      reward_scale)
    distance = torch.linalg.vector_norm(embedding - embedding[pair], dim=-1)
    return (distance - target).square().mean()
