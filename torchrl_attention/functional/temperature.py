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

:func:`calibrate_beta_shared` is the one-scalar form (docs/temperatures.md, design 4): the geometric mean
of the per-row betas of an evenly strided subset of the query rows (:func:`strided_rows`), and
:func:`calibrate_beta_ret` applies it to attention-GAE's soft transitions (their query rows and keys).
"""

from __future__ import annotations

import math
import warnings

import torch
from torch import Tensor

from torchrl_attention.functional.attention import _EXP_FLOOR, _WEIGHT_FLOOR, _chunk_rows
from torchrl_attention.functional.checks import (_check_attention_inputs, _check_matrix, _check_effective_keys,
                                                 _check_positive_int, _check_vector)
from torchrl_attention.functional.distances import _augment, _distance_rows

__all__ = ["calibrate_beta", "calibrate_beta_ret", "calibrate_beta_shared", "effective_keys", "strided_rows"]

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


def _effective_keys_given(function: str, effective_keys, target_keys):
    """A calibration's ``effective_keys``, or the value given under its older name ``target_keys`` (with a
    ``DeprecationWarning`` at the caller's line); both given is a ``ValueError``, neither a ``TypeError``."""
    if target_keys is None:
        if effective_keys is None:
            raise TypeError(f"{function}() missing the keyword argument 'effective_keys'")
        return effective_keys
    if effective_keys is not None:
        raise ValueError("effective_keys and target_keys are one argument (target_keys is its older name): "
                         "give effective_keys alone")
    warnings.warn(f"{function}(target_keys=...) is deprecated: the keyword is effective_keys (the same number)",
                  DeprecationWarning, stacklevel=3)
    return target_keys


def calibrate_beta(
    query: Tensor,
    keys: Tensor,
    *,
    effective_keys: float | None = None,
    beta_ker: float = 1.0,
    kernel: str = "rbf",
    exclude: Tensor | None = None,
    beta_range: tuple[float, float] = (1e-4, 1e8),
    steps: int = 30,
    chunk_size: int | None = None,
    validate: bool = True,
    target_keys: float | None = None,
) -> Tensor:
    """Per query row, the ``beta`` at which the attention's effective number of keys is ``effective_keys``.

    Bisection in ``log beta`` over ``beta_range``, ``steps`` halvings (the default's bracket, a factor
    ``1e12``, ends ``2.6e-8`` wide in ``log beta``), vectorised over rows; no gradient flows through the
    result (its inputs are detached).  A row whose target is out of reach ends at the bracket's end:
    fewer keys than ``effective_keys`` (or all equally near) at the lower end, a row whose nearest keys tie
    at the upper.  A row left with no key (``exclude``) ends at the lower end.

    Args:
        query: ``[M, d]`` query embeddings.
        keys: ``[N, d]`` key embeddings, N >= 1.

    Keyword Args:
        effective_keys: the effective number of keys ``1 / sum_j w_j^2`` wanted, >= 1 (required).
        beta_ker: kernel inverse width, > 0.
        kernel: ``"rbf"`` or ``"gaussian"`` (see :func:`~torchrl_attention.functional.attention_value`).
        exclude: optional ``[M]`` key index each query leaves out (``-1``: none), as in ``attention_value``.
        beta_range: ``(low, high)``, ``0 < low < high``, the bracket searched.
        steps: halvings of the bracket, >= 1.
        chunk_size: query rows per chunk (default: about 1M weights per chunk).
        validate: run the checks that read tensor values (default ``True``: no NaN or inf in
            ``query`` and ``keys``, ``exclude`` within ``[-1, N - 1]``); ``False`` skips them.
        target_keys: ``effective_keys``'s older name, deprecated (a ``DeprecationWarning``; not with
            ``effective_keys``).

    Returns:
        ``[M]`` betas of query's dtype, to pass to ``attention_value(..., beta=...)``.

    Examples:
        >>> from torchrl_attention.functional import attention_weights
        >>> query, keys = torch.zeros(1, 1), torch.arange(10.0).reshape(-1, 1) / 3
        >>> beta = calibrate_beta(query, keys, effective_keys=3.0)
        >>> effective_keys(attention_weights(query, keys, beta=beta)).round(decimals=4)
        tensor([3.])
    """
    effective_keys = _effective_keys_given("calibrate_beta", effective_keys, target_keys)
    _check_attention_inputs(query, keys, 1.0, beta_ker, exclude, kernel, validate=validate)
    _check_effective_keys(effective_keys)
    low, high = beta_range if isinstance(beta_range, (tuple, list)) and len(beta_range) == 2 else (None, None)
    if not (isinstance(low, (int, float)) and isinstance(high, (int, float)) and 0 < low < high < math.inf):
        raise ValueError(f"beta_range must be (low, high) with 0 < low < high < inf, got {beta_range!r}")
    _check_positive_int("steps", steps)
    rows = _chunk_rows(query.shape[0], keys.shape[0], chunk_size)
    out = []
    # out of place throughout (but _distance_rows' index_put_, which vmap batches): TorchRL's GAE calls a
    # critic under vmap
    with torch.no_grad():
        query, keys = query.detach(), keys.detach()
        q_aug, k_aug = _augment(query, keys)
        k_t = k_aug.T
        for start in range(0, query.shape[0], rows):
            stop = min(query.shape[0], start + rows)
            # log k = -beta_ker * d^2, each row's nearest keys exact: they decide n_eff at a large beta
            # (always: the bracket reaches 1e8; under vmap no norm could be read to decide otherwise)
            s = -beta_ker * _distance_rows(q_aug[start:stop], k_t, query[start:stop], keys)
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
                flat = u.sum(-1, keepdim=True).square() > effective_keys * u.square().sum(-1, keepdim=True)
                lo = torch.where(flat, mid, lo)  # too many keys: a larger beta
                hi = torch.where(flat, hi, mid)
            out.append(((lo + hi) / 2).exp().squeeze(-1))
    return torch.cat(out) if out else query.new_zeros(0)


