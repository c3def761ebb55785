"""Squared distances ``||a_m - b_n||^2``: one matrix product, then each row's nearest keys exactly.

The whole ``[M, N]`` matrix comes from one product of augmented vectors (:func:`_augment`:
``||a||^2 + ||b||^2 - 2 a.b``), the only way to compare every pair at matrix-product speed.  Its
rounding is absolute, not relative: with ``eps`` the dtype's machine epsilon and ``d`` the
dimension, an entry is off by at most (:func:`_rounding_bound`)::

    E_mn = 1.5 * (d + 2) * eps * (||a_m||^2 + ||b_n||^2)

(``1.5e-3`` for float32 embeddings of 64 entries of order one, ``||a||^2 ~ 64``; such inputs show
errors nearer a few ulps of ``||a||^2``, ``~1e-5``, in practice).  That is far more than the
distance between a next state and its true successor, which the hard-transition limit of
attention-GAE must find: keys at squared distances ``1e-13`` and ``1e-7`` come out in either
order, or tied at 0.  In a softmax of ``beta * k`` or of ``beta * log k = -beta * beta_ker * d^2``
the error moves a logit by at most ``delta = beta * beta_ker * E`` and a normalised weight by at
most a factor ``exp(2 * delta)``.

So :func:`squared_distances` (and :func:`_distance_rows`, the chunk of rows the kernels use)
recompute, in every row, the ``nearest`` entries that the product found smallest (4 by default)
as direct differences ``sum_i (a_i - b_i)^2``, whose rounding is relative (at most about
``(d + 3) * eps / 2`` of the distance itself: the difference of two close floats is exact), and
write them back.  What is left:

- two keys both among a row's ``nearest`` smallest are in their exact order;
- a key outside them can still be misordered against one inside, but only when their exact
  distances differ by less than ``E_mi + E_mj``; in particular a row's nearest key gets its exact
  distance unless ``nearest`` other keys lie within ``2 * max E`` of it;
- every other entry keeps the product's error ``E``.

Beyond the distances, the RBF kernel ``exp(-beta_ker * d^2)`` rounds to 1 below ``beta_ker * d^2 ~
eps / 2`` (``6e-8`` in float32): keys nearer than that tie in its logits however exact their
distances.

When (:func:`_nearest_needed`): :func:`squared_distances`, :func:`~.attention.rbf_kernel` and the
temperature calibration (whose bracket reaches ``beta = 1e8``) always recompute; the soft
transitions of attention-GAE only where ``delta_max = beta_ret * beta_ker * max E >= 1``, where
the product's rounding can move a logit by more than 1.  Below that no weight moves by more than
a factor ``e^2``, and a pair it can misorder (exact distances within ``2 max E``) has weights
within that factor of each other: near-ties either way, the refinement would sharpen the float
accuracy of a few weights per row, not change which key a row follows, while every other weight
keeps the same bound.  Above it, as in the hard-transition limit, a misordered pair can hand a
row to the wrong key.  At the thesis's ``beta_ret = 100`` with trained 16-dim embeddings
(``||e||^2 <= 42``), ``delta_max`` is 0.01-0.03 and nothing is recomputed; on those late-training
memories (8,000 transitions) the refinement, always on, took 5-11% of the whole ``AttentionGAE``
call (two other processes on the two cores), and cut the float32 advantage's error against
float64 from ``9.2e-5`` to ``2.6e-5`` on one of three (no change on the others).  Where the rule
turns it on it costs about 0.4 ms per chunk of 1M distances on a quiet core (more beside other
processes): +35-55% of an ``attention_gae`` call at ``beta_ret = 1e10`` on random walks of 8,000
steps, whose one-weight rows are cheap to build.

Static shapes (no data-dependent sizes, no ``nonzero``): the ``nearest`` smallest entries of a row
are found from the minima of its blocks of 64 columns (a row's ``k`` smallest entries lie in the
``k`` blocks with the smallest minima or in its last ``N mod 64`` columns), one pass of ``amin``
and two small ``topk``, cheaper than one ``topk`` over the whole row.
"""

from __future__ import annotations

import torch
from torch import Tensor

from torchrl_attention.functional.checks import _check_matrix, _check_same_dim

__all__ = ["squared_distances"]

#: Entries of each row recomputed as direct differences: the row's nearest keys by the product.
NEAREST = 4
_BLOCK = 64  # columns per block whose minimum the search for a row's nearest entries reads


def _rounding_bound(a_aug: Tensor, b_aug_t: Tensor) -> float:
    """``max E``: the bound on the product's error over every pair, from the norms in the augmented
    vectors (``a_aug`` ``[M, d + 2]`` and ``b_aug_t`` ``[d + 2, N]`` as :func:`_distance_rows` takes them)."""
    if a_aug.shape[0] == 0 or b_aug_t.shape[1] == 0:
        return 0.0
    d = a_aug.shape[1] - 2
    norms = float(a_aug[:, d].amax()) + float(b_aug_t[d + 1].amax())
    return 1.5 * (d + 2) * torch.finfo(a_aug.dtype).eps * norms


def _nearest_needed(a_aug: Tensor, b_aug_t: Tensor, logit_scale: float) -> int:
    """Entries per row :func:`_distance_rows` should recompute for logits that move by at most
    ``logit_scale`` per unit of ``d^2`` (``beta * beta_ker``): :data:`NEAREST` where the product's
    rounding can move a logit by 1 or more, else 0 (see the module docstring)."""
    return NEAREST if logit_scale * _rounding_bound(a_aug, b_aug_t) >= 1.0 else 0


