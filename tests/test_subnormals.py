"""training/subnormals.py: the counter, and the library's math free of subnormal floats on trained runs."""
from pathlib import Path

import pytest
import torch

from torchrl_attention.benchmarks.critic import subnormal_counts
from torchrl_attention.functional import attention_gae, attention_value
from torchrl_attention.training.subnormals import SubnormalCounter

ROOT = Path(__file__).resolve().parents[1]


def test_counter_counts_per_operation_and_skips_views_and_empty():
    with SubnormalCounter() as counter:
        x = torch.full((4,), 1e-20) * torch.full((4,), 1e-20)  # 1e-40: subnormal in float32
        x[:2].add_(0.0)  # a view of it (skipped) and an in-place add (counted: 2)
        torch.empty(100)
        (torch.ones(3, dtype=torch.float64) * 1e-310).sum()  # float64's subnormals count too
    assert counter.counts == {"aten.mul.Tensor": 7, "aten.add_.Tensor": 2, "aten.sum.default": 1}
    assert counter.sizes["aten.mul.Tensor"] == 7 and counter.total == 10


def test_far_keys_give_no_subnormal_in_the_critic_step_or_the_values():
    """Keys 9-12 apart: their kernel values (e^-81 .. e^-144) were floored at e^-87 ~ 1.6e-38, and the
    backward's weight x kernel products were subnormal. Now those kernel values are exactly 0."""
    g = torch.Generator().manual_seed(0)
    keys = torch.randn(300, 4, generator=g) * 6.0
    query = (keys[:64] + 0.1 * torch.randn(64, 4, generator=g)).requires_grad_()
    keys.requires_grad_()
    values = torch.randn(300, generator=g)
    for beta in (10.0, 100.0):
        with SubnormalCounter() as counter:
            out = attention_value(query, keys, values, beta=beta)
            out.square().sum().backward()
            with torch.no_grad():
                attention_value(query, keys, values, beta=beta)
        assert counter.total == 0, counter.counts


@pytest.mark.parametrize("kernel, scale, cases", [
    ("rbf", 0.5, [(100.0, None)]),
    ("gaussian", 3.0, [(0.1, None), (3.0, None), (100.0, None), (3.0, 8)]),  # (beta_ret, topk)
])
def test_attention_gae_far_states_give_no_subnormal_weight(kernel, scale, cases):
    """beta_ret = 100 over spread states: W' rows held weights down to e^-87 / N (subnormal)."""
    g = torch.Generator().manual_seed(0)
    n = 400
    emb = torch.randn(n, 4, generator=g) * scale
    next_emb = emb + 0.05 * torch.randn(n, 4, generator=g)
    done = torch.zeros(n, dtype=torch.bool)
    done[99::100] = True
    data = (emb, next_emb, torch.randn(n, generator=g), torch.randn(n, generator=g), torch.randn(n, generator=g),
            done, torch.zeros(n, dtype=torch.bool))
    for beta_ret, topk in cases:
        with SubnormalCounter() as counter:
            attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=beta_ret, kernel=kernel, topk=topk)
        assert counter.total == 0, (beta_ret, topk, counter.counts)


@pytest.mark.parametrize("name", ["late_ip", "late_idp", "idp", "late_pusher"])
def test_no_subnormal_floats_on_the_committed_snapshots(name):
    """Measured before the floors on the late InvertedPendulum snapshot: the estimator made 24M
    subnormal weights (37% of W'), the critic step 1,160. Now the estimator makes none and the
    critic step at most a few hundred (of its 384,000 weights), in its gradient's last product."""
    path = {"late_ip": "late_ip_att_ppo_rn_seed0.npz", "late_idp": "late_idp_att_ppo_rn_seed0.npz",
            "idp": "idp_att_ppo_rn_seed0_it10.npz", "late_pusher": "late_pusher_att_ppo_rn_seed0.npz"}[name]
    counts = subnormal_counts(ROOT / "docs" / "benchmarks" / path)
    assert counts["estimator"].total == 0, counts["estimator"].counts
    assert counts["step"].total <= 0.002 * 64 * 6000, counts["step"].counts