def strided_rows(n_rows: int, max_rows: int) -> Tensor:
    """The rows a shared calibration reads: all ``n_rows`` if they are at most ``max_rows``, else
    ``max_rows`` of them evenly strided, ``floor(i * n_rows / max_rows)`` for ``i = 0 .. max_rows - 1``
    (the first row always, a stride of ``n_rows / max_rows``; deterministic, no random numbers).

    Args:
        n_rows: rows to choose from, >= 0.
        max_rows: most rows chosen, >= 1.

    Returns:
        ``[min(n_rows, max_rows)]`` increasing ``int64`` row indices.

    Examples:
        >>> strided_rows(10, 4)
        tensor([0, 2, 5, 7])
        >>> strided_rows(3, 4)
        tensor([0, 1, 2])
    """
    if not (isinstance(n_rows, int) and not isinstance(n_rows, bool) and n_rows >= 0):
        raise ValueError(f"n_rows must be an int >= 0, got {n_rows!r}")
    _check_positive_int("max_rows", max_rows)
    if n_rows <= max_rows:
        return torch.arange(n_rows)
    return torch.arange(max_rows) * n_rows // max_rows


def calibrate_beta_shared(
    query: Tensor,
    keys: Tensor,
    *,
    effective_keys: float | None = None,
    beta_ker: float = 1.0,
    kernel: str = "rbf",
    max_rows: int = 512,
    validate: bool = True,
    target_keys: float | None = None,
    **calibrate_kwargs,
) -> Tensor:
    """One ``beta`` for all query rows: the geometric mean of :func:`calibrate_beta`'s per-row betas over
    at most ``max_rows`` of them (:func:`strided_rows`).

    ``exp(mean_m log beta_m)``: the betas of a memory spread over orders of magnitude (dense regions need
    a larger beta than sparse ones), and the mean of ``log beta`` is the bisection's own scale.  The shared
    beta gives each row about ``effective_keys`` effective keys where the rows are alike; a row's own ``n_eff``
    at the shared beta is above the target where its region is sparser than the typical one, below where
    denser.  No key is left out.

    Args:
        query: ``[M, d]`` query embeddings, M >= 1.
        keys: ``[N, d]`` key embeddings, N >= 1.

    Keyword Args:
        effective_keys: the effective number of keys ``1 / sum_j w_j^2`` wanted per row, >= 1 (required).
        beta_ker: kernel inverse width, > 0.
        kernel: ``"rbf"`` or ``"gaussian"``.
        max_rows: most query rows calibrated, >= 1 (the cost is ``min(M, max_rows) * N`` per bisection step).
        validate: check that ``query`` and ``keys`` hold no NaN or inf (default ``True``; ``False``: not).
        target_keys: ``effective_keys``'s older name, deprecated (a ``DeprecationWarning``).
        **calibrate_kwargs: ``beta_range``, ``steps``, ``chunk_size`` of :func:`calibrate_beta`.

    Returns:
        A 0-dim tensor of query's dtype, > 0 (no gradient).

    Examples:
        >>> keys = torch.arange(10.0).reshape(-1, 1) / 3
        >>> beta = calibrate_beta_shared(torch.zeros(1, 1), keys, effective_keys=3.0)
        >>> beta.shape, bool(torch.isclose(beta, calibrate_beta(torch.zeros(1, 1), keys, effective_keys=3.0)[0]))
        (torch.Size([]), True)
    """
    effective_keys = _effective_keys_given("calibrate_beta_shared", effective_keys, target_keys)
    _check_matrix("query", query, validate=validate)
    if query.shape[0] == 0:
        raise ValueError("query is empty: a shared calibration needs at least one query row")
    _check_positive_int("max_rows", max_rows)
    rows = strided_rows(query.shape[0], max_rows).to(query.device)
    beta = calibrate_beta(query[rows], keys, effective_keys=effective_keys, beta_ker=beta_ker, kernel=kernel,
                          validate=validate, **calibrate_kwargs)
    return beta.log().mean().exp()


