"""The rocks world (thesis 6.1): geometry, dynamics, registration and the crossroad policy."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from torchrl_attention.analysis import rocks
from torchrl_attention.analysis.rocks import (
    ROCKS,
    STEP,
    RocksWorldEnv,
    crossroad_policy,
    crossroad_rollout,
    in_crossroad,
    in_goal,
    in_rock,
    path_string,
    segment_blocked,
)

EAST = np.array([1.0, 0.0], np.float32)
NORTH = np.array([0.0, 1.0], np.float32)


def _full_path(traj):
    return path_string(list(traj["observation"]) + [traj["next_observation"][-1]])


def test_geometry_rocks_and_corridors():
    # four rocks of side 3.5 leave corridors of width 1 at 0.5, 5, 9.5 and 9 crossroads
    assert len(ROCKS) == 4
    for x0, x1, y0, y1 in ROCKS:
        assert x1 - x0 == pytest.approx(3.5) and y1 - y0 == pytest.approx(3.5)
    assert in_rock((2.75, 2.75)) and in_rock((7.25, 7.25)) and in_rock((2.75, 7.25)) and in_rock((7.25, 2.75))
    for c in (0.5, 5.0, 9.5):
        for t in np.linspace(0.0, 10.0, 41):
            assert not in_rock((c, t)) and not in_rock((t, c))
    crossroads = {in_crossroad((a, b)) for a in (0.5, 5.0, 9.5) for b in (0.5, 5.0, 9.5)}
    assert crossroads == {(i, j) for i in range(3) for j in range(3)}
    assert in_crossroad((2.75, 0.5)) is None


def test_start_and_goal_positions():
    env = RocksWorldEnv()
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        assert in_crossroad(obs) == (0, 0)
        assert np.all(np.abs(obs - 0.5) <= 0.2 + 1e-6)
    assert in_goal((9.5, 9.5)) and in_goal((9.01, 9.99)) and not in_goal((9.5, 8.9)) and not in_goal((0.5, 0.5))
    env = RocksWorldEnv(start_spread=0.0)
    assert env.reset(seed=0)[0].tolist() == [0.5, 0.5]


def test_reset_seeding_reproducible():
    a, b = RocksWorldEnv(), RocksWorldEnv()
    assert np.array_equal(a.reset(seed=7)[0], b.reset(seed=7)[0])
    assert not np.array_equal(a.reset(seed=7)[0], a.reset(seed=8)[0])
    t1 = crossroad_rollout(RocksWorldEnv(), np.random.default_rng(3))
    t2 = crossroad_rollout(RocksWorldEnv(), np.random.default_rng(3))
    for k in t1:
        assert np.array_equal(t1[k], t2[k])


def test_rocks_block_movement():
    env = RocksWorldEnv()
    env.reset(options={"start": (0.9, 0.9)})
    obs, reward, terminated, truncated, info = env.step(np.array([1.0, 1.0], np.float32))  # into the SW rock
    assert info["blocked"] and obs.tolist() == pytest.approx([0.9, 0.9])
    assert reward == pytest.approx(-rocks.TIME_COST)
    env.reset(options={"start": (0.5, 0.2)})
    obs, *_, info = env.step(np.array([0.0, -1.0], np.float32))  # off the map
    assert info["blocked"] and obs.tolist() == pytest.approx([0.5, 0.2])
    env.reset(options={"start": (0.8, 2.0)})
    obs, *_, info = env.step(np.array([1.0, 0.0], np.float32))  # a vertical corridor's wall
    assert info["blocked"]
    # a move that only grazes a rock's corner inside the segment is blocked too
    assert segment_blocked((0.8, 1.3), (1.3, 0.8)) and not segment_blocked((4.5, 2.0), (4.5, 2.5))
    with pytest.raises(ValueError, match="start"):
        env.reset(options={"start": (2.0, 2.0)})


def test_goal_terminates_with_reward():
    env = RocksWorldEnv()
    env.reset(options={"start": (9.5, 8.8)})
    obs, reward, terminated, truncated, _ = env.step(NORTH)
    assert terminated and not truncated and in_goal(obs)
    expected = rocks.GOAL_REWARD - rocks.TIME_COST - STEP * rocks.altitude_cost(float(obs[1]))
    assert reward == pytest.approx(expected, abs=1e-6)


def test_paths_differ_in_return():
    # east moves cost more the further north: the six corridor paths have six different returns
    returns = {}
    rng = np.random.default_rng(0)
    env = RocksWorldEnv(start_spread=0.0)
    for _ in range(60):
        traj = crossroad_rollout(env, rng)
        returns.setdefault(_full_path(traj), set()).add(round(float(traj["reward"].sum()), 6))
    assert set(returns) == {"EENN", "ENEN", "ENNE", "NEEN", "NENE", "NNEE"}
    assert all(len(v) == 1 for v in returns.values())  # deterministic given the path
    values = sorted(next(iter(v)) for v in returns.values())
    assert len(set(values)) == 6
    assert next(iter(returns["EENN"])) == values[-1] and next(iter(returns["NNEE"])) == values[0]


def test_crossroad_policy_never_walks_into_a_rock():
    rng = np.random.default_rng(0)
    env = RocksWorldEnv()
    for _ in range(50):
        traj = crossroad_rollout(env, rng)
        assert traj["terminated"][-1] and not traj["truncated"].any()
        steps = np.linalg.norm(traj["next_observation"] - traj["observation"], axis=1)
        assert np.allclose(steps, STEP, atol=1e-5)  # never blocked
        assert not any(in_rock(s) for s in traj["next_observation"])
    # from any free state, too
    for x in np.linspace(0.0, 10.0, 81):
        for y in np.linspace(0.0, 10.0, 81):
            if in_rock((x, y)) or in_goal((x, y)):
                continue
            action = crossroad_policy((x, y), rng)
            assert not segment_blocked((x, y), np.array([x, y]) + STEP * action), (x, y, action)


def test_crossroad_policy_even_choice_and_keeps_direction():
    rng = np.random.default_rng(1)
    choices = [tuple(crossroad_policy((0.55, 0.45), rng)) for _ in range(2000)]
    north = np.mean([c == (0.0, 1.0) for c in choices])
    assert 0.45 < north < 0.55
    assert np.array_equal(crossroad_policy((2.0, 0.6), rng), EAST)  # horizontal corridor
    assert np.array_equal(crossroad_policy((0.4, 2.0), rng), NORTH)  # vertical corridor
    assert np.array_equal(crossroad_policy((5.0, 9.5), rng), EAST)  # top row: only east
    assert np.array_equal(crossroad_policy((9.5, 5.0), rng), NORTH)  # right column: only north
    # one decision per crossroad: every trajectory is a monotone corridor path
    for _ in range(30):
        assert len(_full_path(crossroad_rollout(RocksWorldEnv(), rng))) == 4


def test_gymnasium_check_env():
    check_env(RocksWorldEnv(), skip_render_check=True)
    env = gym.make(rocks.ROCKS_WORLD_ID)
    assert env.spec.max_episode_steps == 200
    check_env(env.unwrapped, skip_render_check=True)


def test_torchrl_check_env_specs():
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(rocks.ROCKS_WORLD_ID)
    check_env_specs(env, seed=0)
    td = env.rollout(300, break_when_any_done=True)
    assert td["next", "done"].any() and td["observation"].shape[-1] == 2
