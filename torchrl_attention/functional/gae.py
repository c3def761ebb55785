"""Attention-GAE: advantages over the implicit MDP in which next states soft-transition (docs/method.md).

:func:`attention_gae` builds the soft-transition matrix W' (:mod:`.soft_transitions`), the
attention TD errors, and solves ``(I - gamma*lmbda*W'_TT) A = delta`` (:func:`_solve`, with the
solvers of :mod:`.solvers`).  :func:`segment_returns` is the Monte Carlo return within segments,
:func:`episode_ends_terminated` whether each step's episode segment ends in a termination.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from torchrl_attention.functional.checks import _check_gae_inputs, _check_kernel, _check_unit, _check_vector
from torchrl_attention.functional.soft_transitions import SoftTransitions, build_soft_transitions
from torchrl_attention.functional.solvers import _backward_recurrence, _default_tol, _fixed_point, _gmres

__all__ = ["SolveInfo", "attention_gae", "episode_ends_terminated", "segment_returns"]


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



def segment_returns(reward: Tensor, done: Tensor, *, gamma: float, validate: bool = True) -> Tensor:
    """Discounted reward-to-go within segments: ``G_i = r_i + gamma * G_{i+1}``, cut where ``done_i``.

    The Monte Carlo return of every transition of a flat batch whose rows run in time order
    within each segment; a segment's last transition (``done``) returns its reward alone (no
    bootstrap).

    Args:
        reward (Tensor): ``[N]`` rewards.
        done (Tensor): ``[N]`` flags, the segment ends after this transition.

    Keyword Args:
        gamma (float): discount in ``[0, 1]``.
        validate (bool): check that ``reward`` holds no NaN or inf (default ``True``; ``False``
            skips that read of its values; the shapes are always checked).

    Returns:
        ``[N]`` returns, ``reward``'s dtype.

    Examples:
        >>> segment_returns(torch.ones(4), torch.tensor([False, True, False, False]), gamma=0.5)
        tensor([1.5000, 1.0000, 1.5000, 1.0000])
    """
    if not isinstance(reward, Tensor) or reward.ndim != 1:
        raise ValueError(f"reward must be a flat [N] tensor, got {getattr(reward, 'shape', reward)!r}")
    _check_vector("reward", reward, reward.shape[0], validate=validate)
    _check_vector("done", done, reward.shape[0], flag=True)
    _check_unit("gamma", gamma)
    return _backward_recurrence(reward, gamma * (~done.bool()).to(reward.dtype))


def episode_ends_terminated(done: Tensor, terminated: Tensor) -> Tensor:
    """Per step, whether its episode segment ends in a termination within its row of time.

    The last dim is time (``[T]``, or ``[num_envs, T]`` as a TorchRL collector returns it).  A step's
    segment runs up to the first ``done`` at or after it in its row; the result is that step's
    ``terminated`` flag, or ``False`` when no ``done`` follows in the row (a segment cut by the end of
    the row is not known to terminate).  A ``done`` without ``terminated`` (a time limit) gives
    ``False``.  Vectorised: a reverse running minimum over time, no loop.

    Args:
        done (Tensor): ``[..., T]`` bool flags, the segment ends after this step.
        terminated (Tensor): ``[..., T]`` bool flags, it ends in a termination (implies ``done``).

    Returns:
        ``[..., T]`` bool tensor, on ``done``'s device.

    Examples:
        >>> done = torch.tensor([False, True, False, True, False])
        >>> terminated = torch.tensor([False, True, False, False, False])
        >>> episode_ends_terminated(done, terminated)  # a fall, a time limit, a cut segment
        tensor([ True,  True, False, False, False])
    """
    for name, x in (("done", done), ("terminated", terminated)):
        if not isinstance(x, Tensor) or x.dtype != torch.bool or x.ndim == 0:
            raise ValueError(f"{name} must be a bool tensor of shape [..., T], got "
                             f"{getattr(x, 'dtype', type(x).__name__)} of shape {tuple(getattr(x, 'shape', ()))}")
    if done.shape != terminated.shape:
        raise ValueError(f"done and terminated have different shapes ({tuple(done.shape)} and "
                         f"{tuple(terminated.shape)})")
    steps = done.shape[-1]
    time = torch.arange(steps, device=done.device)
    # the first done at or after each step (steps: none follows in the row)
    first_done = torch.where(done, time, steps).flip(-1).cummin(-1).values.flip(-1)
    padded = torch.cat([terminated, terminated.new_zeros(*terminated.shape[:-1], 1)], -1)
    return padded.gather(-1, first_done)



def _solve(W: SoftTransitions, delta: Tensor, done: Tensor, *, discount: float, recursion: str, solver: str,
           tol: float, max_iter: int) -> tuple[Tensor, SolveInfo]:
    """``A`` from the TD errors ``delta``: along the trajectories (``recursion="trajectory"``), or
    the solve of ``(I - discount * W'_TT) A = delta`` by ``solver``.  An iterative solve whose
    residual stays above ``max(tol, 10 * default tol)`` raises ``RuntimeError``."""
    iterations, residual = 0, 0.0
    if recursion == "trajectory":
        solver = "trajectory"
        advantage = _backward_recurrence(delta, discount * (~done).to(delta.dtype))
    elif discount == 0.0:
        advantage = delta.clone()
    elif solver == "dense":
        system = torch.eye(W.n, dtype=delta.dtype, device=delta.device) - discount * W.dense_transitions()
        advantage = torch.linalg.solve(system, delta)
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
        if not residual <= max(tol, 10 * _default_tol(delta.dtype)):
            raise RuntimeError(
                f"attention_gae: {solver} did not converge ({iterations} of at most {max_iter} iterations, "
                f"relative residual {residual:.2e}); gamma * lmbda = {discount} may make the system singular"
            )
    return advantage, SolveInfo(solver, iterations, residual, W.dropped_mass, W.nnz, W.sparse)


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
    kernel: str = "rbf",
    validate: bool = True,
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
    is one-hot on the true next state (``beta_ret -> inf``) this is TorchRL's GAE.  In float32 that
    holds where each true successor is nearer than any other key by a squared-distance gap above
    the RBF kernel's resolution (about ``1e-7 / beta_ker``) and ``beta_ret * beta_ker * gap >> 1``:
    at such ``beta_ret`` each row's nearest distances are recomputed exactly (one matrix product
    alone rounds them by ~1e-5; :mod:`~torchrl_attention.functional.distances` says when an order
    can still be wrong).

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
        kernel: ``"rbf"`` (default, the thesis's ``beta_ret * k``) or ``"gaussian"``: ``W'[i, j] =
            softmax_j(beta_ret * log k(e'_i, key_j)) = softmax_j(-beta_ret * beta_ker * d^2)``, whose
            sharpness ``beta_ret`` does not cap (docs/temperatures.md); every path above has its form.
        validate: run the checks that read tensor values (default ``True``): no NaN or inf in the
            embeddings, rewards and values, ``done`` and ``terminated`` 0 or 1.  ``False`` skips
            them (each is a device sync); shapes, dtypes and hyperparameters are always checked.
            The solvers' convergence check is no input check: it always runs.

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
    _check_gae_inputs(embedding, next_embedding, reward, value, next_value, done, terminated,
                      gamma=gamma, lmbda=lmbda, beta_ret=beta_ret, beta_ker=beta_ker, recursion=recursion,
                      solver=solver, topk=topk, max_iter=max_iter, tol=tol, prune=prune, workspace=workspace,
                      validate=validate)
    _check_kernel(kernel)
    n = embedding.shape[0]
    terminated = terminated.bool()
    done = done.bool() | terminated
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
    W = build_soft_transitions(next_embedding, keys, n, terminated, beta_ret, beta_ker, topk, prune, chunk_size,
                               successor=successor, workspace=workspace, kernel=kernel)
    delta = reward + gamma * W.apply(key_values) - value
    advantage, info = _solve(W, delta, done, discount=gamma * lmbda, recursion=recursion, solver=solver,
                             tol=tol, max_iter=max_iter)
    value_target = advantage + value
    if return_info:
        return advantage, value_target, info
    return advantage, value_target
