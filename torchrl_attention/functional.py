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
from dataclasses import dataclass, field

import torch
from torch import Tensor

__all__ = ["rbf_kernel", "attention_value", "attention_weights", "attention_gae", "SolveInfo"]

_EXP_FLOOR = -87.0  # exp(-87) ~ 1.6e-38; below it CPU exp is ~10x slower
_CHUNK_ELEMENTS = 1 << 22  # ~16 MB of float32 per chunk of an attention matrix
_MAX_DENSE_ELEMENTS = 1 << 28  # 1 GiB of float32: beyond this the exact path refuses


# --------------------------------------------------------------------------- checks


def _check_matrix(name: str, x: Tensor) -> None:
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 2:
        raise ValueError(f"{name} must have shape [N, d] (2 dims), got shape {tuple(x.shape)}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got {x.dtype}")
    if not torch.isfinite(x).all():
        raise ValueError(f"{name} contains NaN or inf")


def _check_vector(name: str, x: Tensor, n: int, *, flag: bool = False) -> None:
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 1:
        raise ValueError(f"{name} must be flat with shape [{n}], got shape {tuple(x.shape)}")
    if x.shape[0] != n:
        raise ValueError(f"{name} has length {x.shape[0]}, expected {n}")
    if not flag and not (x.is_floating_point() and torch.isfinite(x).all()):
        raise ValueError(f"{name} must be a finite floating-point tensor (NaN, inf or {x.dtype} found)")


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


def _unnormalised_weights(query: Tensor, keys: Tensor, beta: float, beta_ker: float, exclude) -> Tensor:
    """``exp(beta * k - row max)`` [M, N], differentiable, excluded entries exactly zero."""
    logits = _sq_dist(query, keys).mul(-beta_ker).clamp(min=_EXP_FLOOR).exp().mul(beta)
    if exclude is None:
        row_max = logits.amax(-1, keepdim=True).detach()
        return (logits - row_max).clamp(min=_EXP_FLOOR).exp()
    cols = torch.arange(keys.shape[0], device=keys.device)
    mask = (cols == exclude.unsqueeze(-1)) & (exclude.unsqueeze(-1) >= 0)
    row_max = logits.detach().masked_fill(mask, float("-inf")).amax(-1, keepdim=True)
    row_max = torch.where(torch.isfinite(row_max), row_max, torch.zeros_like(row_max))
    return (logits - row_max).clamp(min=_EXP_FLOOR).exp().masked_fill(mask, 0.0)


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
    w = _unnormalised_weights(query, keys, beta, beta_ker, exclude)
    return w / w.sum(-1, keepdim=True).clamp_min(torch.finfo(w.dtype).tiny)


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
        chunk_size: query rows per chunk (default: about 4M weights per chunk).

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
    out = []
    for start in range(0, query.shape[0], rows):
        ex = None if exclude is None else exclude[start : start + rows]
        w = _unnormalised_weights(query[start : start + rows], keys, beta, beta_ker, ex)
        out.append((w @ values) / w.sum(-1).clamp_min(torch.finfo(w.dtype).tiny))
    return torch.cat(out) if out else query.new_zeros(0)


# --------------------------------------------------------------------------- attention-GAE


@dataclass
class SolveInfo:
    """What :func:`attention_gae` did, returned when ``return_info=True``.

    Attributes:
        solver: ``"gmres"``, ``"fixed_point"``, ``"dense"`` or ``"trajectory"``.
        iterations: matrix-vector products used by the iterative solver (0 otherwise).
        residual: final relative residual ``||delta - (I - gamma*lmbda*W_TT) A|| / ||delta||``.
        dropped_mass: ``[N]`` softmax mass of each row outside its kept top-k keys
            (zeros when ``topk`` is None: nothing is dropped).
    """

    solver: str
    iterations: int
    residual: float
    dropped_mass: Tensor = field(repr=False)