def calibrate_beta_ret(
    embedding: Tensor,
    next_embedding: Tensor,
    done: Tensor,
    terminated: Tensor,
    *,
    effective_keys: float | None = None,
    beta_ker: float = 1.0,
    kernel: str = "rbf",
    max_rows: int = 512,
    validate: bool = True,
    target_keys: float | None = None,
    **calibrate_kwargs,
) -> Tensor | None:
    """attention-GAE's ``beta_ret`` from the data: :func:`calibrate_beta_shared` over its soft transitions.

    The query rows are the next-state embeddings ``e'_i`` whose rows of W' are built (``terminated_i``
    false), in their order; the keys are those :func:`~torchrl_attention.functional.attention_gae` attends
    over with the same arguments: every state ``e_j``, then the next state of every dangling transition
    (``done`` or ``terminated``, and not ``terminated``).  No key is left out: a row of W' holds its true
    successor (``e_{i+1}`` or its own dangling key, at distance 0), so ``n_eff = 1`` is the hard-transition
    limit, and ``effective_keys`` counts the successor among the keys.

    Args:
        embedding: ``[N, d]`` embeddings of the states, N >= 1.
        next_embedding: ``[N, d]`` embeddings of the next states.
        done: ``[N]`` bool, as passed to ``attention_gae``.
        terminated: ``[N]`` bool, as passed to ``attention_gae``.

    Keyword Args:
        effective_keys: effective number of successors ``1 / sum_j W'_ij^2`` wanted, >= 1 (required).
        beta_ker: kernel inverse width, > 0.
        kernel: ``"rbf"`` or ``"gaussian"``, the soft transitions' kernel.
        max_rows: most query rows calibrated (:func:`strided_rows`), >= 1.
        validate: check that the embeddings hold no NaN or inf (default ``True``; ``False``: not).
        target_keys: ``effective_keys``'s older name, deprecated (a ``DeprecationWarning``).
        **calibrate_kwargs: ``beta_range``, ``steps``, ``chunk_size`` of :func:`calibrate_beta`.

    Returns:
        A 0-dim tensor of embedding's dtype, ``beta_ret`` to pass (as a float) to ``attention_gae``; ``None``
        if every transition is terminated (W' is zero whatever ``beta_ret``).

    Examples:
        >>> e = torch.arange(6.0).reshape(-1, 1) / 4
        >>> done = torch.tensor([False] * 5 + [True])
        >>> beta = calibrate_beta_ret(e, e + 0.25, done, torch.zeros(6, dtype=torch.bool), effective_keys=2.0)
        >>> beta.shape, bool(beta > 0)
        (torch.Size([]), True)
    """
    effective_keys = _effective_keys_given("calibrate_beta_ret", effective_keys, target_keys)
    _check_matrix("embedding", embedding, validate=validate)
    _check_matrix("next_embedding", next_embedding, validate=validate)
    n = embedding.shape[0]
    if next_embedding.shape[0] != n:
        raise ValueError(f"next_embedding has length {next_embedding.shape[0]}, expected {n}")
    for name, x in (("done", done), ("terminated", terminated)):
        _check_vector(name, x, n, flag=True)
    terminated = terminated.bool()
    dangling = (done.bool() | terminated) & ~terminated  # attention_gae's dangling transitions
    keys = torch.cat([embedding, next_embedding[dangling]])
    query = next_embedding[~terminated]
    if query.shape[0] == 0:
        return None
    return calibrate_beta_shared(query, keys, effective_keys=effective_keys, beta_ker=beta_ker, kernel=kernel,
                                 max_rows=max_rows, validate=validate, **calibrate_kwargs)
