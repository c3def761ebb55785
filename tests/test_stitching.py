"""Soft transitions, attention-return trees and stitched paths in the rocks world (thesis 6.1, Fig 6.3)."""

import numpy as np
import pytest
import torch

from torchrl_attention.analysis.rocks import RocksWorldEnv, crossroad_rollout
from torchrl_attention.analysis.stitching import (
    attention_returns,
    path_distribution,
    soft_transitions,
    stack_trajectories,
    stitching_trees,
    tree_reach,
)

# the figure's defaults (scripts/toy_stitching.py)
SEED, FOCUS = 12, 1


def _trajectories(seed, n=8):
    rng = np.random.default_rng(seed)
    return [crossroad_rollout(RocksWorldEnv(), rng) for _ in range(n)]


@pytest.fixture(scope="module")
def figure_trees():
    return stitching_trees(_trajectories(SEED), focus=FOCUS, betas=[10.0, 30.0, 1000.0])


def test_soft_transitions_rows_and_dangling_keys():
    trajs = _trajectories(0, 3)
    trajs[1] = {k: v[:5] for k, v in trajs[1].items()}  # cut short: a dangling transition
    batch = stack_trajectories(trajs)
    W, keys = soft_transitions(batch["state"], batch["next_state"], batch["done"], batch["terminated"], beta=30.0)
    n = len(batch["reward"])
    assert keys.shape == (n + 1, 2) and torch.equal(keys[n], batch["next_state"][int(torch.nonzero(
        batch["done"] & ~batch["terminated"])[0])])
    sums = W.sum(1)
    assert torch.allclose(sums[~batch["terminated"]], torch.ones(()).double())
    assert torch.all(sums[batch["terminated"]] == 0)
    with pytest.raises(ValueError, match="beta"):
        soft_transitions(batch["state"], batch["next_state"], batch["done"], batch["terminated"], beta=0.0)


def test_attention_returns_match_the_soft_transitions():
    batch = stack_trajectories(_trajectories(1, 4))
    gamma, beta = 0.99, 10.0
    W, _ = soft_transitions(batch["state"], batch["next_state"], batch["done"], batch["terminated"], beta=beta)
    n = len(batch["reward"])
    q = torch.linalg.solve(torch.eye(n, dtype=W.dtype) - gamma * W[:, :n], batch["reward"])
    assert torch.allclose(attention_returns(batch, gamma=gamma, beta=beta), q, atol=1e-8)


def test_attention_returns_hard_limit_are_monte_carlo_returns():
    trajs = _trajectories(2, 1)
    batch = stack_trajectories(trajs)
    r = trajs[0]["reward"]
    mc = [sum(r[k] * 0.99 ** (k - t) for k in range(t, len(r))) for t in range(len(r))]
    assert torch.allclose(attention_returns(batch, gamma=0.99, beta=1000.0), torch.tensor(mc), atol=1e-9)


def test_tree_reach_and_paths_are_probabilities(figure_trees):
    for tree in figure_trees["trees"].values():
        reach = tree["reach"]
        assert reach[figure_trees["start"]] == pytest.approx(1.0)
        assert torch.all(reach >= -1e-12) and torch.all(reach <= 1 + 1e-9)
        assert sum(tree["paths"].values()) == pytest.approx(1.0, abs=1e-8)


def test_tree_at_beta_1000_stays_on_the_original_trajectory(figure_trees):
    tree = figure_trees["trees"][1000.0]
    assert tree["stay_probability"] > 0.99
    assert tree["paths"][figure_trees["data_paths"][FOCUS]] > 0.99
    assert tree["unseen_mass"] < 1e-6


def test_tree_at_beta_30_uses_nearby_trajectories(figure_trees):
    tree = figure_trees["trees"][30.0]
    assert tree["occupancy_on_others"] > 0.5
    assert tree["unseen_mass"] < 1e-5


def test_tree_at_beta_10_stitches_a_path_not_in_the_data(figure_trees):
    tree = figure_trees["trees"][10.0]
    assert "ENEN" not in figure_trees["data_paths"]
    assert tree["unseen"].get("ENEN", 0.0) > 1e-4  # east, north, east, north, as in the thesis
    assert tree["unseen_mass"] > 100 * figure_trees["trees"][30.0]["unseen_mass"]


def test_path_distribution_counts_long_soft_steps_as_jumps():
    s = torch.tensor([[0.5, 0.5], [5.0, 0.5], [5.0, 5.0]], dtype=torch.float64)
    s2 = torch.tensor([[1.0, 0.5], [5.0, 1.0], [5.0, 5.5]], dtype=torch.float64)
    W = torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    term = torch.tensor([False, False, True])
    assert path_distribution(W, 0, s, s2, term) == {"(jump)": 1.0}
    assert path_distribution(W, 0, s, s2, term, max_jump=10.0) == {"EN": 1.0}


def test_stack_trajectories_rejects_empty():
    with pytest.raises(ValueError, match="trajectories"):
        stack_trajectories([])


def test_tree_reach_known_chain():
    # 0 -> 1 or 2 with 1/2 each; 1 comes back to itself with 1/2 (expected 2 visits once reached)
    W = torch.tensor([[0.0, 0.5, 0.5], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    visits, reach = tree_reach(W, 0)
    assert visits.tolist() == pytest.approx([1.0, 1.0, 0.5])
    assert reach.tolist() == pytest.approx([1.0, 0.5, 0.5])
    with pytest.raises(ValueError, match="start"):
        tree_reach(W, 3)
