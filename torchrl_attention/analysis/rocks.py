"""The 2D rocks world of the thesis (section 6.1) and its crossroad policy.

Geometry (all lengths in the units of the state, the map is ``[0, 10] x [0, 10]``):

* Four square rocks of side 3.5 fill the middle: ``[1, 4.5] x [1, 4.5]``,
  ``[5.5, 9] x [1, 4.5]``, ``[1, 4.5] x [5.5, 9]`` and ``[5.5, 9] x [5.5, 9]``
  (open sets: moving along a rock's edge is allowed).
* What is left is a lattice of corridors of width 1: three horizontal ones
  (``y`` in ``[0, 1]``, ``[4.5, 5.5]``, ``[9, 10]``) and three vertical ones (the
  same bands in ``x``), crossing at 9 square **crossroads** of side 1 centred at
  ``(c_a, c_b)``, ``c = (0.5, 5.0, 9.5)``; crossroad ``(a, b)`` is column ``a``,
  row ``b``.
* The start is drawn uniformly in ``[0.3, 0.7] x [0.3, 0.7]`` (the south-west
  crossroad, ``start_spread=0.2`` around its centre; ``reset(options={"start":
  (x, y)})`` places it anywhere free). The episode terminates when the agent
  enters the north-east crossroad ``[9, 10] x [9, 10]`` (the goal).

Dynamics (deterministic): the action ``a`` in ``[-1, 1]^2`` moves the agent by
``STEP * a`` (``STEP = 0.5``). A move whose segment enters a rock or leaves the
map is blocked: the agent stays where it is.

Reward: every step costs ``TIME_COST = 0.01`` plus the distance moved times an
altitude cost ``c(y) = 0.1 + 0.3 (y / 10)^2`` at the arrival point; entering the
goal pays ``GOAL_REWARD = 1``. Every monotone (north/east) path travels 9 units
north and 9 east, so the north moves cost the same on every path, but an east
move costs more the further north it is made: going east early is cheap and
the six corridor paths have six different returns (``EENN`` best, ``NNEE``
worst), which is what gives the returns a variance to reduce.

Importing this module registers ``"torchrl_attention/RocksWorld-v0"``
(:data:`ROCKS_WORLD_ID`) with gymnasium (200-step time limit), so ``gymnasium.make`` and
TorchRL's ``GymEnv`` can build it by id.

Examples:
    >>> env = RocksWorldEnv()
    >>> obs, info = env.reset(seed=0)
    >>> bool(in_crossroad(obs) == (0, 0))
    True
    >>> obs, reward, terminated, truncated, info = env.step(np.array([0.0, -1.0], np.float32))
    >>> info["blocked"]  # south of the start is the map's edge
    True
    >>> gym.make(ROCKS_WORLD_ID).reset(seed=0)[0].shape  # by its registered id
    (2,)
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = [
    "ROCKS_WORLD_ID",
    "CORRIDOR_CENTERS",
    "CORRIDOR_HALF_WIDTH",
    "GOAL_REWARD",
    "ROCKS",
    "SIZE",
    "STEP",
    "TIME_COST",
    "RocksWorldEnv",
    "altitude_cost",
    "crossroad_policy",
    "crossroad_rollout",
    "discounted_return",
    "in_crossroad",
    "in_goal",
    "in_rock",
    "moves_string",
    "path_string",
    "segment_blocked",
]

SIZE = 10.0
CORRIDOR_CENTERS = (0.5, 5.0, 9.5)
CORRIDOR_HALF_WIDTH = 0.5
ROCKS = (  # (x_low, x_high, y_low, y_high), open boxes
    (1.0, 4.5, 1.0, 4.5),
    (5.5, 9.0, 1.0, 4.5),
    (1.0, 4.5, 5.5, 9.0),
    (5.5, 9.0, 5.5, 9.0),
)
STEP = 0.5
TIME_COST = 0.01
GOAL_REWARD = 1.0
START_CENTER = (0.5, 0.5)
GOAL_CROSSROAD = (2, 2)


def altitude_cost(y: float) -> float:
    """Cost per unit of distance moved, at height ``y``: ``0.1 + 0.3 (y / 10)^2``.

    Examples:
        >>> round(altitude_cost(0.0), 3), round(altitude_cost(10.0), 3)
        (0.1, 0.4)
    """
    return 0.1 + 0.3 * (y / SIZE) ** 2


def _band(v: float) -> int | None:
    """Index of the corridor band (0, 1, 2) that contains coordinate ``v``, else None."""
    for i, c in enumerate(CORRIDOR_CENTERS):
        if abs(v - c) <= CORRIDOR_HALF_WIDTH:
            return i
    return None


def in_crossroad(state) -> tuple[int, int] | None:
    """The crossroad ``(column, row)`` that contains ``state = (x, y)``, else None.

    Examples:
        >>> in_crossroad((5.2, 0.4)), in_crossroad((2.0, 0.5))
        ((1, 0), None)
    """
    a, b = _band(float(state[0])), _band(float(state[1]))
    if a is None or b is None:
        return None
    return a, b


def in_rock(state) -> bool:
    """Whether ``state = (x, y)`` lies strictly inside a rock.

    Examples:
        >>> in_rock((2.0, 2.0)), in_rock((4.5, 2.0)), in_rock((0.5, 2.0))
        (True, False, False)
    """
    x, y = float(state[0]), float(state[1])
    return any(x0 < x < x1 and y0 < y < y1 for x0, x1, y0, y1 in ROCKS)


def in_goal(state) -> bool:
    """Whether ``state`` is in the goal, the north-east crossroad ``[9, 10]^2``.

    Examples:
        >>> in_goal((9.5, 9.2)), in_goal((9.5, 8.9))
        (True, False)
    """
    return in_crossroad(state) == GOAL_CROSSROAD


def segment_blocked(p, q) -> bool:
    """Whether the move from ``p`` to ``q`` leaves the map or passes through a rock.

    Slab test of the open segment against each open rock box.

    Examples:
        >>> segment_blocked((0.5, 0.9), (0.5, 1.4)), segment_blocked((0.9, 0.9), (1.3, 1.3))
        (False, True)
    """
    px, py, qx, qy = float(p[0]), float(p[1]), float(q[0]), float(q[1])
    if not (0.0 <= qx <= SIZE and 0.0 <= qy <= SIZE):
        return True
    d = (qx - px, qy - py)
    for box in ROCKS:
        t_in, t_out = 0.0, 1.0
        hit = True
        for o, dv, lo, hi in ((px, d[0], box[0], box[1]), (py, d[1], box[2], box[3])):
            if dv == 0.0:
                if not lo < o < hi:
                    hit = False
                    break
                continue
            t1, t2 = (lo - o) / dv, (hi - o) / dv
            t_in, t_out = max(t_in, min(t1, t2)), min(t_out, max(t1, t2))
        if hit and t_in < t_out:
            return True
    return False


class RocksWorldEnv(gym.Env):
    """The thesis's 2D rocks world (see the module docstring for geometry and reward).

    Observation: ``(x, y)``, float32 in ``[0, 10]^2``. Action: float32 in
    ``[-1, 1]^2``, a displacement of ``STEP * action``. Registered as
    ``"torchrl_attention/RocksWorld-v0"`` (200-step time limit) on
    ``import torchrl_attention.analysis.rocks``.

    Keyword Args:
        start_spread (float): half-width of the square, centred on the
            south-west crossroad, the start is drawn from. Must be in
            ``[0, 0.25)`` so that the crossroad policy can read its lane.
            Default 0.2.

    Examples:
        >>> env = RocksWorldEnv(start_spread=0.0)
        >>> env.reset(seed=1)[0].tolist()
        [0.5, 0.5]
        >>> obs, r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        >>> obs.tolist(), round(r, 4), term
        ([1.0, 0.5], -0.0604, False)
    """

    metadata = {"render_modes": []}

    def __init__(self, *, start_spread: float = 0.2):
        if not 0.0 <= start_spread < 0.25:
            raise ValueError(f"start_spread must be in [0, 0.25), got {start_spread}")
        self.start_spread = float(start_spread)
        self.observation_space = spaces.Box(0.0, SIZE, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._pos = np.array(START_CENTER, dtype=np.float64)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        start = None if options is None else options.get("start")
        if start is None:
            offset = self.np_random.uniform(-self.start_spread, self.start_spread, size=2)
            self._pos = np.asarray(START_CENTER, dtype=np.float64) + offset
        else:
            start = np.asarray(start, dtype=np.float64).reshape(-1)
            if start.shape != (2,) or not np.all(np.isfinite(start)):
                raise ValueError(f"options['start'] must be a finite (x, y), got {start}")
            if in_rock(start) or not np.all((start >= 0) & (start <= SIZE)) or in_goal(start):
                raise ValueError(f"options['start'] must be a free, non-goal state, got {start}")
            self._pos = start.copy()
        return self._pos.astype(np.float32), {}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        target = self._pos + STEP * a
        blocked = bool(segment_blocked(self._pos, target))
        new = self._pos if blocked else target
        moved = float(np.linalg.norm(new - self._pos))
        self._pos = new
        terminated = in_goal(new)
        reward = -TIME_COST - moved * altitude_cost(float(new[1]))
        if terminated:
            reward += GOAL_REWARD
        return self._pos.astype(np.float32), float(reward), bool(terminated), False, {"blocked": blocked}


_EAST = np.array([1.0, 0.0], dtype=np.float32)
_NORTH = np.array([0.0, 1.0], dtype=np.float32)


def crossroad_policy(observation, generator: np.random.Generator) -> np.ndarray:
    """The thesis's crossroad policy: at a crossroad north or east with even odds, else keep going.

    A memoryless stochastic function of ``(x, y)``. The agent moves in whole
    steps along its *lane*, the lines through its start parallel to the
    corridors: as corridor spacing (4.5) is a multiple of ``STEP`` (0.5) it
    then visits, in each crossroad it passes, exactly one lattice point within
    0.25 of the crossroad centre in both coordinates, the **decision point**.
    There it turns north or keeps east with probability 1/2 each (only east in
    the top row, only north in the right column). Elsewhere it keeps its
    direction: east in a horizontal corridor, north in a vertical one, and, in
    a crossroad, east when on its horizontal lane (within 0.25 of the centre
    line) and north otherwise. It never walks into a rock or off the map.

    Args:
        observation: the state ``(x, y)``.
        generator (np.random.Generator): the only source of randomness.

    Returns:
        np.ndarray: the action, ``(1, 0)`` (east) or ``(0, 1)`` (north), float32.

    Examples:
        >>> rng = np.random.default_rng(0)
        >>> crossroad_policy((2.0, 0.5), rng).tolist()  # a horizontal corridor
        [1.0, 0.0]
        >>> sorted({tuple(crossroad_policy((0.5, 0.5), rng).tolist()) for _ in range(50)})
        [(0.0, 1.0), (1.0, 0.0)]
    """
    x, y = float(observation[0]), float(observation[1])
    cross = in_crossroad((x, y))
    if cross is None:
        return _EAST.copy() if _band(y) is not None else _NORTH.copy()
    a, b = cross
    if b == 2:  # top row: north is the map's edge
        return _EAST.copy()
    if a == 2:  # right column
        return _NORTH.copy()
    dx, dy = x - CORRIDOR_CENTERS[a], y - CORRIDOR_CENTERS[b]
    if abs(dx) < 0.25 and abs(dy) < 0.25:
        return _NORTH.copy() if generator.random() < 0.5 else _EAST.copy()
    return _EAST.copy() if abs(dy) < 0.25 else _NORTH.copy()


def crossroad_rollout(env: RocksWorldEnv, generator: np.random.Generator, *, start=None,
                      first_action=None, max_steps: int = 200) -> dict[str, np.ndarray]:
    """Run the crossroad policy for one episode and return its transitions.

    Args:
        env (RocksWorldEnv): the world (an unwrapped instance; reset here).
        generator (np.random.Generator): seeds the start (when ``start`` is None)
            and every crossroad decision.

    Keyword Args:
        start: a free state to start from; None draws the start from the env.
        first_action: an action to take first instead of the policy's.
        max_steps (int): the episode is truncated after this many steps.

    Returns:
        dict of float64 numpy arrays: ``observation [T, 2]``, ``action [T, 2]``,
        ``reward [T]``, ``next_observation [T, 2]``, ``terminated [T]`` and
        ``truncated [T]`` (bool).

    Examples:
        >>> traj = crossroad_rollout(RocksWorldEnv(), np.random.default_rng(0))
        >>> bool(traj["terminated"][-1]), len(traj["reward"]) > 30
        (True, True)
    """
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    seed = int(generator.integers(2**31 - 1))
    obs, _ = env.reset(seed=seed, options=None if start is None else {"start": start})
    out = {k: [] for k in ("observation", "action", "reward", "next_observation", "terminated", "truncated")}
    for t in range(max_steps):
        action = crossroad_policy(obs, generator) if (t > 0 or first_action is None) else (
            np.asarray(first_action, dtype=np.float32))
        next_obs, reward, terminated, _, _ = env.step(action)
        truncated = (not terminated) and t == max_steps - 1
        for k, v in (("observation", obs), ("action", action), ("reward", reward),
                     ("next_observation", next_obs), ("terminated", terminated), ("truncated", truncated)):
            out[k].append(v)
        obs = next_obs
        if terminated:
            break
    res = {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}
    res["terminated"] = res["terminated"].astype(bool)
    res["truncated"] = res["truncated"].astype(bool)
    return res


def path_string(states) -> str:
    """The corridor path of a sequence of states: the moves between the crossroads it enters.

    ``"E"`` for a crossroad one column east of the previous one, ``"N"`` one
    row north, ``"?"`` for any other jump; returning to a crossroad already on
    the path cuts the path back to it.

    Examples:
        >>> path_string([(0.5, 0.5), (3.0, 0.5), (5.0, 0.5), (5.0, 3.0), (5.0, 5.0)])
        'EN'
    """
    visited: list[tuple[int, int]] = []
    for s in states:
        c = in_crossroad(s)
        if c is None or (visited and visited[-1] == c):
            continue
        if c in visited:
            del visited[visited.index(c) + 1:]
            continue
        visited.append(c)
    return moves_string(visited)


def moves_string(crossroads) -> str:
    """Moves between consecutive crossroads ``(column, row)``: "E", "N" or "?".

    Examples:
        >>> moves_string([(0, 0), (1, 0), (1, 1), (2, 2)])
        'EN?'
    """
    moves = []
    for (a0, b0), (a1, b1) in zip(crossroads[:-1], crossroads[1:]):
        moves.append("E" if (a1 - a0, b1 - b0) == (1, 0) else "N" if (a1 - a0, b1 - b0) == (0, 1) else "?")
    return "".join(moves)


def discounted_return(reward, gamma: float) -> float:
    """``sum_t gamma^t reward_t``.

    Examples:
        >>> discounted_return([1.0, 1.0], 0.5)
        1.5
    """
    return float(sum(r * gamma**t for t, r in enumerate(reward)))


#: The gymnasium id of :class:`RocksWorldEnv`, registered on import.
ROCKS_WORLD_ID = "torchrl_attention/RocksWorld-v0"

if ROCKS_WORLD_ID not in gym.registry:
    gym.register(id=ROCKS_WORLD_ID, entry_point="torchrl_attention.analysis.rocks:RocksWorldEnv",
                 max_episode_steps=200)
