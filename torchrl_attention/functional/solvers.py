"""Linear solvers of attention-GAE's system ``(I - M) x = b``, and the backward recurrence.

:func:`_gmres` (restarted, right-preconditioned), :func:`_fixed_point` (with a contraction
bound as its stopping rule) and :func:`_backward_recurrence` (``x_t = b_t + a_t x_{t+1}`` by
recursive doubling: GAE along trajectories, and GMRES's preconditioner).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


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
    tiny = torch.finfo(a.dtype).tiny ** 0.5  # a window's product below it ends the chain: its terms
    while stride < n and bool(a.any()):     # are below the resolution, and its square would be subnormal
        x[:-stride] += a[:-stride] * x[stride:]
        a[:-stride] = a[:-stride] * a[stride:]
        a[-stride:] = 0.0  # their windows reach past the end: finished
        a.masked_fill_(a.abs() < tiny, 0.0)
        stride *= 2
    return x