class _AttentionMatrix:
    """The soft-transition matrix W' [N, N + D], dense or as top-k rows (index, weight)."""

    def __init__(self, next_embedding, keys, terminated, beta_ret, beta_ker, topk, chunk_size):
        n, n_keys = next_embedding.shape[0], keys.shape[0]
        self.n = n
        rows = _chunk_rows(n, n_keys, chunk_size)
        self.topk = None if topk is None else min(topk, n_keys)
        if self.topk is None:
            if n * n_keys > _MAX_DENSE_ELEMENTS:
                raise ValueError(
                    f"the exact attention matrix would hold {n}x{n_keys} weights; "
                    f"pass topk=<int> for memories this large"
                )
            self.dense = next_embedding.new_empty(n, n_keys)
        else:
            self.index = torch.empty(n, self.topk, dtype=torch.long, device=keys.device)
            self.weight = next_embedding.new_empty(n, self.topk)
        self.dropped_mass = next_embedding.new_zeros(n)
        for start in range(0, n, rows):
            stop = min(n, start + rows)
            logw = _log_weights(next_embedding[start:stop], keys, beta_ret, beta_ker)
            w = logw.exp_()
            if self.topk is None:
                self.dense[start:stop] = w.div_(w.sum(-1, keepdim=True))
            else:
                kept, idx = torch.topk(w, self.topk, dim=-1, sorted=False)
                kept_sum = kept.sum(-1, keepdim=True)
                self.dropped_mass[start:stop] = 1.0 - kept_sum.squeeze(-1) / w.sum(-1)
                self.index[start:stop] = idx
                self.weight[start:stop] = kept / kept_sum
        live = (~terminated).to(next_embedding.dtype)
        if self.topk is None:
            self.dense.mul_(live.unsqueeze(-1))
            self.transitions = self.dense[:, :n]
        else:
            self.weight.mul_(live.unsqueeze(-1))
            self.dropped_mass.mul_(live)
            self.in_transitions = self.index < n
            self.index_t = torch.where(self.in_transitions, self.index, torch.zeros_like(self.index))
            self.weight_t = self.weight * self.in_transitions

    def apply(self, key_values: Tensor) -> Tensor:
        """``W' @ key_values`` over all N + D keys."""
        if self.topk is None:
            return self.dense @ key_values
        return (self.weight * key_values[self.index]).sum(-1)

    def apply_transitions(self, x: Tensor) -> Tensor:
        """``W'_TT @ x``: the block of W' over transition keys only."""
        if self.topk is None:
            return self.transitions @ x
        return (self.weight_t * x[self.index_t]).sum(-1)

    def dense_transitions(self) -> Tensor:
        if self.topk is None:
            return self.transitions.clone()
        out = self.weight_t.new_zeros(self.n, self.n)
        return out.scatter_add_(1, self.index_t, self.weight_t)


def _default_tol(dtype: torch.dtype) -> float:
    return 1e-10 if dtype == torch.float64 else 1e-6


def _gmres(matvec, b: Tensor, *, tol: float, max_iter: int, restart: int = 40):
    """Restarted GMRES for ``(I - M) x = b``, ``matvec(x) = M x``.

    Stops when the relative residual ``||b - (I - M) x|| / ||b||`` is at most ``tol``
    (checked on the true residual at each restart).  Returns (x, iterations, residual).
    """
    b_norm = torch.linalg.vector_norm(b)
    x = torch.zeros_like(b)
    if b_norm == 0:
        return x, 0, 0.0
    iterations = 0
    r = b.clone()
    while True:
        r_norm = torch.linalg.vector_norm(r)
        rel = float(r_norm / b_norm)
        if rel <= tol or iterations >= max_iter:
            return x, iterations, rel
        m = min(restart, max_iter - iterations)
        basis = b.new_zeros(m + 1, b.shape[0])
        hess = torch.zeros(m + 1, m, dtype=torch.float64)
        basis[0] = r / r_norm
        rhs = torch.zeros(m + 1, dtype=torch.float64)
        rhs[0] = float(r_norm)
        j_used = 0
        for j in range(m):
            w = basis[j] - matvec(basis[j])
            iterations += 1
            # classical Gram-Schmidt, twice (as stable as modified, and two matrix products)
            for _ in range(2):
                h = basis[: j + 1] @ w
                w = w - h @ basis[: j + 1]
                hess[: j + 1, j] += h.double()
            h_next = torch.linalg.vector_norm(w)
            hess[j + 1, j] = float(h_next)
            j_used = j + 1
            y = torch.linalg.lstsq(hess[: j + 2, : j + 1], rhs[: j + 2, None]).solution[:, 0]
            est = torch.linalg.vector_norm(hess[: j + 2, : j + 1] @ y - rhs[: j + 2])
            if float(h_next) <= 1e-14 * float(r_norm) or est <= 0.5 * tol * b_norm:
                break
            basis[j + 1] = w / h_next
        x = x + y.to(b.dtype) @ basis[:j_used]
        r = b - (x - matvec(x))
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


