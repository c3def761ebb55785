"""Pure tensor math of attention over the past: kernel, attention values, attention-GAE.

Every function here takes flat tensors (leading dim N = transitions), keeps the
input dtype and device, has no hidden state and never modifies its inputs.
``tests/reference.py`` holds the slow float64 truths these are tested against.

The attention weights are a softmax of an exponential (the RBF kernel) scaled
by a large ``beta``: they are computed in log space (row max subtracted), with
the exponent clamped at ``-87`` before every ``exp``.  Clamping changes a weight
of at most ``exp(-87) ~ 1.6e-38`` (relative to the row's largest), far below
float32 resolution, and avoids PyTorch's slow CPU path for very negative inputs.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import torch
from torch import Tensor

__all__ = ["rbf_kernel", "attention_value", "attention_weights", "attention_gae", "segment_returns",
           "SolveInfo"]

_EXP_FLOOR = -87.0  # exp(-87) ~ 1.6e-38; below it CPU exp is ~10x slower
_CHUNK_ELEMENTS = 1 << 20  # ~4 MB of float32 per chunk of an attention matrix: its passes stay in cache
_MAX_DENSE_ELEMENTS = 1 << 28  # 1 GiB of float32: beyond this the exact path refuses
# W' is stored sparse (CSR, int32 indices) while at most this share of a chunk's weights matter.
# A CSR matvec costs ~0.5 ns per kept weight here, a dense one ~0.23 ns per entry, but building
# the CSR costs more than the dense rows: on training batches (15% dense) CSR took 1.4-3.2 s, dense 0.9-1.2 s
_SPARSE_DENSITY = 0.1


# --------------------------------------------------------------------------- checks


_is_wrapped = getattr(torch._C._functorch, "is_functorch_wrapped_tensor", lambda x: False)


def _inspectable(x: Tensor) -> bool:
    """False under ``torch.vmap`` / ``torch.func`` transforms, where a tensor's values cannot
    drive Python control flow (TorchRL's GAE calls value networks under vmap): the NaN/inf
    checks are skipped there, the shape checks still run."""
    return not _is_wrapped(x)


def _all_finite(x: Tensor) -> bool:
    """One reduction instead of an elementwise test: a NaN or inf anywhere makes the sum non-finite
    (the full test runs only then, to tell an overflowing sum from a bad entry)."""
    return bool(torch.isfinite(x.sum())) or bool(torch.isfinite(x).all())


def _check_matrix(name: str, x: Tensor) -> None:
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 2:
        raise ValueError(f"{name} must have shape [N, d] (2 dims), got shape {tuple(x.shape)}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got {x.dtype}")
    if _inspectable(x) and not _all_finite(x):
        raise ValueError(f"{name} contains NaN or inf")


def _check_vector(name: str, x: Tensor, n: int, *, flag: bool = False) -> None:
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 1:
        raise ValueError(f"{name} must be flat with shape [{n}], got shape {tuple(x.shape)}")
    if x.shape[0] != n:
        raise ValueError(f"{name} has length {x.shape[0]}, expected {n}")
    if not flag and not x.is_floating_point():
        raise ValueError(f"{name} must be a finite floating-point tensor, got {x.dtype}")
    if not flag and _inspectable(x) and not _all_finite(x):
        raise ValueError(f"{name} must be a finite floating-point tensor: it contains NaN or inf")


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _check_unit(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")


def _check_same_dim(name_a: str, a: Tensor, name_b: str, b: Tensor) -> None:
    if a.shape[-1] != b.shape[-1]:
        raise ValueError(
            f"{name_a} and {name_b} have different embedding dims ({a.shape[-1]} and {b.shape[-1]})"
        )
    if a.dtype != b.dtype:
        raise ValueError(f"{name_a} and {name_b} have different dtypes ({a.dtype} and {b.dtype})")


# --------------------------------------------------------------------------- kernel


def _sq_dist(a: Tensor, b: Tensor) -> Tensor:
    """Squared Euclidean distances [M, N] by one matrix product, clamped at 0."""
    d2 = torch.addmm((a * a).sum(-1, keepdim=True), a, b.T, alpha=-2.0)
    return (d2 + (b * b).sum(-1)).clamp_min(0.0)


def _augment(a: Tensor, b: Tensor) -> tuple[Tensor, Tensor]:
    """``(a', b')`` with ``a' @ b'.T = ||a_m - b_n||^2``: the whole distance matrix in one product
    (``a' = [a, |a|^2, 1]``, ``b' = [-2 b, 1, |b|^2]``).  Entries may be rounded a hair below 0."""
    one_a, one_b = a.new_ones(a.shape[0], 1), b.new_ones(b.shape[0], 1)
    return (torch.cat([a, (a * a).sum(-1, keepdim=True), one_a], -1),
            torch.cat([-2.0 * b, one_b, (b * b).sum(-1, keepdim=True)], -1))


def rbf_kernel(a: Tensor, b: Tensor, *, beta_ker: float = 1.0) -> Tensor:
    """RBF kernel ``k(a_m, b_n) = exp(-beta_ker * ||a_m - b_n||^2)``.

    Args:
        a: tensor of shape ``[M, d]``.
        b: tensor of shape ``[N, d]``.

    Keyword Args:
        beta_ker: kernel inverse width, > 0.

    Returns:
        Tensor of shape ``[M, N]`` with values in ``(0, 1]``.

    Examples:
        >>> a = torch.tensor([[0.0, 0.0]])
        >>> b = torch.tensor([[0.0, 0.0], [1.0, 0.0]])
        >>> rbf_kernel(a, b, beta_ker=2.0)
        tensor([[1.0000, 0.1353]])
    """
    _check_matrix("a", a)
    _check_matrix("b", b)
    _check_same_dim("a", a, "b", b)
    _check_positive("beta_ker", beta_ker)
    return torch.exp(-beta_ker * _sq_dist(a, b))


def _log_weights(query: Tensor, keys: Tensor, beta: float, beta_ker: float) -> Tensor:
    """Unnormalised log attention weights ``beta * k(q, key)``, row max subtracted, clamped."""
    logits = _sq_dist(query, keys).mul_(-beta_ker).clamp_(min=_EXP_FLOOR).exp_().mul_(beta)
    return logits.sub_(logits.amax(-1, keepdim=True)).clamp_(min=_EXP_FLOOR)


def _chunk_rows(n_rows: int, n_cols: int, chunk_size: int | None) -> int:
    if chunk_size is not None:
        if not (isinstance(chunk_size, int) and chunk_size > 0):
            raise ValueError(f"chunk_size must be a positive int, got {chunk_size!r}")
        return chunk_size
    return max(1, min(n_rows, _CHUNK_ELEMENTS // max(n_cols, 1)))


# --------------------------------------------------------------------------- attention value


def _check_attention_inputs(query, keys, beta, beta_ker, exclude) -> None:
    _check_matrix("query", query)
    _check_matrix("keys", keys)
    if keys.shape[0] == 0:
        raise ValueError("keys is empty: attention needs at least one key")
    _check_same_dim("query", query, "keys", keys)
    _check_positive("beta", beta)
    _check_positive("beta_ker", beta_ker)
    if exclude is not None:
        if not isinstance(exclude, Tensor) or exclude.dtype not in (torch.int32, torch.int64):
            raise ValueError("exclude must be an integer tensor of key indices (-1: none)")
        if exclude.shape != (query.shape[0],):
            raise ValueError(f"exclude must have shape [{query.shape[0]}], got {tuple(exclude.shape)}")
        if ((exclude < -1) | (exclude >= keys.shape[0])).any():
            raise ValueError(f"exclude holds indices outside [-1, {keys.shape[0] - 1}]")


def _weights(query: Tensor, keys: Tensor, beta: float, beta_ker: float, exclude) -> tuple[Tensor, Tensor]:
    """Normalised attention weights [M, N] (excluded entries exactly zero) and the kernel values.

    ``-beta_ker * d^2`` comes from one matrix product of augmented vectors, the softmax is
    PyTorch's fused one.  For ``beta > 87`` the logits are shifted by their row max (the excluded
    key left out of it) and clamped at -87, to stay off the slow ``exp`` path.  ``exclude`` is
    applied by index, one entry per row, not as an [M, N] mask.  Differentiable by autograd
    (:func:`attention_weights`); :class:`_AttentionValue` uses it as its forward.
    """
    q_aug, k_aug = _augment(query, keys)
    kern = ((-beta_ker * q_aug) @ k_aug.T).clamp(_EXP_FLOOR, 0.0).exp_()  # (vmap has no clamp_)
    logits = kern * beta
    if exclude is not None:
        rows = torch.nonzero(exclude >= 0).squeeze(-1)
        left_out = (rows, exclude[rows])
        logits.index_put_(left_out, logits.new_zeros(()))  # logits >= 0: 0 never raises the max
    if beta > -_EXP_FLOOR:
        logits = (logits - logits.amax(-1, keepdim=True).detach()).clamp(min=_EXP_FLOOR)
    if exclude is not None:
        logits.index_put_(left_out, logits.new_full((), float("-inf")))
    w = torch.softmax(logits, dim=-1)
    if exclude is not None and keys.shape[0] == 1:
        w = torch.nan_to_num(w, nan=0.0)
    return w, kern


class _AttentionValue(torch.autograd.Function):
    """``softmax_j(beta * exp(-beta_ker * ||q - k_j||^2)) @ v`` with a hand-written backward.

    Autograd through the generic ops keeps five [M, N] intermediates and runs a dozen passes
    over them; the analytic gradient needs the weights ``w`` and kernel values ``kern`` only::

        G      = -beta * beta_ker * g * w * kern * (v - out)        [M, N]
        dL/dq  = 2 * (q * G.sum(1) - G @ keys),   dL/dkeys = 2 * (keys * G.sum(0) - G.T @ q)
        dL/dv  = w.T @ g
    """

    generate_vmap_rule = True

    @staticmethod
    def forward(query, keys, values, exclude, beta, beta_ker):
        w, kern = _weights(query, keys, beta, beta_ker, exclude)
        return w @ values, w, kern

    @staticmethod
    def setup_context(ctx, inputs, output):
        query, keys, values, _, beta, beta_ker = inputs
        out, w, kern = output
        ctx.save_for_backward(query, keys, values, out, w, kern)
        ctx.scale = -beta * beta_ker
        ctx.mark_non_differentiable(w, kern)
        ctx.set_materialize_grads(False)

    @staticmethod
    def backward(ctx, grad_out, _grad_w, _grad_kern):
        query, keys, values, out, w, kern = ctx.saved_tensors
        grad_query = grad_keys = grad_values = None
        if grad_out is None:
            return None, None, None, None, None, None
        if ctx.needs_input_grad[0] or ctx.needs_input_grad[1]:
            # G itself, then one matrix product per side (a third of the FLOPs of expanding G's
            # product with the keys into w-products: these [M, d] products are most of the cost)
            grad = (w * kern).mul_((ctx.scale * grad_out).unsqueeze(-1))
            grad.mul_(values.unsqueeze(0) - out.unsqueeze(-1))
            if ctx.needs_input_grad[0]:
                grad_query = 2.0 * (query * grad.sum(1, keepdim=True) - grad @ keys)
            if ctx.needs_input_grad[1]:
                grad_keys = 2.0 * (keys * grad.sum(0).unsqueeze(-1) - grad.T @ query)
        if ctx.needs_input_grad[2]:
            grad_values = w.T @ grad_out
        return grad_query, grad_keys, grad_values, None, None, None


def attention_weights(
    query: Tensor,
    keys: Tensor,
    *,
    beta: float,
    beta_ker: float = 1.0,
    exclude: Tensor | None = None,
) -> Tensor:
    """Dense attention weights ``softmax_j(beta * k(query_m, keys_j))``.

    Args:
        query: ``[M, d]``.
        keys: ``[N, d]``, N >= 1.

    Keyword Args:
        beta: softmax inverse temperature, > 0.
        beta_ker: kernel inverse width, > 0.
        exclude: optional ``[M]`` integer tensor; ``exclude[m]`` is the index of a key that
            query m must not attend to (``-1``: none).  A row left with no key is all zeros.

    Returns:
        ``[M, N]`` weights; each row sums to one (or is zero, see ``exclude``).

    Examples:
        >>> w = attention_weights(torch.zeros(1, 2), torch.tensor([[0.0, 0.0], [3.0, 0.0]]), beta=1.0)
        >>> w.sum().item()
        1.0
    """
    _check_attention_inputs(query, keys, beta, beta_ker, exclude)
    return _weights(query, keys, beta, beta_ker, exclude)[0]


def attention_value(
    query: Tensor,
    keys: Tensor,
    values: Tensor,
    *,
    beta: float,
    beta_ker: float = 1.0,
    exclude: Tensor | None = None,
    chunk_size: int | None = None,
) -> Tensor:
    """Attention average of stored values: ``V(q) = sum_j softmax_j(beta * k(q, key_j)) * v_j``.

    Differentiable in ``query``, ``keys`` and ``values``.  The query rows are processed in
    chunks so that at most about ``chunk_size * N`` weights exist at a time (without grad).

    Args:
        query: ``[M, d]`` query embeddings.
        keys: ``[N, d]`` key embeddings, N >= 1.
        values: ``[N]`` value of each key.

    Keyword Args:
        beta: softmax inverse temperature, > 0 (beta_critic = 10 in the thesis).
        beta_ker: kernel inverse width, > 0.
        exclude: optional ``[M]`` integer tensor, ``exclude[m]`` = index of a key that query m
            must not attend to (leave-one-out), ``-1`` for none.  A query left with no key
            (N = 1 and that key excluded) gets the value 0.
        chunk_size: query rows per chunk (default: about 1M weights per chunk).

    Returns:
        ``[M]`` attention values.

    Examples:
        >>> keys = torch.tensor([[0.0], [10.0]])
        >>> values = torch.tensor([1.0, 5.0])
        >>> attention_value(torch.tensor([[0.0], [10.0]]), keys, values, beta=10.0)
        tensor([1.0002, 4.9998])
        >>> attention_value(torch.tensor([[0.0]]), keys, values, beta=10.0, exclude=torch.tensor([0]))
        tensor([5.])
    """
    _check_attention_inputs(query, keys, beta, beta_ker, exclude)
    _check_vector("values", values, keys.shape[0])
    if values.dtype != keys.dtype:
        raise ValueError(f"values has dtype {values.dtype}, keys has {keys.dtype}")
    rows = _chunk_rows(query.shape[0], keys.shape[0], chunk_size)
    inputs = (query, keys, values)
    if not (torch.is_grad_enabled() and any(x.requires_grad for x in inputs)) and not any(map(_is_wrapped, inputs)):
        return _attention_value_no_grad(query, keys, values, exclude, float(beta), float(beta_ker), rows)
    out = []
    for start in range(0, query.shape[0], rows):
        ex = None if exclude is None else exclude[start : start + rows]
        out.append(_AttentionValue.apply(query[start : start + rows], keys, values, ex, float(beta), float(beta_ker))[0])
    return torch.cat(out) if out else query.new_zeros(0)


def _attention_value_no_grad(query, keys, values, exclude, beta, beta_ker, rows) -> Tensor:
    """:func:`attention_value` without autograd (the estimator's values), chunk by chunk in one
    reused buffer, in place: kernel, ``exp(beta * (k - shift))`` and ``(u @ v) / sum(u)``, the
    softmax without normalising the weights.  ``shift`` is ``1`` (the kernel's largest value)
    while ``beta <= 87``: the weights then lie in ``[exp(-beta), 1]``, no overflow and no
    underflow; above that, each row's largest kernel value, as in :func:`_weights`."""
    q_aug, k_aug = _augment(query, keys)
    q_aug.mul_(-beta_ker)
    k_t = k_aug.T.contiguous()
    out = query.new_empty(query.shape[0])
    buffer = query.new_empty(min(rows, query.shape[0]), keys.shape[0])
    for start in range(0, query.shape[0], rows):
        stop = min(query.shape[0], start + rows)
        u = torch.matmul(q_aug[start:stop], k_t, out=buffer[: stop - start])
        u.clamp_(_EXP_FLOOR, 0.0).exp_()
        if exclude is not None:
            ex = exclude[start:stop]
            hit = torch.nonzero(ex >= 0).squeeze(-1)
            u[hit, ex[hit]] = 0.0  # kernel values are > 0: 0 never raises a row's largest
        shift = u.amax(-1, keepdim=True) if beta > -_EXP_FLOOR else 1.0
        u.sub_(shift).mul_(beta).clamp_(min=_EXP_FLOOR).exp_()
        if exclude is not None:
            u[hit, ex[hit]] = 0.0
        total = u.sum(-1)
        torch.div(u @ values, total, out=out[start:stop])
        if exclude is not None:  # a row left with no key (one key, excluded): value 0
            out[start:stop].masked_fill_(total == 0, 0.0)
    return out


# --------------------------------------------------------------------------- attention-GAE


@dataclass
class SolveInfo:
    """What :func:`attention_gae` did, returned when ``return_info=True``.

    Attributes:
        solver: ``"gmres"``, ``"fixed_point"``, ``"dense"`` or ``"trajectory"``.
        iterations: matrix-vector products used by the iterative solver (0 otherwise).
        residual: final relative residual ``||delta - (I - gamma*lmbda*W_TT) A|| / ||delta||``.
        dropped_mass: ``[N]`` softmax mass of each row of W' left out: outside its top-k keys
            when ``topk`` is set, plus the bound on what ``prune`` skipped (see attention_gae).
        nnz: weights of W' kept.
        sparse: whether W' was held as a sparse (CSR) matrix rather than a dense one.
    """

    solver: str
    iterations: int
    residual: float
    dropped_mass: Tensor = field(repr=False)
    nnz: int = 0
    sparse: bool = False


def _d2_cut(k_max: Tensor, beta_ret: float, beta_ker: float, log_prune: float) -> Tensor:
    """The ``d^2`` beyond which a weight falls below ``prune`` relative to a row whose largest
    kernel value is ``k_max`` (``inf`` when every key matters)::

        beta * (k - k_max) >= log(prune)  <=>  d2 <= -log(k_max + log(prune) / beta) / beta_ker
    """
    k_cut = k_max + log_prune / beta_ret
    return torch.where(k_cut > 0, -torch.log(k_cut.clamp_min(torch.finfo(k_max.dtype).tiny)) / beta_ker,
                       torch.full_like(k_cut, float("inf")))


def _bound_cut(next_embedding, keys, successor, live, beta_ret, beta_ker, log_prune) -> Tensor:
    """Per-row ``d^2`` cut ``[N, 1]`` that keeps every key that can matter, found before any row minimum.

    The distance ``u`` to any one key (``successor``: the next transition's state, or the row's own
    dangling key) bounds the row's smallest distance from above, so the cut computed from ``u``
    is at least the exact one.  ``u`` gets a margin for the rounding of the augmented product
    the distances are later computed with.  Rows without a successor keep everything (``inf``);
    terminated rows keep nothing (``-inf``: they are zeroed anyway).
    """
    has = successor >= 0
    other = keys[successor.clamp_min(0)]
    u = (next_embedding - other).square().sum(-1)
    scale = next_embedding.square().sum(-1) + other.square().sum(-1) + 1.0
    u = u + 4.0 * (keys.shape[1] + 8) * torch.finfo(u.dtype).eps * scale
    cut = torch.where(has, _d2_cut(torch.exp(-beta_ker * u), beta_ret, beta_ker, log_prune),
                      torch.full_like(u, float("inf")))
    return torch.where(live, cut, torch.full_like(u, float("-inf"))).unsqueeze(-1)


def _csr(rows: Tensor, cols: Tensor, vals: Tensor, n_rows: int, n_cols: int) -> Tensor:
    """A CSR matrix from row-sorted triplets (PyTorch's CSR support is marked beta: silence that).

    Indices are int32 when they fit: PyTorch's CPU CSR matvec is ~10x faster with them."""
    crow = torch.zeros(n_rows + 1, dtype=torch.long, device=vals.device)
    crow[1:] = torch.bincount(rows, minlength=n_rows).cumsum(0)
    if max(n_rows, n_cols, vals.numel()) < torch.iinfo(torch.int32).max:
        crow, cols = crow.to(torch.int32), cols.to(torch.int32)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta")
        return torch.sparse_csr_tensor(crow, cols, vals, size=(n_rows, n_cols), check_invariants=False)


class _SoftTransitions:
    """The soft-transition matrix W' [N, N + D] of attention_gae, split into the block over
    transition keys (``W'_TT``) and the block over dangling keys.

    Rows are computed chunk by chunk from squared distances.  A weight that cannot reach
    ``prune`` relative to its row's largest weight (``beta*(k - k_max) < log(prune)``) is never
    exponentiated: that needs ``d^2`` above a per-row cut, found before any ``exp``.  The kept
    weights are stored sparse (CSR) while they are at most 10% of each chunk; from the first
    chunk where more matter, W' is dense and its remaining rows keep every weight (computing
    them all is then cheaper than finding the few to skip).  The mass pruned from a row is at
    most ``(number pruned) * prune / (row sum)``; ``dropped_mass`` reports that bound.
    With ``topk``, each row keeps its ``topk`` nearest keys, renormalised, and ``dropped_mass``
    is the softmax mass outside them (exact up to the same ``prune`` bound).

    ``successor_weight[t]`` is ``W'[t, successor[t]]`` where the successor is a transition key
    (0 elsewhere): the diagonal that GMRES's preconditioner inverts.
    """

    def __init__(self, next_embedding, keys, n, terminated, beta_ret, beta_ker, topk, prune, chunk_size,
                 successor=None, workspace=None):
        n_keys = keys.shape[0]
        self.n, self.n_keys = n, n_keys
        dtype, device = next_embedding.dtype, next_embedding.device
        live = ~terminated
        log_prune = math.log(prune)
        topk = None if topk is None else min(topk, n_keys)
        rows_per_chunk = _chunk_rows(n, n_keys, chunk_size)
        self.dropped_mass = next_embedding.new_zeros(n)
        queries, keys_t = _augment(next_embedding, keys)
        keys_t = keys_t.T.contiguous()
        # exact path: a cut found before the distances, from an upper bound on each row's nearest
        # key (its successor's distance), keeps a superset of the keys that matter; only rows whose
        # superset is large need the full row minimum
        d2_bound = None if topk is not None or successor is None else _bound_cut(
            next_embedding, keys, successor, live, beta_ret, beta_ker, log_prune)
        full, triplets, nnz = None, [], 0  # full: the dense W', allocated at the first dense chunk
        buffer = None
        for start in range(0, n, rows_per_chunk):
            stop = min(n, start + rows_per_chunk)
            if full is not None:  # W' is dense: the distances go straight into its rows, all kept
                d2 = torch.matmul(queries[start:stop], keys_t, out=full[start:stop])
                self._dense_rows(d2, beta_ret, beta_ker)
                nnz += d2.numel()
                continue
            if buffer is None:  # one buffer for every chunk: thousands of fresh blocks fragment the heap
                buffer = next_embedding.new_empty(rows_per_chunk, n_keys)
            d2 = torch.matmul(queries[start:stop], keys_t, out=buffer[: stop - start])
            # d2 may be rounded a hair below 0: every use below clamps it at 0 the same way
            if topk is not None:
                near_d2, near = torch.topk(d2, topk, dim=-1, largest=False, sorted=False)
                near_d2 = near_d2.clamp_min(0.0)
                d2_min = near_d2.amin(-1, keepdim=True)
            else:
                if d2_bound is not None:
                    flat = (d2 <= d2_bound[start:stop]).view(-1).nonzero().squeeze(-1)
                    if flat.numel() <= _SPARSE_DENSITY * d2.numel():
                        r = flat // n_keys
                        nnz += self._sparse_rows(triplets, start, stop, r, flat - r * n_keys,
                                                 d2.view(-1)[flat].clamp_min_(0.0),
                                                 n_keys, beta_ret, beta_ker, log_prune, prune)
                        continue
                d2_min = d2.amin(-1, keepdim=True).clamp_min(0.0)
            k_max = torch.exp(-beta_ker * d2_min)
            d2_cut = _d2_cut(k_max, beta_ret, beta_ker, log_prune)  # keys beyond it never matter
            if topk is not None:
                kept = torch.exp(beta_ret * (torch.exp(-beta_ker * near_d2) - k_max))
                kept_sum = kept.sum(-1)
                row_sum = kept_sum.clone()
                # rows whose k-th nearest key still matters have mass beyond the top k: sum it all
                spill = torch.nonzero(near_d2.amax(-1) <= d2_cut.squeeze(-1)).flatten()
                if spill.numel():
                    sub = d2[spill]
                    w = torch.exp(beta_ret * (torch.exp(-beta_ker * sub.clamp(0.0, -_EXP_FLOOR / beta_ker))
                                              - k_max[spill]).clamp(min=_EXP_FLOOR))
                    row_sum[spill] = w.masked_fill(sub > d2_cut[spill], 0.0).sum(-1)
                n_kept = torch.full_like(kept_sum, float(topk))
                n_kept[spill] = (d2[spill] <= d2_cut[spill]).sum(-1).to(dtype)
                self.dropped_mass[start:stop] = ((1.0 - kept_sum / row_sum).clamp_min(0.0)
                                                 + (n_keys - n_kept) * prune / row_sum)
                order = torch.argsort(near, dim=-1)  # CSR wants sorted columns in each row
                triplets.append((torch.arange(start, stop, device=device).repeat_interleave(topk),
                                 torch.gather(near, -1, order).reshape(-1),
                                 torch.gather(kept / kept_sum.unsqueeze(-1), -1, order).reshape(-1)))
                nnz += kept.numel()
                continue
            keep = d2 <= d2_cut
            n_keep = int(torch.count_nonzero(keep))
            if n_keep > _SPARSE_DENSITY * d2.numel():
                # many weights matter: W' becomes dense from this chunk on (rows before it are
                # sparse ones, zero but for the triplets scattered in at the end)
                if n * n_keys > _MAX_DENSE_ELEMENTS:
                    raise ValueError(
                        f"the exact attention matrix has {n}x{n_keys} weights that matter; "
                        f"pass topk=<int> for memories this large"
                    )
                full = (workspace[: n * n_keys].view(n, n_keys) if workspace is not None
                        else next_embedding.new_empty(n, n_keys))
                full[:start].zero_()
                full[start:stop] = d2
                self._dense_rows(full[start:stop], beta_ret, beta_ker)
                buffer = None
                nnz += d2.numel()
                continue
            flat = keep.view(-1).nonzero().squeeze(-1)
            r = flat // n_keys
            nnz += self._sparse_rows(triplets, start, stop, r, flat - r * n_keys, d2.view(-1)[flat].clamp_min_(0.0),
                                     n_keys, beta_ret, beta_ker, log_prune, prune)
        self.dropped_mass.mul_(live)
        self.nnz = nnz
        live_w = live.to(dtype)
        rows = torch.arange(n, device=device)
        on_transition = (successor >= 0) & (successor < n) if successor is not None else None
        if full is not None:
            for r, c, v in triplets:
                full[r, c] = v
            if not live.all():
                full.index_fill_(0, rows[~live], 0.0)
            self.matrix = full
            self.sparse = False
            if successor is not None:
                self.successor_weight = torch.where(on_transition, full[rows, successor.clamp(0, n - 1)], 0.0)
        else:
            if triplets:
                r, c, v = (torch.cat(x) for x in zip(*triplets))
            else:
                r = c = torch.zeros(0, dtype=torch.long, device=device)
                v = next_embedding.new_zeros(0)
            if not live.all():
                v = v * live_w[r]
            self.matrix = _csr(r, c, v, n, n_keys)  # one matrix over all keys: no split copies
            self.sparse = True
            if successor is not None:  # at most one entry per row is its successor's
                hit = (c == successor[r]) & on_transition[r]
                self.successor_weight = next_embedding.new_zeros(n).index_put_((r[hit],), v[hit])
        if successor is None:
            self.successor_weight = None

    @staticmethod
    def _dense_rows(d2, beta_ret, beta_ker):
        """Rows of W' from their squared distances, in place, every weight kept (exp arguments
        floored at -87: a weight below e^-87 of its row's largest is rounded up, not dropped)."""
        k_max = torch.exp(-beta_ker * d2.amin(-1, keepdim=True).clamp_min(0.0))
        w = d2.mul_(-beta_ker).clamp_(_EXP_FLOOR, 0.0).exp_().sub_(k_max).mul_(beta_ret)
        w = w.clamp_(min=_EXP_FLOOR).exp_()
        w.div_(w.sum(-1, keepdim=True))

    def _sparse_rows(self, triplets, start, stop, r, c, d2, n_keys, beta_ret, beta_ker, log_prune, prune):
        """Rows ``start:stop`` from candidate entries ``(r, c)`` with distances ``d2`` (the kept
        keys, or a superset of them holding each row's nearest): the exact row cut, then the
        weights, as CSR triplets.  Returns the number of weights kept."""
        rows = stop - start
        d2_min = d2.new_full((rows,), float("inf")).scatter_reduce_(0, r, d2, "amin")
        k_max = torch.exp(-beta_ker * d2_min)
        sel = d2 <= _d2_cut(k_max, beta_ret, beta_ker, log_prune)[r]
        if not bool(sel.all()):  # the bound was loose somewhere
            r, c, d2 = r[sel], c[sel], d2[sel]
        w = torch.exp(beta_ret * (torch.exp(-beta_ker * d2) - k_max[r]))
        row_sum = d2.new_zeros(rows).index_add_(0, r, w)
        n_kept = torch.bincount(r, minlength=rows)
        triplets.append((r + start, c, w / row_sum[r]))
        # rows with no candidate are terminated ones (zeroed below): nothing dropped
        self.dropped_mass[start:stop] = torch.where(
            row_sum > 0, (n_keys - n_kept) * prune / row_sum.clamp_min(torch.finfo(d2.dtype).tiny), 0.0)
        return w.numel()

    def apply(self, key_values: Tensor) -> Tensor:
        """``W' @ V(keys)`` over all N + D keys."""
        return self.matrix @ key_values

    def apply_transitions(self, x: Tensor) -> Tensor:
        """``W'_TT @ x``: the block of W' over transition keys only."""
        if not self.sparse:
            return self.matrix[:, : self.n] @ x  # a view: gemv reads strided rows at full speed
        if self.n_keys > self.n:  # the dangling keys' columns meet zeros (D is small)
            x = torch.cat([x, x.new_zeros(self.n_keys - self.n)])
        return self.matrix @ x

    def dense_transitions(self) -> Tensor:
        dense = self.matrix.to_dense() if self.sparse else self.matrix
        return dense[:, : self.n].clone()

    def dense_dangling(self) -> Tensor:
        dense = self.matrix.to_dense() if self.sparse else self.matrix
        return dense[:, self.n :].clone()


def _default_tol(dtype: torch.dtype) -> float:
    return 1e-10 if dtype == torch.float64 else 1e-6


def _gmres(matvec, b: Tensor, *, tol: float, max_iter: int, restart: int = 40, precondition=None):
    """Restarted GMRES for ``(I - M) x = b``, ``matvec(x) = M x``, Givens-rotation residuals.

    ``precondition(y)`` (optional) applies an approximate inverse P of ``I - M``; GMRES then
    solves ``(I - M) P y = b`` and returns ``x = P y`` (right preconditioning: the residual it
    measures is the true one, ``b - (I - M) x``).  Stops when the relative residual
    ``||b - (I - M) x|| / ||b||`` is at most ``tol``, checked on the true residual at each
    restart, or when a whole restart cycle no longer reduces it (stagnation: rounding or a
    singular system), or after ``max_iter`` products.  Returns (x, matrix-vector products,
    residual); the caller judges the residual.
    """
    def operator(y):
        x = y if precondition is None else precondition(y)
        return x - matvec(x)

    b_norm = float(torch.linalg.vector_norm(b))
    y = torch.zeros_like(b)
    if b_norm == 0.0:
        return y, 0, 0.0
    iterations, r, previous = 0, b.clone(), float("inf")
    while True:
        r_norm = float(torch.linalg.vector_norm(r))
        if r_norm <= tol * b_norm or iterations >= max_iter or r_norm > 0.999 * previous:
            return (y if precondition is None else precondition(y)), iterations, r_norm / b_norm
        previous = r_norm
        m = min(restart, max_iter - iterations)
        basis = b.new_zeros(m + 1, b.shape[0])
        basis[0] = r / r_norm
        hess = [[0.0] * m for _ in range(m + 1)]
        cs, sn = [0.0] * m, [0.0] * m
        g = [r_norm] + [0.0] * m
        used = 0
        for j in range(m):
            w = operator(basis[j])
            iterations += 1
            for _ in range(2):  # classical Gram-Schmidt, twice
                h = basis[: j + 1] @ w
                w = w - h @ basis[: j + 1]
                for i, hi in enumerate(h.tolist()):
                    hess[i][j] += hi
            h_next = float(torch.linalg.vector_norm(w))
            for i in range(j):  # apply the earlier rotations to the new column
                a, c = hess[i][j], hess[i + 1][j]
                hess[i][j], hess[i + 1][j] = cs[i] * a + sn[i] * c, -sn[i] * a + cs[i] * c
            denom = math.hypot(hess[j][j], h_next)
            if denom == 0.0:  # (I - M) is singular on the Krylov space: keep the columns before
                break
            cs[j], sn[j] = hess[j][j] / denom, h_next / denom
            hess[j][j] = denom
            g[j], g[j + 1] = cs[j] * g[j], -sn[j] * g[j]
            used = j + 1
            if abs(g[j + 1]) <= 0.5 * tol * b_norm or h_next <= 1e-14 * r_norm:
                break
            basis[j + 1] = w / h_next
        coef = [0.0] * used  # back substitution on the rotated (upper-triangular) Hessenberg
        for i in range(used - 1, -1, -1):
            coef[i] = (g[i] - sum(hess[i][k] * coef[k] for k in range(i + 1, used))) / hess[i][i]
        y = y + torch.tensor(coef, dtype=b.dtype, device=b.device) @ basis[:used]
        r = b - operator(y)
        iterations += 1


def _fixed_point(matvec, b: Tensor, *, tol: float, max_iter: int, rate: float):
    """Iterate ``x <- b + M x`` from ``x = b``; stop when the step guarantees relative error <= tol.

    With ``||M||_inf <= rate < 1`` the error after a step is at most ``rate / (1 - rate)`` times
    that step (sup norm), so the loop stops once that bound falls below ``tol * ||x||``.
    """
    x = b.clone()
    factor = rate / (1.0 - rate) if rate < 1.0 else float("inf")
    for it in range(1, max_iter + 1):
        new = b + matvec(x)
        step = float((new - x).abs().max())
        x = new
        scale = float(x.abs().max())
        if step * factor <= tol * max(scale, torch.finfo(x.dtype).tiny) or step == 0.0:
            break
    residual = torch.linalg.vector_norm(b - (x - matvec(x))) / torch.linalg.vector_norm(b).clamp_min(
        torch.finfo(b.dtype).tiny
    )
    return x, it, float(residual)


def _backward_recurrence(b: Tensor, a: Tensor) -> Tensor:
    """``x_t = b_t + a_t * x_{t+1}`` for every t (``x_N = 0``), by recursive doubling.

    After the pass of stride s, ``x_t`` sums the terms ``b_u * a_t...a_{u-1}`` for ``u < t + 2s``
    and ``a_t`` is the product over that window: ``log2`` of the longest chain of nonzero
    ``a`` passes of vector operations instead of a Python loop over N.  A zero ``a_t`` (a
    segment end) cuts the chain, so segments never mix.
    """
    x, a = b.clone(), a.clone()
    n, stride = x.shape[0], 1
    a[-1:] = 0.0
    while stride < n and bool(a.any()):
        x[:-stride] += a[:-stride] * x[stride:]
        a[:-stride] = a[:-stride] * a[stride:]
        a[-stride:] = 0.0  # their windows reach past the end: finished
        stride *= 2
    return x


def segment_returns(reward: Tensor, done: Tensor, *, gamma: float) -> Tensor:
    """Discounted reward-to-go within segments: ``G_i = r_i + gamma * G_{i+1}``, cut where ``done_i``.

    The Monte Carlo return of every transition of a flat batch whose rows run in time order
    within each segment; a segment's last transition (``done``) returns its reward alone (no
    bootstrap).

    Args:
        reward (Tensor): ``[N]`` rewards.
        done (Tensor): ``[N]`` flags, the segment ends after this transition.

    Keyword Args:
        gamma (float): discount in ``[0, 1]``.

    Returns:
        ``[N]`` returns, ``reward``'s dtype.

    Examples:
        >>> segment_returns(torch.ones(4), torch.tensor([False, True, False, False]), gamma=0.5)
        tensor([1.5000, 1.0000, 1.5000, 1.0000])
    """
    if not isinstance(reward, Tensor) or reward.ndim != 1:
        raise ValueError(f"reward must be a flat [N] tensor, got {getattr(reward, 'shape', reward)!r}")
    _check_vector("reward", reward, reward.shape[0])
    _check_vector("done", done, reward.shape[0], flag=True)
    _check_unit("gamma", gamma)
    return _backward_recurrence(reward, gamma * (~done.bool()).to(reward.dtype))


@torch.no_grad()
def attention_gae(
    embedding: Tensor,
    next_embedding: Tensor,
    reward: Tensor,
    value: Tensor,
    next_value: Tensor,
    done: Tensor,
    terminated: Tensor,
    *,
    gamma: float,
    lmbda: float,
    beta_ret: float,
    beta_ker: float = 1.0,
    recursion: str = "implicit",
    solver: str = "gmres",
    tol: float | None = None,
    max_iter: int = 5000,
    topk: int | None = None,
    prune: float | None = None,
    chunk_size: int | None = None,
    workspace: Tensor | None = None,
    return_info: bool = False,
):
    """Attention-GAE: advantages over the implicit MDP in which next states soft-transition.

    Keys are the states of all N transitions, followed by the next state of every dangling
    transition (``done and not terminated``: its successor is not itself a transition).  With
    ``W'[i, j] = softmax_j(beta_ret * k(e'_i, key_j))`` (row zero if ``terminated_i``),
    ``V(key)`` = ``value`` for transition keys and ``next_value`` for dangling keys::

        delta = reward + gamma * W' V(keys) - value
        A     = delta + gamma * lmbda * W'_TT A          (recursion="implicit", exact solve)
        A_t   = delta_t + gamma * lmbda * (1 - done_t) * A_{t+1}   (recursion="trajectory")
        value_target = A + value

    ``lmbda = 0`` gives the attention TD error; ``lmbda = 1`` the attention returns.  When W'
    is one-hot on the true next state (``beta_ret -> inf``) this is TorchRL's GAE.

    Solver (implicit recursion): ``"gmres"`` (default) is restarted GMRES(40) on
    ``(I - gamma*lmbda*W'_TT) A = delta``, right-preconditioned by the exact inverse of
    ``I - gamma*lmbda*S``, S the part of W' on each row's true successor (one backward
    recurrence: in the hard-transition limit this is GAE itself and GMRES needs one product);
    it stops when the true relative residual is below ``tol`` (default 1e-10 in float64, 1e-6
    in float32).  ``SolveInfo.iterations`` counts its matrix-vector products.  The system's
    inf-norm condition number is at most ``(1 + gamma*lmbda) / (1 - gamma*lmbda)``, so the
    relative error is at most that times ``tol``.  ``"fixed_point"`` iterates ``A <- delta + gamma*lmbda*W'_TT A`` until the
    contraction bound guarantees relative error ``tol``; ``"dense"`` is ``torch.linalg.solve``
    (O(N^3): for tests and small N).  GMRES also stops when a whole restart cycle no longer
    reduces the residual (rounding, or a singular system: possible if ``gamma * lmbda == 1``).
    Whatever stopped it, an iterative solve whose residual is above ``max(tol, 10 * default
    tol)`` (1e-9 in float64, 1e-5 in float32) raises ``RuntimeError``: an inaccurate advantage
    is never returned silently.

    Not differentiable: like TorchRL's value estimators it runs under ``torch.no_grad()``.

    Args:
        embedding: ``[N, d]`` embeddings of the states s_i.
        next_embedding: ``[N, d]`` embeddings of the next states s'_i.
        reward: ``[N]`` rewards.
        value: ``[N]`` V(s_i).
        next_value: ``[N]`` V(s'_i); only read at dangling transitions.
        done: ``[N]`` bool: the segment ends here (termination, truncation or end of batch).
        terminated: ``[N]`` bool: true terminal state, no bootstrap (implies a zero row of W').

    Keyword Args:
        gamma: discount in [0, 1].
        lmbda: GAE lambda in [0, 1].
        beta_ret: softmax inverse temperature of the soft transitions, > 0 (100 in the thesis).
        beta_ker: kernel inverse width, > 0.
        recursion: ``"implicit"`` (default, exact implicit-MDP solve) or ``"trajectory"``.
        solver: ``"gmres"``, ``"fixed_point"`` or ``"dense"`` (implicit recursion only).
        tol: relative tolerance of the iterative solvers (see above).
        max_iter: most matrix-vector products of the iterative solvers.
        topk: if set, each row of W' keeps only its ``topk`` nearest keys, renormalised
            (softmax over the kept keys); the full row is still scanned chunk by chunk, so the
            dropped softmax mass is known (``SolveInfo.dropped_mass``) and no dense N x N
            matrix is ever held.  ``None`` (default) is the exact answer.
        prune: a weight below ``prune`` times its row's largest is never computed (its key is
            found too far by its distance alone, before any ``exp``).  A row then loses at most
            ``(N + D) * prune`` of its mass: the default ``1e-3 * tol / (N + D)`` keeps that a
            thousand times below ``tol``, so the default is the dense answer to solver precision.
            The kept weights are held sparse (CSR) while at most 10% of a chunk's matter; once
            W' is dense, its rows keep every weight (nothing pruned, nothing dropped).
        chunk_size: rows of W' computed at a time (default: about 1M weights per chunk).
        workspace: a 1-D tensor of the embeddings' dtype and device that a dense W' is written
            into when it has room (``N * (N + D)`` elements or more; otherwise W' gets its own).
            Reusing one across calls spares the page faults of a fresh 257 MB matrix at the
            thesis's sizes (~0.2 s a call); :class:`~torchrl_attention.estimator.AttentionGAE`
            keeps one.  Nothing returned refers to it.
        return_info: also return a :class:`SolveInfo`.

    Returns:
        ``(advantage, value_target)``, each ``[N]``; plus a :class:`SolveInfo` when
        ``return_info`` is True.

    Examples:
        A two-step chain whose second step terminates, with distinct states: the soft
        transitions are (almost) hard, so this is ordinary GAE.

        >>> e = torch.tensor([[0.0], [5.0]])
        >>> ne = torch.tensor([[5.0], [10.0]])
        >>> adv, target = attention_gae(
        ...     e, ne, reward=torch.tensor([1.0, 1.0]), value=torch.zeros(2),
        ...     next_value=torch.zeros(2), done=torch.tensor([False, True]),
        ...     terminated=torch.tensor([False, True]), gamma=0.5, lmbda=1.0, beta_ret=100.0)
        >>> target
        tensor([1.5000, 1.0000])
    """
    n = embedding.shape[0] if isinstance(embedding, Tensor) and embedding.ndim == 2 else None
    _check_matrix("embedding", embedding)
    _check_matrix("next_embedding", next_embedding)
    if n == 0:
        raise ValueError("embedding is empty: attention_gae needs at least one transition")
    if next_embedding.shape[0] != n:
        raise ValueError(f"next_embedding has length {next_embedding.shape[0]}, expected {n}")
    _check_same_dim("embedding", embedding, "next_embedding", next_embedding)
    for name, x in (("reward", reward), ("value", value), ("next_value", next_value)):
        _check_vector(name, x, n)
        if x.dtype != embedding.dtype:
            raise ValueError(f"{name} has dtype {x.dtype}, embedding has {embedding.dtype}")
    for name, x in (("done", done), ("terminated", terminated)):
        _check_vector(name, x, n, flag=True)
        if x.dtype != torch.bool and not ((x == 0) | (x == 1)).all():
            raise ValueError(f"{name} must be boolean (or 0/1)")
    _check_unit("gamma", gamma)
    _check_unit("lmbda", lmbda)
    _check_positive("beta_ret", beta_ret)
    _check_positive("beta_ker", beta_ker)
    if recursion not in ("implicit", "trajectory"):
        raise ValueError(f"recursion must be 'implicit' or 'trajectory', got {recursion!r}")
    if solver not in ("gmres", "fixed_point", "dense"):
        raise ValueError(f"solver must be 'gmres', 'fixed_point' or 'dense', got {solver!r}")
    if topk is not None and not (isinstance(topk, int) and topk > 0):
        raise ValueError(f"topk must be a positive int or None, got {topk!r}")
    if not (isinstance(max_iter, int) and max_iter > 0):
        raise ValueError(f"max_iter must be a positive int, got {max_iter!r}")
    if tol is not None:
        _check_positive("tol", tol)
    if prune is not None and not (isinstance(prune, float) and 0.0 < prune < 1.0):
        raise ValueError(f"prune must be a float in (0, 1), got {prune!r}")
    if workspace is not None and not (isinstance(workspace, Tensor) and workspace.ndim == 1
                                      and workspace.dtype == embedding.dtype
                                      and workspace.device == embedding.device):
        raise ValueError("workspace must be a 1-D tensor of the embedding's dtype and device")
    done = done.bool()
    terminated = terminated.bool()
    done = done | terminated
    tol = _default_tol(embedding.dtype) if tol is None else tol

    dangling = done & ~terminated
    keys = torch.cat([embedding, next_embedding[dangling]])
    key_values = torch.cat([value, next_value[dangling]])
    if prune is None:
        prune = 1e-3 * tol / keys.shape[0]
    # each row's likely nearest key: the next transition's state, or the row's own dangling key
    successor = torch.full((n,), -1, dtype=torch.long, device=embedding.device)
    successor[:-1][~done[:-1]] = torch.arange(1, n, device=embedding.device)[~done[:-1]]
    successor[dangling] = torch.arange(n, keys.shape[0], device=embedding.device)
    if workspace is not None and workspace.numel() < n * keys.shape[0]:
        workspace = None  # too small: W' (if dense) gets its own
    W = _SoftTransitions(next_embedding, keys, n, terminated, beta_ret, beta_ker, topk, prune, chunk_size,
                         successor=successor, workspace=workspace)
    delta = reward + gamma * W.apply(key_values) - value
    discount = gamma * lmbda

    if recursion == "trajectory":
        advantage = _backward_recurrence(delta, discount * (~done).to(delta.dtype))
        name, iterations, residual = "trajectory", 0, 0.0
    elif discount == 0.0:
        advantage, name, iterations, residual = delta.clone(), solver, 0, 0.0
    elif solver == "dense":
        system = torch.eye(n, dtype=delta.dtype, device=delta.device) - discount * W.dense_transitions()
        advantage = torch.linalg.solve(system, delta)
        name, iterations = "dense", 0
        residual = float(
            torch.linalg.vector_norm(delta - system @ advantage)
            / torch.linalg.vector_norm(delta).clamp_min(torch.finfo(delta.dtype).tiny)
        )
    else:

        def matvec(x):
            return discount * W.apply_transitions(x)

        if solver == "gmres":
            # preconditioner: the exact inverse of I - gamma*lmbda*(each row's weight on its own
            # successor), one backward recurrence (3x fewer iterations on training batches)
            along = discount * W.successor_weight
            advantage, iterations, residual = _gmres(matvec, delta, tol=tol, max_iter=max_iter,
                                                     precondition=lambda y: _backward_recurrence(y, along))
        else:
            advantage, iterations, residual = _fixed_point(matvec, delta, tol=tol, max_iter=max_iter, rate=discount)
        name = solver
        if not residual <= max(tol, 10 * _default_tol(delta.dtype)):
            raise RuntimeError(
                f"attention_gae: {solver} did not converge ({iterations} of at most {max_iter} iterations, "
                f"relative residual {residual:.2e}); gamma * lmbda = {discount} may make the system singular"
            )
    value_target = advantage + value
    if return_info:
        return advantage, value_target, SolveInfo(name, iterations, residual, W.dropped_mass, W.nnz, W.sparse)
    return advantage, value_target
