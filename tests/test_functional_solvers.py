"""torchrl_attention.functional.solvers: GMRES, fixed-point iteration and the backward recurrence, alone and as
attention_gae's solvers (against the dense float64 solve of reference.py)."""

import pytest
import torch

import reference as ref
from builders import as_lists, segments
from torchrl_attention.functional import attention_gae


@pytest.mark.parametrize("solver", ["gmres", "fixed_point", "dense"])
def test_attention_gae_solvers_match_dense_float64(solver):
    data = segments(300, seed=7, d=3, scale=0.5)
    adv, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=100.0, solver=solver, return_info=True)
    want, _ = ref.attention_gae(*as_lists(*data), 0.99, 0.95, 100.0)
    want = torch.tensor(want, dtype=torch.float64)
    rel = (adv - want).abs().max() / want.abs().max()
    assert rel < 1e-6, (solver, float(rel), info)


@pytest.mark.parametrize("solver", ["gmres", "fixed_point"])
def test_attention_gae_singular_system_raises_instead_of_returning(solver):
    # two states that lead to each other, no termination, gamma * lambda = 1: I - W'_TT is singular
    emb = torch.tensor([[0.0, 0.0], [5.0, 0.0]], dtype=torch.float64)
    data = (emb, emb.flip(0), torch.ones(2, dtype=torch.float64), torch.zeros(2, dtype=torch.float64),
            torch.zeros(2, dtype=torch.float64), torch.zeros(2, dtype=torch.bool), torch.zeros(2, dtype=torch.bool))
    with pytest.raises(RuntimeError, match=f"{solver} did not converge"):
        attention_gae(*data, gamma=1.0, lmbda=1.0, beta_ret=100.0, solver=solver, max_iter=500)
    if solver == "gmres":  # a breakdown, then stagnation: it stops at once, not after max_iter
        with pytest.raises(RuntimeError, match=r"gmres did not converge \(\d of at most 500"):
            attention_gae(*data, gamma=1.0, lmbda=1.0, beta_ret=100.0, solver=solver, max_iter=500)


def test_attention_gae_gmres_returns_nothing_unconverged():
    # max_iter too small for the tolerance: an error, never a silently inaccurate advantage
    data = segments(120, seed=30, d=2, scale=0.3)
    with pytest.raises(RuntimeError, match="did not converge"):
        attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=10.0, max_iter=2)


@pytest.mark.parametrize("n", [1, 2, 7, 64, 1000])
def test_backward_recurrence_matches_loop(n):
    from torchrl_attention.functional import _backward_recurrence

    g = torch.Generator().manual_seed(n)
    b = torch.randn(n, generator=g, dtype=torch.float64)
    a = torch.rand(n, generator=g, dtype=torch.float64)
    a[torch.rand(n, generator=g) < 0.05] = 0.0  # segment ends
    want, acc = [0.0] * n, 0.0
    for t in range(n - 1, -1, -1):
        acc = b[t].item() + (a[t].item() * acc if t + 1 < n else 0.0)
        want[t] = acc
    torch.testing.assert_close(_backward_recurrence(b, a), torch.tensor(want, dtype=torch.float64),
                               rtol=1e-12, atol=1e-12)


def test_attention_gae_gmres_preconditioner_solves_the_hard_limit_at_once():
    # one-hot soft transitions: the successor-diagonal preconditioner is the exact inverse, so
    # GMRES needs one product and the check of its residual (unpreconditioned: one per step of
    # the longest chain)
    data = segments(200, seed=12, d=2, scale=3.0)
    _, _, info = attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=1e6, return_info=True)
    assert info.iterations <= 2 and info.residual < 1e-10, info