def _trajectory_recursion(delta: Tensor, done: Tensor, discount: float) -> Tensor:
    """``A_t = delta_t + discount * (1 - done_t) * A_{t+1}`` backwards along the flat order."""
    d = delta.detach().cpu().double().tolist()
    cut = done.detach().cpu().tolist()
    out = [0.0] * len(d)
    acc = 0.0
    for t in range(len(d) - 1, -1, -1):
        acc = d[t] + (0.0 if cut[t] else discount * acc)
        out[t] = acc
    return torch.tensor(out, dtype=delta.dtype, device=delta.device)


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
    chunk_size: int | None = None,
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
    ``(I - gamma*lmbda*W'_TT) A = delta``; it stops when the true relative residual is below
    ``tol`` (default 1e-10 in float64, 1e-6 in float32).  The system's inf-norm condition number
    is at most ``(1 + gamma*lmbda) / (1 - gamma*lmbda)``, so the relative error is at most that
    times ``tol``.  ``"fixed_point"`` iterates ``A <- delta + gamma*lmbda*W'_TT A`` until the
    contraction bound guarantees relative error ``tol``; ``"dense"`` is ``torch.linalg.solve``
    (O(N^3): for tests and small N).  If ``gamma * lmbda == 1`` the system can be singular; the
    iterative solvers then raise ``RuntimeError`` if they do not reach ``tol`` in ``max_iter``.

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
        topk: if set, each row of W' keeps only its ``topk`` largest weights, renormalised
            (softmax over the kept keys); the full row is still computed chunk by chunk, so the
            dropped softmax mass is known exactly (``SolveInfo.dropped_mass``) and no dense
            N x N matrix is ever held.  ``None`` (default) is the exact dense answer.
        chunk_size: rows of W' computed at a time (default: about 4M weights per chunk).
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
    done = done.bool()
    terminated = terminated.bool()
    done = done | terminated
    tol = _default_tol(embedding.dtype) if tol is None else tol

    dangling = done & ~terminated
    keys = torch.cat([embedding, next_embedding[dangling]])
    key_values = torch.cat([value, next_value[dangling]])
    W = _AttentionMatrix(next_embedding, keys, terminated, beta_ret, beta_ker, topk, chunk_size)
    delta = reward + gamma * W.apply(key_values) - value
    discount = gamma * lmbda

    if recursion == "trajectory":
        advantage = _trajectory_recursion(delta, done, discount)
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
            advantage, iterations, residual = _gmres(matvec, delta, tol=tol, max_iter=max_iter)
        else:
            advantage, iterations, residual = _fixed_point(matvec, delta, tol=tol, max_iter=max_iter, rate=discount)
        name = solver
        if not residual <= max(tol, 10 * _default_tol(delta.dtype)) and iterations >= max_iter:
            raise RuntimeError(
                f"attention_gae: {solver} did not converge in {max_iter} iterations "
                f"(relative residual {residual:.2e}); gamma * lmbda = {discount} may make the system singular"
            )
    value_target = advantage + value
    if return_info:
        return advantage, value_target, SolveInfo(name, iterations, residual, W.dropped_mass)
    return advantage, value_target
