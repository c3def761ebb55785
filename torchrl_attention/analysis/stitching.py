"""Soft transitions and attention-return trees over a set of trajectories (thesis 6.1, Fig 6.2-6.3).

The attention returns (docs/method.md#attention-returns: attention-GAE at
lambda = 1) are the values of an implicit MDP whose transition ``i`` moves,
after its real step ``s_i -> s'_i``, to the state of transition ``j`` with
probability ``W'[i, j] = softmax_j(beta * k(s'_i, key_j))``. This module builds
``W'`` exactly as docs/method.md#keys-and-soft-transitions does (keys are the
states of all transitions plus the next states of dangling transitions;
terminated rows are zero) from
:func:`torchrl_attention.functional.rbf_kernel`, and follows the implicit
chain from one transition: which states it reaches (the "tree" of Fig 6.3)
and which corridor paths it takes, with their exact probabilities.

Here the embedding is the raw state, as in the thesis's toy analyses.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from torchrl_attention.analysis.rocks import in_crossroad, moves_string
from torchrl_attention.functional import attention_gae, rbf_kernel

__all__ = [
    "attention_returns",
    "path_distribution",
    "soft_transitions",
    "stack_trajectories",
    "stay_probability",
    "stitching_trees",
    "tree_reach",
]


def stack_trajectories(trajectories) -> dict[str, Tensor]:
    """Concatenate trajectories (dicts as from ``crossroad_rollout``) into flat float64 tensors.

    Args:
        trajectories: a sequence of dicts with ``observation``, ``reward``,
            ``next_observation``, ``terminated`` and ``truncated`` arrays.

    Returns:
        dict of tensors over all N transitions: ``state [N, d]``,
        ``next_state [N, d]``, ``reward [N]``, ``done [N]``, ``terminated [N]``
        (bool), ``trajectory [N]`` (index of the source trajectory) and
        ``step [N]`` (time index within it). The last transition of every
        trajectory is ``done`` (the segment ends there).

    Examples:
        >>> tr = {"observation": np.zeros((2, 2)), "next_observation": np.ones((2, 2)),
        ...       "reward": np.ones(2), "terminated": np.array([False, True]),
        ...       "truncated": np.array([False, False])}
        >>> batch = stack_trajectories([tr, tr])
        >>> batch["done"].tolist(), batch["trajectory"].tolist()
        ([False, True, False, True], [0, 0, 1, 1])
    """
    if len(trajectories) == 0:
        raise ValueError("trajectories must not be empty")
    parts = {k: [] for k in ("state", "next_state", "reward", "done", "terminated", "trajectory", "step")}
    for k, tr in enumerate(trajectories):
        n = len(tr["reward"])
        if n == 0:
            raise ValueError(f"trajectories[{k}] is empty")
        done = np.zeros(n, dtype=bool)
        done[-1] = True
        parts["state"].append(np.asarray(tr["observation"], dtype=np.float64))
        parts["next_state"].append(np.asarray(tr["next_observation"], dtype=np.float64))
        parts["reward"].append(np.asarray(tr["reward"], dtype=np.float64))
        parts["done"].append(done | np.asarray(tr["terminated"], dtype=bool))
        parts["terminated"].append(np.asarray(tr["terminated"], dtype=bool))
        parts["trajectory"].append(np.full(n, k))
        parts["step"].append(np.arange(n))
    return {k: torch.as_tensor(np.concatenate(v)) for k, v in parts.items()}


def soft_transitions(state: Tensor, next_state: Tensor, done: Tensor, terminated: Tensor, *,
                     beta: float, beta_ker: float = 1.0) -> tuple[Tensor, Tensor]:
    """The soft-transition matrix ``W'`` of docs/method.md and its keys.

    Args:
        state (Tensor): ``[N, d]`` states (embeddings) of the transitions.
        next_state (Tensor): ``[N, d]`` their next states.
        done (Tensor): ``[N]`` bool, the segment ends at this transition.
        terminated (Tensor): ``[N]`` bool, a true terminal state.

    Keyword Args:
        beta (float): beta_ret, the softmax temperature (> 0).
        beta_ker (float): the RBF kernel's width (> 0). Default 1.

    Returns:
        (W, keys): ``W [N, N + K]`` with ``W[i, j] = softmax_j(beta * k(s'_i, key_j))``
        and zero rows where ``terminated``; ``keys [N + K, d]`` are the N
        states followed by the K dangling next states (``done`` and not
        ``terminated``, in order).

    Examples:
        >>> s = torch.tensor([[0.0, 0.0], [1.0, 0.0]], dtype=torch.float64)
        >>> W, keys = soft_transitions(s, s + torch.tensor([1.0, 0.0]), torch.tensor([False, True]),
        ...                            torch.tensor([False, True]), beta=1000.0)
        >>> W.round(decimals=9).tolist()
        [[0.0, 1.0], [0.0, 0.0]]
    """
    if beta <= 0 or beta_ker <= 0:
        raise ValueError(f"beta and beta_ker must be > 0, got beta={beta}, beta_ker={beta_ker}")
    if state.ndim != 2 or state.shape != next_state.shape:
        raise ValueError(f"state and next_state must be [N, d] alike, got {tuple(state.shape)}, "
                         f"{tuple(next_state.shape)}")
    done, terminated = done.bool(), terminated.bool()
    dangling = done & ~terminated
    keys = torch.cat([state, next_state[dangling]], dim=0)
    logits = beta * rbf_kernel(next_state, keys, beta_ker=beta_ker)
    W = torch.softmax(logits, dim=-1)  # log-space stable: softmax subtracts the row max
    W = W.masked_fill(terminated[:, None], 0.0)
    return W, keys


def tree_reach(W: Tensor, start: int) -> tuple[Tensor, Tensor]:
    """Where the implicit chain started at transition ``start`` goes.

    The chain is at transition i, takes its real step, then moves to
    transition j with probability ``W[i, j]`` (j < N); mass on dangling keys
    or in terminated rows leaves. With ``G = (I - W_TT)^-1``:

    Returns:
        (visits, reach): ``visits[j] = G[start, j]``, the expected number of
        visits to transition j, and ``reach[j] = G[start, j] / G[j, j]``, the
        probability of ever reaching it (``reach[start] = 1``).

    Examples:
        >>> W = torch.tensor([[0.0, 0.5, 0.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
        >>> tree_reach(W, 0)[1].tolist()
        [1.0, 0.5, 0.5]
    """
    n = W.shape[0]
    if not 0 <= start < n:
        raise ValueError(f"start must index a transition in [0, {n}), got {start}")
    G = torch.linalg.inv(torch.eye(n, dtype=W.dtype) - W[:, :n])
    visits = G[start]
    return visits, visits / torch.diagonal(G)


def stay_probability(W: Tensor, start: int, members: Tensor, terminated: Tensor) -> float:
    """Probability that the chain from ``start`` terminates without leaving ``members``.

    Args:
        W (Tensor): ``[N, N + K]`` soft transitions.
        start (int): the first transition (must be a member).
        members (Tensor): ``[N]`` bool, e.g. the transitions of one trajectory.
        terminated (Tensor): ``[N]`` bool.

    Returns:
        float: the absorption probability at a member's terminal transition,
        moving only between members.

    Examples:
        >>> W = torch.tensor([[0.1, 0.9], [0.0, 0.0]], dtype=torch.float64)
        >>> stay_probability(W, 0, torch.tensor([True, True]), torch.tensor([False, True]))
        1.0
    """
    idx = torch.nonzero(members.bool()).flatten()
    if not bool(members[start]):
        raise ValueError("start must be one of the members")
    sub = W[idx][:, idx]
    e = (idx == start).to(W.dtype)
    occupancy = torch.linalg.solve(torch.eye(len(idx), dtype=W.dtype) - sub.T, e)
    return float(occupancy @ terminated[idx].to(W.dtype))


def _update(label, zone):
    """Path label after entering ``zone``; None (a jump) once two crossroads are not adjacent."""
    if label is None or zone is None or (label and label[-1] == zone):
        return label
    if zone in label:
        return label[: label.index(zone) + 1]
    if label:
        step = (zone[0] - label[-1][0], zone[1] - label[-1][1])
        if step not in ((1, 0), (0, 1)):
            return None
    return label + (zone,)


def path_distribution(W: Tensor, start: int, state: Tensor, next_state: Tensor, terminated: Tensor, *,
                      max_jump: float = 1.0, tol: float = 1e-10, prune: float = 1e-12,
                      max_steps: int = 100_000) -> dict[str, float]:
    """Exact probabilities of the corridor paths the implicit chain from ``start`` takes.

    A path is the sequence of crossroads (of the rocks world) the chain enters,
    written as moves, "E" or "N"; returning to a crossroad already on the path
    cuts the path back to it (so a soft step backwards does not make a new
    path). A *stitch* is a soft step from ``s'_i`` to a nearby ``s_j`` of
    another trajectory. A soft step longer than ``max_jump`` is a *jump*:
    every key keeps a weight of at least ``exp(-beta)`` relative to the
    nearest one (``beta * k`` is bounded by ``beta``), so at low ``beta`` some
    mass teleports across the map. Jumped mass (and mass entering a crossroad
    not adjacent to the last one) is collected under ``"(jump)"``, so every
    path reported is made of corridor pieces some trajectory travelled. The
    distribution is propagated exactly, label by label, until less than
    ``tol`` mass is left.

    Args:
        W (Tensor): ``[N, N + K]`` soft transitions (float64 recommended).
        start (int): the first transition.
        state, next_state (Tensor): ``[N, 2]`` rocks-world states.
        terminated (Tensor): ``[N]`` bool.

    Keyword Args:
        max_jump (float): longest soft step that counts as a stitch (default 1,
            the corridor width).
        tol (float): stop when the mass still moving is below this.
        prune (float): a path label whose moving mass falls below this is
            dropped and its mass reported under ``"(pruned)"``.
        max_steps (int): at most this many soft steps.

    Returns:
        dict: path -> probability, largest first; jumped mass under
        ``"(jump)"``, mass that ends at a dangling key under
        ``"(truncated)"``, pruned mass under ``"(pruned)"`` and mass still
        moving after ``max_steps`` under ``"(unfinished)"``. The values sum
        to one.

    Examples:
        >>> s = torch.tensor([[0.5, 0.5], [3.0, 0.5], [5.0, 0.5]], dtype=torch.float64)
        >>> W = torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
        >>> path_distribution(W, 0, s, torch.cat([s[1:], s[2:] + 2.5]), torch.tensor([False, False, True]))
        {'E': 1.0}
    """
    n = W.shape[0]
    if not 0 <= start < n:
        raise ValueError(f"start must index a transition in [0, {n}), got {start}")
    if max_jump <= 0:
        raise ValueError(f"max_jump must be > 0, got {max_jump}")
    zones = [in_crossroad(s) for s in state.tolist()]
    next_zones = [in_crossroad(s) for s in next_state.tolist()]
    masks = {z: torch.tensor([zz == z for zz in zones], dtype=W.dtype) for z in set(zones)}
    near = torch.cdist(next_state.to(W.dtype), state.to(W.dtype)) <= max_jump
    W_near, W_far, W_D = W[:, :n] * near, W[:, :n] * ~near, W[:, n:]
    term_idx = torch.nonzero(terminated.bool()).flatten().tolist()
    labels = {_update((), zones[start]): torch.zeros(n, dtype=W.dtype)}
    next(iter(labels.values()))[start] = 1.0
    finished: dict[str, float] = {}

    def add(key, mass):
        if mass > 0:
            finished[key] = finished.get(key, 0.0) + mass

    for _ in range(max_steps):
        if sum(float(v.sum()) for v in labels.values()) < tol:
            break
        new: dict[tuple, Tensor] = {}
        for label, v in labels.items():
            for i in term_idx:
                if v[i] > 0:
                    final = _update(label, next_zones[i])
                    add("(jump)" if final is None else moves_string(final), float(v[i]))
            if W_D.shape[1]:
                add("(truncated)", float((v @ W_D).sum()))
            add("(jump)", float((v @ W_far).sum()))
            moved = v @ W_near
            for z, m in masks.items():
                part = moved * m
                if float(part.sum()) > 0:
                    lab = _update(label, z)
                    if lab is None:
                        add("(jump)", float(part.sum()))
                    else:
                        new[lab] = new[lab] + part if lab in new else part
        labels = {}
        for lab, v in new.items():
            mass = float(v.sum())
            if mass < prune:
                add("(pruned)", mass)
            else:
                labels[lab] = v
    left = sum(float(v.sum()) for v in labels.values())
    if left >= tol:
        add("(unfinished)", left)
    return dict(sorted(finished.items(), key=lambda kv: -kv[1]))


def attention_returns(batch: dict[str, Tensor], *, gamma: float, beta: float, beta_ker: float = 1.0) -> Tensor:
    """Attention returns ``Q_hat`` of every transition of ``batch``, by ``attention_gae`` with lambda = 1.

    The embedding is the raw state; every value (and next value) is 0, so
    a dangling key bootstraps with 0 (the Monte Carlo convention).

    Args:
        batch (dict): as from :func:`stack_trajectories`.

    Keyword Args:
        gamma (float): discount. beta (float): beta_ret. beta_ker (float): kernel width.

    Returns:
        Tensor: ``[N]`` attention returns.

    Examples:
        >>> tr = {"observation": np.array([[0.0, 0.0], [5.0, 0.0]]),
        ...       "next_observation": np.array([[5.0, 0.0], [10.0, 0.0]]),
        ...       "reward": np.array([1.0, 1.0]), "terminated": np.array([False, True]),
        ...       "truncated": np.array([False, False])}
        >>> attention_returns(stack_trajectories([tr]), gamma=0.5, beta=1000.0).round(decimals=9).tolist()
        [1.5, 1.0]
    """
    zeros = torch.zeros_like(batch["reward"])
    _, value_target = attention_gae(
        batch["state"], batch["next_state"], batch["reward"], zeros, zeros,
        batch["done"], batch["terminated"], gamma=gamma, lmbda=1.0, beta_ret=beta, beta_ker=beta_ker,
    )
    return value_target


def stitching_trees(trajectories, *, focus: int, betas, gamma: float = 0.99, max_jump: float = 1.0) -> dict:
    """Fig 6.3's analysis: the attention-return tree from the first step of trajectory ``focus``, per beta.

    Args:
        trajectories: rocks-world trajectories (dicts as from ``crossroad_rollout``).

    Keyword Args:
        focus (int): index of the trajectory whose first transition is the root.
        betas: beta_ret values. gamma (float): discount of the attention returns.
        max_jump (float): see :func:`path_distribution`.

    Returns:
        dict: ``data_paths`` (each trajectory's corridor path), ``start`` (the
        root's flat index), ``batch`` (:func:`stack_trajectories`) and
        ``trees``: beta -> ``reach`` and ``visits`` (``[N]``, see
        :func:`tree_reach`), ``stay_probability`` (the chain never leaves the
        focus trajectory), ``occupancy_on_others`` (share of expected visits
        spent on other trajectories), ``paths`` (:func:`path_distribution`),
        ``unseen`` (the corridor paths in ``paths`` that no trajectory took),
        ``unseen_mass`` and ``attention_return`` (of the root) beside
        ``monte_carlo_return`` (the focus trajectory's own discounted return).

    Examples:
        >>> from torchrl_attention.analysis.rocks import RocksWorldEnv, crossroad_rollout
        >>> rng = np.random.default_rng(0)
        >>> trajs = [crossroad_rollout(RocksWorldEnv(), rng)]
        >>> out = stitching_trees(trajs, focus=0, betas=[1000.0])
        >>> round(out["trees"][1000.0]["stay_probability"], 6), out["trees"][1000.0]["unseen"]
        (1.0, {})
    """
    from torchrl_attention.analysis.rocks import discounted_return, path_string

    if not 0 <= focus < len(trajectories):
        raise ValueError(f"focus must index one of the {len(trajectories)} trajectories, got {focus}")
    batch = stack_trajectories(trajectories)
    data_paths = [path_string(list(t["observation"]) + [t["next_observation"][-1]]) for t in trajectories]
    members = batch["trajectory"] == focus
    start = int(torch.nonzero(members)[0])
    trees = {}
    for beta in [float(b) for b in betas]:
        W, _ = soft_transitions(batch["state"], batch["next_state"], batch["done"], batch["terminated"], beta=beta)
        visits, reach = tree_reach(W, start)
        paths = path_distribution(W, start, batch["state"], batch["next_state"], batch["terminated"],
                                  max_jump=max_jump)
        unseen = {k: v for k, v in paths.items() if not k.startswith("(") and k not in data_paths}
        trees[beta] = {
            "reach": reach, "visits": visits,
            "stay_probability": stay_probability(W, start, members, batch["terminated"]),
            "occupancy_on_others": float(visits[~members].sum() / visits.sum()),
            "paths": paths, "unseen": unseen, "unseen_mass": float(sum(unseen.values())),
            "attention_return": float(attention_returns(batch, gamma=gamma, beta=beta)[start]),
            "monte_carlo_return": discounted_return(trajectories[focus]["reward"], gamma),
        }
    return {"data_paths": data_paths, "start": start, "batch": batch, "trees": trees}
