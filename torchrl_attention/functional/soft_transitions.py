"""The soft-transition matrix W' of attention-GAE, built chunk by chunk.

``W'[i, j] = softmax_j(beta_ret * k(e'_i, key_j))`` over N transition keys and D dangling keys,
row zero where ``terminated_i`` (``kernel="gaussian"``: ``softmax_j(beta_ret * log k) =
softmax_j(-beta_ret * beta_ker * d^2)``, docs/temperatures.md; every cut below has its gaussian form).  :func:`build_soft_transitions` computes its rows chunk by
chunk from squared distances (:func:`~.distances._distance_rows`: one matrix product; where its
rounding can move a logit by 1 or more, ``beta_ret * beta_ker * max E >= 1`` as in the
hard-transition limit, each row's nearest keys recomputed exactly, so that the true successor
keeps its place ahead of a key a hair farther) and returns a :class:`SoftTransitions`.  Each chunk
takes one of four ways, one function each:

- :func:`_topk_rows` (``topk`` given): each row keeps its ``topk`` nearest keys, renormalised;
  the softmax mass outside them is measured (``dropped_mass``);
- :func:`_bound_rows` (exact, each row's successor known): a cut found before any row minimum,
  from an upper bound on each row's nearest distance, keeps a superset of the keys that matter;
- :func:`_cut_rows` (exact): the cut from each row's minimum distance;
- :func:`_dense_rows`: every weight kept.  From the first chunk where more than 10% of the
  weights matter, W' is dense and every later chunk is written straight into it.

A weight that cannot reach ``prune`` relative to its row's largest weight
(``beta*(k - k_max) < log(prune)``) is never exponentiated: that needs ``d^2`` above a per-row
cut, found before any ``exp``.  The mass pruned from a row is at most
``(number pruned) * prune / (row sum)``; ``dropped_mass`` reports that bound.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import torch
from torch import Tensor

from torchrl_attention.functional.attention import _EXP_FLOOR, _WEIGHT_FLOOR, _chunk_rows
from torchrl_attention.functional.distances import _augment, _distance_rows, _nearest_needed

_MAX_DENSE_ELEMENTS = 1 << 28  # 1 GiB of float32: beyond this the exact path refuses
# W' is stored sparse (CSR, int32 indices) while at most this share of a chunk's weights matter.
# A CSR matvec costs ~0.5 ns per kept weight here, a dense one ~0.23 ns per entry, but building
# the CSR costs more than the dense rows: on training batches (15% dense) CSR took 1.4-3.2 s, dense 0.9-1.2 s
_SPARSE_DENSITY = 0.1


@dataclass
class SoftTransitions:
    """W' [N, N + D]: the block over transition keys (``W'_TT``) and the block over dangling keys.

    Attributes:
        matrix: ``[N, N + D]``, dense or CSR (one matrix over all keys: no split copies).
        n: N, the transitions (the first N keys).
        sparse: whether ``matrix`` is CSR.
        dropped_mass: ``[N]`` bound on the softmax mass each row left out (0 on terminated rows).
        nnz: weights kept.
        successor_weight: ``[N]`` ``W'[t, successor[t]]`` where the successor is a transition key
            (0 elsewhere): the diagonal that GMRES's preconditioner inverts; None without successors.
    """

    matrix: Tensor
    n: int
    sparse: bool
    dropped_mass: Tensor
    nnz: int
    successor_weight: Tensor | None

    @property
    def n_keys(self) -> int:
        return self.matrix.shape[1]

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


@dataclass
class _Rows:
    """Rows ``start:start + len(dropped)`` of W' as CSR triplets (global row indices, sorted
    columns within each row) and the mass each row left out."""

    rows: Tensor
    cols: Tensor
    vals: Tensor
    dropped: Tensor


def _d2_cut(d2_min: Tensor, beta_ret: float, beta_ker: float, log_prune: float) -> Tensor:
    """The ``d^2`` beyond which a weight falls below ``prune`` relative to a row whose smallest
    distance is ``d2_min`` (largest kernel value ``k_max = exp(-beta_ker * d2_min)``; ``inf`` when
    every key matters)::

        beta * (k - k_max) >= log(prune)  <=>  d2 <= -log(k_max + log(prune) / beta) / beta_ker
                                          <=>  d2 <= d2_min - log1p(log(prune) / (beta * k_max)) / beta_ker

    The second form keeps the cut's distance from ``d2_min`` to the dtype's relative precision: the
    first loses it once ``log(prune) / beta`` falls below the resolution of ``k_max`` (``beta`` above
    ~``5e8`` in float32), where it rounds the cut to ``-log(k_max)``, 0 for a row at distance ~0,
    which then keeps only the keys whose distance rounded to 0.
    """
    shortfall = log_prune / (beta_ret * torch.exp(-beta_ker * d2_min))  # k_cut / k_max - 1, -inf if k_max is 0
    return d2_min - torch.log1p(shortfall.clamp_min(-1.0)) / beta_ker  # shortfall <= -1: inf, every key kept


def _gaussian_cut(d2_min: Tensor, beta_ret: float, beta_ker: float, log_prune: float) -> Tensor:
    """The gaussian kernel's :func:`_d2_cut` for a row whose smallest distance is ``d2_min``::

        -beta * beta_ker * (d2 - d2_min) >= log(prune)  <=>  d2 <= d2_min - log(prune) / (beta * beta_ker)
    """
    return d2_min - log_prune / (beta_ret * beta_ker)


def _gaussian_weights(d2: Tensor, d2_min: Tensor, beta_ret: float, beta_ker: float) -> Tensor:
    """The gaussian kernel's weights relative to the row's largest, ``exp(-beta * beta_ker * (d2 - d2_min))``,
    the exponent floored at ``-64`` (never a subnormal weight; the exact paths' cuts keep only weights far above it)."""
    return torch.exp((-beta_ret * beta_ker * (d2 - d2_min)).clamp(min=_WEIGHT_FLOOR))


def _bound_cut(next_embedding, keys, successor, live, beta_ret, beta_ker, log_prune, kernel="rbf") -> Tensor:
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
    cut = torch.where(has, _d2_cut(u, beta_ret, beta_ker, log_prune) if kernel == "rbf"
                      else _gaussian_cut(u, beta_ret, beta_ker, log_prune), torch.full_like(u, float("inf")))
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


# --------------------------------------------------------------------------- one chunk of rows


def _dense_rows(d2: Tensor, beta_ret: float, beta_ker: float, kernel: str = "rbf") -> None:
    """Rows of W' from their squared distances, in place, every weight kept (a weight below
    e^-64 of its row's largest is rounded up to it, not dropped: after normalisation it stays a
    normal float, never a subnormal one, which would slow every product with W')."""
    if kernel == "rbf":
        k_max = torch.exp(-beta_ker * d2.amin(-1, keepdim=True).clamp_min(0.0))
        w = d2.mul_(-beta_ker).clamp_(_EXP_FLOOR, 0.0).exp_().sub_(k_max).mul_(beta_ret)
    else:
        d2_min = d2.amin(-1, keepdim=True).clamp_min(0.0)
        w = d2.clamp_(min=0.0).sub_(d2_min).mul_(-beta_ret * beta_ker)
    w = w.clamp_(min=_WEIGHT_FLOOR).exp_()
    w.div_(w.sum(-1, keepdim=True))


def _sparse_rows(start: int, n_rows: int, r: Tensor, c: Tensor, d2: Tensor, n_keys: int,
                 beta_ret: float, beta_ker: float, log_prune: float, prune: float, kernel: str = "rbf") -> _Rows:
    """Rows ``start:start + n_rows`` from candidate entries ``(r, c)`` (chunk-local rows) with
    distances ``d2`` (the kept keys, or a superset of them holding each row's nearest): the exact
    row cut, then the weights."""
    d2_min = d2.new_full((n_rows,), float("inf")).scatter_reduce_(0, r, d2, "amin")
    if kernel == "rbf":
        k_max = torch.exp(-beta_ker * d2_min)
        sel = d2 <= _d2_cut(d2_min, beta_ret, beta_ker, log_prune)[r]
    else:
        sel = d2 <= _gaussian_cut(d2_min, beta_ret, beta_ker, log_prune)[r]
    if not bool(sel.all()):  # the bound was loose somewhere
        r, c, d2 = r[sel], c[sel], d2[sel]
    if kernel == "rbf":
        w = torch.exp(beta_ret * (torch.exp(-beta_ker * d2) - k_max[r]))
    else:
        w = _gaussian_weights(d2, d2_min[r], beta_ret, beta_ker)
    row_sum = d2.new_zeros(n_rows).index_add_(0, r, w)
    n_kept = torch.bincount(r, minlength=n_rows)
    # rows with no candidate are terminated ones (zeroed later): nothing dropped
    dropped = torch.where(
        row_sum > 0, (n_keys - n_kept) * prune / row_sum.clamp_min(torch.finfo(d2.dtype).tiny), 0.0)
    return _Rows(r + start, c, w / row_sum[r], dropped)


def _entries(d2: Tensor, flat: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Chunk-local ``(row, column, d2 clamped at 0)`` of the entries at flat indices ``flat``."""
    n_keys = d2.shape[1]
    r = flat // n_keys
    return r, flat - r * n_keys, d2.view(-1)[flat].clamp_min_(0.0)


def _bound_rows(d2: Tensor, start: int, bound: Tensor, beta_ret, beta_ker, log_prune, prune,
                kernel="rbf") -> _Rows | None:
    """Exact rows from the candidates within each row's bound cut (:func:`_bound_cut`), or None
    when more than 10% of the chunk are candidates (the row-minimum cut decides then)."""
    flat = (d2 <= bound).view(-1).nonzero().squeeze(-1)
    if flat.numel() > _SPARSE_DENSITY * d2.numel():
        return None
    return _sparse_rows(start, d2.shape[0], *_entries(d2, flat), d2.shape[1], beta_ret, beta_ker, log_prune,
                        prune, kernel)


def _cut_rows(d2: Tensor, start: int, beta_ret, beta_ker, log_prune, prune, kernel="rbf") -> _Rows | None:
    """Exact rows from the keys within each row's cut, computed from its minimum distance, or
    None when more than 10% of the chunk's weights matter (W' is dense from this chunk on)."""
    d2_min = d2.amin(-1, keepdim=True).clamp_min(0.0)
    if kernel == "rbf":
        keep = d2 <= _d2_cut(d2_min, beta_ret, beta_ker, log_prune)  # keys beyond it never matter
    else:
        keep = d2 <= _gaussian_cut(d2_min, beta_ret, beta_ker, log_prune)
    if int(torch.count_nonzero(keep)) > _SPARSE_DENSITY * d2.numel():
        return None
    flat = keep.view(-1).nonzero().squeeze(-1)
    return _sparse_rows(start, d2.shape[0], *_entries(d2, flat), d2.shape[1], beta_ret, beta_ker, log_prune,
                        prune, kernel)


def _topk_rows(d2: Tensor, start: int, topk: int, beta_ret, beta_ker, log_prune, prune, kernel="rbf") -> _Rows:
    """Rows keeping each one's ``topk`` nearest keys, renormalised; ``dropped`` is the softmax mass
    outside them (summed over the whole row where the k-th nearest key still matters), plus the
    ``prune`` bound of the keys beyond the row's cut."""
    n_keys = d2.shape[1]
    near_d2, near = torch.topk(d2, topk, dim=-1, largest=False, sorted=False)
    near_d2 = near_d2.clamp_min(0.0)
    d2_min = near_d2.amin(-1, keepdim=True)
    if kernel == "rbf":
        k_max = torch.exp(-beta_ker * d2_min)
        d2_cut = _d2_cut(d2_min, beta_ret, beta_ker, log_prune)  # keys beyond it never matter
        kept = torch.exp(beta_ret * (torch.exp(-beta_ker * near_d2) - k_max))
    else:
        d2_cut = _gaussian_cut(d2_min, beta_ret, beta_ker, log_prune)
        kept = _gaussian_weights(near_d2, d2_min, beta_ret, beta_ker)
    kept_sum = kept.sum(-1)
    row_sum = kept_sum.clone()
    # rows whose k-th nearest key still matters have mass beyond the top k: sum it all
    spill = torch.nonzero(near_d2.amax(-1) <= d2_cut.squeeze(-1)).flatten()
    if spill.numel():
        sub = d2[spill]
        if kernel == "rbf":
            w = torch.exp(beta_ret * (torch.exp(-beta_ker * sub.clamp(0.0, -_EXP_FLOOR / beta_ker))
                                      - k_max[spill]).clamp(min=_WEIGHT_FLOOR))
        else:
            w = torch.exp((-beta_ret * beta_ker * (sub.clamp_min(0.0) - d2_min[spill])).clamp(min=_WEIGHT_FLOOR))
        row_sum[spill] = w.masked_fill(sub > d2_cut[spill], 0.0).sum(-1)
    n_kept = torch.full_like(kept_sum, float(topk))
    n_kept[spill] = (d2[spill] <= d2_cut[spill]).sum(-1).to(d2.dtype)
    dropped = (1.0 - kept_sum / row_sum).clamp_min(0.0) + (n_keys - n_kept) * prune / row_sum
    order = torch.argsort(near, dim=-1)  # CSR wants sorted columns in each row
    rows = torch.arange(start, start + d2.shape[0], device=d2.device).repeat_interleave(topk)
    return _Rows(rows, torch.gather(near, -1, order).reshape(-1),
                 torch.gather(kept / kept_sum.unsqueeze(-1), -1, order).reshape(-1), dropped)


def _sparse_chunk(d2: Tensor, start: int, topk: int | None, bound: Tensor | None, beta_ret, beta_ker,
                  log_prune, prune, kernel="rbf") -> _Rows | None:
    """The chunk's rows by the first way that applies (top-k; the bound cut; the row-minimum cut),
    or None when too many of its weights matter for sparse rows."""
    if topk is not None:
        return _topk_rows(d2, start, topk, beta_ret, beta_ker, log_prune, prune, kernel)
    part = None if bound is None else _bound_rows(d2, start, bound, beta_ret, beta_ker, log_prune, prune, kernel)
    return part if part is not None else _cut_rows(d2, start, beta_ret, beta_ker, log_prune, prune, kernel)


# --------------------------------------------------------------------------- the whole matrix


def _dense_matrix(n: int, n_keys: int, workspace: Tensor | None, like: Tensor) -> Tensor:
    """Room for the dense W' [N, N + D]: a view of ``workspace`` when given, else fresh."""
    if n * n_keys > _MAX_DENSE_ELEMENTS:
        raise ValueError(
            f"the exact attention matrix has {n}x{n_keys} weights that matter; "
            f"pass topk=<int> for memories this large"
        )
    return workspace[: n * n_keys].view(n, n_keys) if workspace is not None else like.new_empty(n, n_keys)



def _assemble_dense(full: Tensor, parts: list[_Rows], live: Tensor, successor: Tensor | None):
    """The dense W': the sparse chunks' triplets scattered in, terminated rows zeroed."""
    n = full.shape[0]
    for part in parts:
        full[part.rows, part.cols] = part.vals
    rows = torch.arange(n, device=full.device)
    if not live.all():
        full.index_fill_(0, rows[~live], 0.0)
    successor_weight = None
    if successor is not None:
        on_transition = (successor >= 0) & (successor < n)
        successor_weight = torch.where(on_transition, full[rows, successor.clamp(0, n - 1)], 0.0)
    return full, successor_weight


def _assemble_sparse(parts: list[_Rows], live: Tensor, successor: Tensor | None, n: int, n_keys: int,
                     like: Tensor):
    """The CSR W' from every chunk's triplets, terminated rows' weights zeroed."""
    if parts:
        r, c, v = (torch.cat([getattr(p, name) for p in parts]) for name in ("rows", "cols", "vals"))
    else:
        r = c = torch.zeros(0, dtype=torch.long, device=like.device)
        v = like.new_zeros(0)
    if not live.all():
        v = v * live.to(like.dtype)[r]
    successor_weight = None
    if successor is not None:  # at most one entry per row is its successor's
        on_transition = (successor >= 0) & (successor < n)
        hit = (c == successor[r]) & on_transition[r]
        successor_weight = like.new_zeros(n).index_put_((r[hit],), v[hit])
    return _csr(r, c, v, n, n_keys), successor_weight


def build_soft_transitions(next_embedding: Tensor, keys: Tensor, n: int, terminated: Tensor, beta_ret: float,
                           beta_ker: float, topk: int | None, prune: float, chunk_size: int | None,
                           successor: Tensor | None = None, workspace: Tensor | None = None,
                           kernel: str = "rbf") -> SoftTransitions:
    """W' of the rows ``next_embedding`` [N, d] over ``keys`` [N + D, d] (see the module docstring).

    ``successor[t]`` (optional) is the index of row t's likely nearest key (the next transition's
    state, or its own dangling key; -1: none): with it the exact path cuts rows before any row
    minimum, and :attr:`SoftTransitions.successor_weight` is set.  A dense W' is written into
    ``workspace`` when given (it must hold ``N * (N + D)`` elements).
    """
    n_keys = keys.shape[0]
    live = ~terminated
    log_prune = math.log(prune)
    topk = None if topk is None else min(topk, n_keys)
    rows_per_chunk = _chunk_rows(n, n_keys, chunk_size)
    dropped_mass = next_embedding.new_zeros(n)
    queries, keys_t = _augment(next_embedding, keys)
    keys_t = keys_t.T.contiguous()
    nearest = _nearest_needed(queries, keys_t, beta_ret * beta_ker)  # 0 unless the rounding can move a logit by 1
    d2_bound = None if topk is not None or successor is None else _bound_cut(
        next_embedding, keys, successor, live, beta_ret, beta_ker, log_prune, kernel)
    full, parts, nnz = None, [], 0  # full: the dense W', allocated at the first dense chunk
    buffer = None  # one buffer for every sparse chunk: thousands of fresh blocks fragment the heap
    for start in range(0, n, rows_per_chunk):
        stop = min(n, start + rows_per_chunk)
        if full is not None:  # W' is dense: the distances go straight into its rows, all kept
            d2 = _distance_rows(queries[start:stop], keys_t, next_embedding[start:stop], keys, out=full[start:stop],
                                nearest=nearest)
            _dense_rows(d2, beta_ret, beta_ker, kernel)
            nnz += (stop - start) * n_keys
            continue
        if buffer is None:
            buffer = next_embedding.new_empty(rows_per_chunk, n_keys)
        # d2 may be rounded a hair below 0: every use clamps it at 0 the same way
        d2 = _distance_rows(queries[start:stop], keys_t, next_embedding[start:stop], keys,
                            out=buffer[: stop - start], nearest=nearest)
        bound = None if d2_bound is None else d2_bound[start:stop]
        part = _sparse_chunk(d2, start, topk, bound, beta_ret, beta_ker, log_prune, prune, kernel)
        if part is not None:
            parts.append(part)
            dropped_mass[start:stop] = part.dropped
            nnz += part.vals.numel()
        else:  # many weights matter: W' is dense from this chunk on
            full = _dense_matrix(n, n_keys, workspace, next_embedding)
            full[:start].zero_()  # the sparse rows before it: zero but for their triplets, scattered in at the end
            full[start:stop] = d2
            _dense_rows(full[start:stop], beta_ret, beta_ker, kernel)
            buffer = None
            nnz += d2.numel()
    dropped_mass.mul_(live)
    if full is not None:
        matrix, successor_weight = _assemble_dense(full, parts, live, successor)
    else:
        matrix, successor_weight = _assemble_sparse(parts, live, successor, n, n_keys, next_embedding)
    return SoftTransitions(matrix, n, full is None, dropped_mass, nnz, successor_weight)
