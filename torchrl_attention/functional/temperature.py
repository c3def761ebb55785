"""Perplexity calibration of the attention's temperature, the t-SNE way (docs/temperatures.md, design 3).

For each query row m, :func:`calibrate_beta` finds the ``beta_m`` at which the row's effective number
of keys ``1 / sum_j w_mj^2`` (``w_m = softmax_j(beta_m * k_mj)``, or ``beta_m * log k_mj``) equals a
target: the same bandwidth in every region of the embedding, measured in keys rather than in distance.
``1 / sum_j w_j^2`` falls monotonically as ``beta`` grows (its log is ``2 log Z(beta) - log Z(2 beta)``,
whose derivative ``2 (E_beta[l] - E_2beta[l]) <= 0``), from the number of keys (``beta -> 0``) to the
number of nearest ties (``beta -> inf``), so bisection in ``log beta`` finds it: a fixed number of steps,
all rows at once, no gradient.

Subnormal-free: the logits are shifted by their row max and a weight below ``exp(-32)`` of its row's
largest is 0 (its square, which ``sum w^2`` needs, would fall below ``exp(-64)``); the effective number
of keys moves by at most ``N * exp(-32) ~ N * 1.3e-14`` of itself, below float32's resolution for any
memory under ~4 million keys.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from torchrl_attention.functional.attention import _EXP_FLOOR, _WEIGHT_FLOOR, _augment, _chunk_rows
from torchrl_attention.functional.checks import _check_attention_inputs, _check_positive_int

__all__ = ["calibrate_beta", "effective_keys"]

_CALIBRATION_FLOOR = _WEIGHT_FLOOR / 2  # a weight kept is >= e^-32 of its row's largest: its square is normal


def effective_keys(weights: Tensor) -> Tensor:
    """The effective number of keys of each row of attention weights, ``(sum_j w_j)^2 / sum_j w_j^2``.

    Args:
        weights: ``[M, N]`` non-negative weights (normalised or not).

    Returns:
        ``[M]``: between 1 (one key holds all the weight) and N (uniform).

    Examples:
        >>> effective_keys(torch.tensor([[0.25, 0.25, 0.25, 0.25], [1.0, 0.0, 0.0, 0.0]]))
        tensor([4., 1.])
    """
    return weights.sum(-1).square() / weights.square().sum(-1)


def calibrate_beta(
    query: Tensor,
    keys: Tensor,
    *,
    target_keys: float,
    beta_ker: float = 1.0,
    kernel: str = "rbf",
    exclude: Tensor | None = None,
    beta_range: tuple[float, float] = (1e-4, 1e8),
    steps: int = 30,
    chunk_size: int | None = None,
) -> Tensor:
    """Per query row, the ``beta`` at which the attention's effective number of keys is ``target_keys``.

    Bisection in ``log beta`` over ``beta_range``, ``steps`` halvings (the default's bracket, a factor
    ``1e12``, ends ``2.6e-8`` wide in ``log beta``), vectorised over rows; no gradient flows through the
    result (its inputs are detached).  A row whose target is out of reach ends at the bracket's end:
    fewer keys than ``target_keys`` (or all equally near) at the lower end, a row whose nearest keys tie
    at the upper.  A row left with no key (``exclude``) ends at the lower end.

    Args:
        query: ``[M, d]`` query embeddings.
        keys: ``[N, d]`` key embeddings, N >= 1.

    Keyword Args:
        target_keys: the effective number of keys ``1 / sum_j w_j^2`` wanted, >= 1.
        beta_ker: kernel inverse width, > 0.
        kernel: ``"rbf"`` or ``"gaussian"`` (see :func:`~torchrl_attention.functional.attention_value`).
        exclude: optional ``[M]`` key index each query leaves out (``-1``: none), as in ``attention_value``.
        beta_range: ``(low, high)``, ``0 < low < high``, the bracket searched.
        steps: halvings of the bracket, >= 1.
        chunk_size: query rows per chunk (default: about 1M weights per chunk).

    Returns:
        ``[M]`` betas of query's dtype, to pass to ``attention_value(..., beta=...)``.

    Examples:
        >>> from torchrl_attention.functional import attention_weights
        >>> query, keys = torch.zeros(1, 1), torch.arange(10.0).reshape(-1, 1) / 3
        >>> beta = calibrate_beta(query, keys, target_keys=3.0)
        >>> effective_keys(attention_weights(query, keys, beta=beta)).round(decimals=4)
        tensor([3.])
    """
    _check_attention_inputs(query, keys, 1.0, beta_ker, exclude, kernel)
    if not (isinstance(target_keys, (int, float)) and not isinstance(target_keys, bool)
            and math.isfinite(target_keys) and target_keys >= 1):
        raise ValueError(f"target_keys must be a number >= 1, got {target_keys!r}")
    low, high = beta_range if isinstance(beta_range, (tuple, list)) and len(beta_range) == 2 else (None, None)
    if not (isinstance(low, (int, float)) and isinstance(high, (int, float)) and 0 < low < high < math.inf):
        raise ValueError(f"beta_range must be (low, high) with 0 < low < high < inf, got {beta_range!r}")
    _check_positive_int("steps", steps)
    rows = _chunk_rows(query.shape[0], keys.shape[0], chunk_size)
    out = []
    with torch.no_grad():  # out of place throughout: TorchRL's GAE calls a critic under vmap
        q_aug, k_aug = _augment(query.detach(), keys.detach())
        q_aug, k_t = -beta_ker * q_aug, k_aug.T
        for start in range(0, query.shape[0], rows):
            stop = min(query.shape[0], start + rows)
            s = q_aug[start:stop] @ k_t  # -beta_ker * d^2 = log k
            s = s.clamp(_EXP_FLOOR, 0.0).exp() if kernel == "rbf" else s.clamp(max=0.0)
            if exclude is not None:
                hit = torch.nonzero(exclude[start:stop] >= 0).squeeze(-1)
                s = s.index_put((hit, exclude[start:stop][hit]), s.new_full((), float("-inf")))
            s = s - s.amax(-1, keepdim=True).nan_to_num(neginf=0.0)  # logits beta * s <= 0
            lo = s.new_full((stop - start, 1), math.log(low))
            hi = s.new_full((stop - start, 1), math.log(high))
            for _ in range(steps):
                mid = (lo + hi) / 2
                u = torch.nn.functional.threshold(s * mid.exp(), _CALIBRATION_FLOOR, float("-inf")).exp()
                flat = u.sum(-1, keepdim=True).square() > target_keys * u.square().sum(-1, keepdim=True)
                lo = torch.where(flat, mid, lo)  # too many keys: a larger beta
                hi = torch.where(flat, hi, mid)
            out.append(((lo + hi) / 2).exp().squeeze(-1))
    return torch.cat(out) if out else query.new_zeros(0)
