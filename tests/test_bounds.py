"""Theorem 1 (thesis 6.2): the bias bound, and the implicit-MDP bias it bounds, on instances with known V."""

import math

import pytest
import torch

from torchrl_attention.analysis.bounds import (
    bias_bound,
    bound_sweep,
    diameter,
    exact_values,
    implicit_values,
    lipschitz_constant,
    measure_instance,
    random_instance,
    two_state_instance,
)

BETAS = [1.0, 10.0, 100.0, 1e3, 1e4, 1e5, 1e6]


def test_bias_bound_formula():
    gamma, L, D, n, beta = 0.9, 2.0, 3.0, 7, 50.0
    expected = gamma * L * D * n / ((1 - gamma) * math.sqrt(2 * math.e * beta))
    assert bias_bound(gamma, L, D, n, beta) == pytest.approx(expected, rel=1e-12)
    corrected = expected / math.sqrt(1 - math.exp(-D * D))
    assert bias_bound(gamma, L, D, n, beta, corrected=True) == pytest.approx(corrected, rel=1e-12)
    # ~ 1 / sqrt(beta)
    assert bias_bound(gamma, L, D, n, 4 * beta) == pytest.approx(expected / 2, rel=1e-12)


@pytest.mark.parametrize("kwargs, name", [
    (dict(gamma=1.0), "gamma"), (dict(gamma=-0.1), "gamma"), (dict(lipschitz=-1.0), "lipschitz"),
    (dict(radius=0.0), "radius"), (dict(n=0), "n"), (dict(beta=0.0), "beta"), (dict(beta=float("nan")), "beta"),
])
def test_bias_bound_bad_input_raises(kwargs, name):
    args = dict(gamma=0.9, lipschitz=1.0, radius=1.0, n=3, beta=10.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        bias_bound(**args)


def test_instance_values_exact():
    inst = random_instance(torch.Generator().manual_seed(1), n_trajectories=3, max_length=6)
    gamma = 0.9
    v = exact_values(inst, gamma=gamma)
    # Bellman equation along each trajectory; terminal steps are worth their reward
    term = inst["terminated"]
    nxt = torch.cat([v[1:], v[:1]])
    assert torch.allclose(v, inst["reward"] + gamma * torch.where(term, 0.0, nxt), atol=1e-12)
    # each non-terminal next state is the next buffer state (the proof needs it)
    idx = torch.nonzero(~term).flatten()
    assert torch.equal(inst["next_state"][idx], inst["state"][idx + 1])


def test_implicit_values_hard_limit_equal_values():
    inst = random_instance(torch.Generator().manual_seed(2), n_trajectories=3, max_length=6, scale=3.0)
    v = exact_values(inst, gamma=0.9)
    assert torch.allclose(implicit_values(inst, gamma=0.9, beta=1e8), v, atol=1e-9)


def test_implicit_values_solve_the_implicit_bellman_equation():
    inst = random_instance(torch.Generator().manual_seed(3), n_trajectories=2, max_length=5, scale=0.5)
    gamma, beta = 0.8, 5.0
    s, s2 = inst["state"], inst["next_state"]
    w = torch.softmax(beta * torch.exp(-torch.cdist(s2, s) ** 2), dim=1) * (~inst["terminated"])[:, None]
    v_tilde = torch.linalg.solve(torch.eye(len(s), dtype=s.dtype) - gamma * w, inst["reward"])
    assert torch.allclose(implicit_values(inst, gamma=gamma, beta=beta), v_tilde, atol=1e-10)


def test_lipschitz_and_diameter():
    s = torch.tensor([[0.0, 0.0], [3.0, 4.0]], dtype=torch.float64)
    assert diameter(s) == 5.0
    assert lipschitz_constant(s, torch.tensor([0.0, 10.0], dtype=torch.float64)) == 2.0


def test_bias_bound_corrected_holds_on_every_random_instance():
    rows = bound_sweep(torch.Generator().manual_seed(0), n_instances=60, betas=BETAS)
    checked = 0
    for r in rows:
        for b, bias, bound in zip(r["beta"], r["bias"], r["bound_corrected"]):
            assert bias <= bound * (1 + 1e-9), (r["scale"], r["gamma"], b, bias, bound)
            checked += 1
    assert checked == 60 * len(BETAS)


def test_bias_bound_thesis_formula_holds_when_states_spread():
    # For D >= 2 the thesis's formula is within 1 % of the corrected bound.
    rows = bound_sweep(torch.Generator().manual_seed(1), n_instances=40, betas=BETAS, scale_range=(1.5, 3.0))
    spread = [r for r in rows if r["radius"] >= 2.0]
    assert len(spread) >= 30
    for r in spread:
        for b, bias, bound in zip(r["beta"], r["bias"], r["bound"]):
            assert bias <= bound, (r["scale"], b, bias, bound)


def test_bias_bound_thesis_formula_fails_on_close_states():
    # The proof's "e^{-d^2} - 1 < -d^2 / D^2" runs the wrong way; two states 0.01 apart break the formula.
    m = measure_instance(two_state_instance(0.01), gamma=0.9, betas=[1e3])
    assert m["n"] == 2 and m["radius"] == pytest.approx(0.01) and m["lipschitz"] == pytest.approx(100.0)
    assert m["bias"][0] > 3 * m["bound"][0]
    assert m["bias"][0] <= m["bound_corrected"][0]


def test_measured_bias_shrinks_as_beta_grows():
    rows = bound_sweep(torch.Generator().manual_seed(2), n_instances=40, betas=BETAS)
    bias = torch.tensor([r["bias"] for r in rows])
    mean = bias.mean(0)
    assert torch.all(mean[1:] < mean[:-1])
    assert torch.all(bias[:, -1] <= bias[:, 0] + 1e-12)
    assert float(mean[-1]) < 1e-2 * float(mean[0])