def _augment(a: Tensor, b: Tensor) -> tuple[Tensor, Tensor]:
    """``(a', b')`` with ``a' @ b'.T = ||a_m - b_n||^2``: the whole distance matrix in one product
    (``a' = [a, |a|^2, 1]``, ``b' = [-2 b, 1, |b|^2]``).  Entries may be rounded a hair below 0."""
    one_a, one_b = a.new_ones(a.shape[0], 1), b.new_ones(b.shape[0], 1)
    return (torch.cat([a, (a * a).sum(-1, keepdim=True), one_a], -1),
            torch.cat([-2.0 * b, one_b, (b * b).sum(-1, keepdim=True)], -1))


def _smallest_columns(d2: Tensor, k: int) -> Tensor:
    """``[M, k]`` columns of each row's ``k`` smallest entries of ``d2`` ``[M, N]`` (``k <= N``; ties
    broken either way).  They lie in the ``k`` blocks of :data:`_BLOCK` columns with the smallest
    minima, or in the last ``N mod 64`` columns: a ``topk`` over those ``64 k + N mod 64`` candidates."""
    m, n = d2.shape
    n_blocks = n // _BLOCK
    if n_blocks <= k:  # a short row: one topk over it is as cheap
        return torch.topk(d2, k, dim=-1, largest=False, sorted=False).indices
    full = n_blocks * _BLOCK
    blocks = d2[:, :full].view(m, n_blocks, _BLOCK)
    chosen = torch.topk(blocks.amin(-1), k, dim=-1, largest=False, sorted=False).indices  # [M, k]
    rows = torch.arange(m, device=d2.device).unsqueeze(-1)
    candidates = torch.cat([blocks[rows, chosen].view(m, k * _BLOCK), d2[:, full:]], -1)
    best = torch.topk(candidates, k, dim=-1, largest=False, sorted=False).indices
    in_block = chosen.gather(1, (best // _BLOCK).clamp(max=k - 1)) * _BLOCK + best % _BLOCK
    return torch.where(best < k * _BLOCK, in_block, best + (full - k * _BLOCK))  # else: the last columns


def _distance_rows(a_aug: Tensor, b_aug_t: Tensor, a: Tensor, b: Tensor, *, out: Tensor | None = None,
                   nearest: int = NEAREST) -> Tensor:
    """Rows ``||a_m - b_n||^2`` ``[M, N]`` of the rows ``a`` ``[M, d]`` against ``b`` ``[N, d]``, given
    their augmented forms (``a_aug`` the rows of :func:`_augment`'s first, ``b_aug_t`` its second
    transposed): the product, written into ``out`` when given, then each row's ``nearest`` smallest
    entries recomputed as direct differences, in place.  Entries not recomputed may be a hair below 0."""
    d2 = torch.matmul(a_aug, b_aug_t, out=out) if out is not None else a_aug @ b_aug_t
    k = min(nearest, d2.shape[1])
    if k == 0 or d2.shape[0] == 0:
        return d2
    cols = _smallest_columns(d2.detach(), k)
    exact = (a.unsqueeze(1) - b[cols]).square().sum(-1)  # [M, k]: relative rounding only
    rows = torch.arange(d2.shape[0], device=d2.device).unsqueeze(-1).expand_as(cols)
    return d2.index_put_((rows, cols), exact)  # (vmap has a batching rule for index_put_, not for scatter_)


def _squared_distances(a: Tensor, b: Tensor, nearest: int = NEAREST) -> Tensor:
    """:func:`squared_distances` without its input checks."""
    a_aug, b_aug = _augment(a, b)
    return _distance_rows(a_aug, b_aug.T, a, b, nearest=nearest)


def squared_distances(a: Tensor, b: Tensor, *, nearest: int = NEAREST) -> Tensor:
    """Squared Euclidean distances ``||a_m - b_n||^2``, each row's nearest pairs exact.

    One matrix product for the whole matrix, then in every row the ``nearest`` entries it found
    smallest recomputed as direct differences (see the module docstring for what order of two keys
    can still be wrong, and when).  Differentiable.

    Args:
        a: ``[M, d]``.
        b: ``[N, d]``.

    Keyword Args:
        nearest: entries recomputed per row, >= 0 (0: the product alone).

    Returns:
        ``[M, N]`` of ``a``'s dtype; the recomputed entries are >= 0, the others may be rounded
        a hair below 0.

    Examples:
        Two keys at squared distances ``2^-40 ~ 9e-13`` and ``2^-22 ~ 2.4e-7`` from a query of norm 8:
        the product alone rounds both to 0 in float32, the recomputed entries are exact.

        >>> q = torch.ones(1, 64)
        >>> keys = q.repeat(2, 1)
        >>> keys[0, 0] += 2.0**-20
        >>> keys[1, 1] += 2.0**-11
        >>> squared_distances(q, keys, nearest=0)
        tensor([[0., 0.]])
        >>> squared_distances(q, keys)
        tensor([[9.0949e-13, 2.3842e-07]])
    """
    _check_matrix("a", a)
    _check_matrix("b", b)
    _check_same_dim("a", a, "b", b)
    if not (isinstance(nearest, int) and not isinstance(nearest, bool) and nearest >= 0):
        raise ValueError(f"nearest must be an int >= 0, got {nearest!r}")
    return _squared_distances(a, b, nearest)
