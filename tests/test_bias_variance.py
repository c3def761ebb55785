"""Fig 6.4's protocol: Monte Carlo returns against attention returns in the rocks world."""

import numpy as np
import pytest

from torchrl_attention.analysis.bias_variance import (
    attention_return_samples,
    interval_inside,
    monte_carlo_returns,
    summarize,
)
from torchrl_attention.analysis.rocks import RocksWorldEnv, crossroad_rollout


def _first_transition(seed=0):
    traj = crossroad_rollout(RocksWorldEnv(), np.random.default_rng(seed))
    return {k: traj[k][0] for k in ("observation", "action", "reward", "next_observation", "terminated")}


def test_monte_carlo_returns_take_the_corridor_path_values():
    tr = _first_transition()
    g = monte_carlo_returns(tr, n=40, gamma=0.99, generator=np.random.default_rng(1))
    values = np.unique(np.round(g, 9))
    assert 1 < len(values) <= 6  # one value per corridor path still open
    terminal = dict(tr, terminated=True)
    assert np.all(monte_carlo_returns(terminal, n=3, gamma=0.99, generator=np.random.default_rng(0))
                  == tr["reward"])


def test_attention_returns_without_other_trajectories_are_returns():
    tr = _first_transition()
    g = monte_carlo_returns(tr, n=40, gamma=0.99, generator=np.random.default_rng(1))
    q = attention_return_samples(tr, n=10, gamma=0.99, betas=[1000.0], n_fresh=0,
                                 generator=np.random.default_rng(2))[1000.0]
    possible = np.unique(np.round(g, 6))
    assert all(np.isclose(possible, v, atol=1e-6).any() for v in q)


def test_attention_returns_reduce_variance():
    tr = _first_transition()
    g = monte_carlo_returns(tr, n=60, gamma=0.99, generator=np.random.default_rng(1))
    q = attention_return_samples(tr, n=60, gamma=0.99, betas=[30.0], generator=np.random.default_rng(2))
    assert q[30.0].std() < 0.8 * g.std()


def test_summarize_and_interval():
    s = summarize(np.array([0.0, 2.0, 4.0]), {10.0: np.array([2.5, 2.5, 2.5])})
    att = s["attention"]["10.0"]
    assert att["bias"] == pytest.approx(0.5) and att["std"] == 0.0 and att["std_interval_inside_return"]
    assert not interval_inside(np.array([0.0, 10.0]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="n"):
        monte_carlo_returns(_first_transition(), n=0, gamma=0.99, generator=np.random.default_rng(0))
