"""Theorem 1 of the thesis (section 6.2): the bias of the implicit MDP, bounded and measured.

Theorem 1 compares the value ``V`` of a policy in the original MDP with the
value ``V~`` of the implicit MDP in which the transition from ``s_t`` goes to
buffer state ``s_i`` with probability ``w_{t+1, i} = softmax_i(beta *
exp(-d(s_{t+1}, s_i)^2))`` (docs/method.md's ``W'`` with ``beta_ker = 1`` over raw
states). It claims, for every buffer state,

    |V(s_i) - V~(s_i)| <= gamma * L * D * n / ((1 - gamma) * sqrt(2 e beta)).

**Reading of the symbols** (from the proof): ``n`` is the number of states in
the buffer (the Lemma sums one term per buffer state); ``L`` is a Lipschitz
constant of ``V``, used only between buffer states, so the largest
``|V(s_i) - V(s_j)| / d(s_i, s_j)`` over the instance's own states is a valid
(and the tightest) choice; ``D`` must bound every distance ``d(s_{t+1},
s_i)`` between two buffer states: the proof's Jensen step needs ``d_i^2`` in
``[0, D^2]``. The thesis words it as "state norms bounded by D", which only
gives distances up to ``2 D``; here ``radius`` is the largest pairwise
distance (the buffer's diameter), which is what the proof uses. The proof also
needs each next state ``s_{t+1}`` to be a buffer state (so that its own weight
``e^beta`` is in the softmax's denominator): true of the last-but-one steps of
complete trajectories, and the final step is terminal on both sides.

**A flaw in the proof**, found while checking it here: convexity of
``e^{-x} - 1`` gives ``e^{-d^2} - 1 <= -d^2 (1 - e^{-D^2}) / D^2``, but the
next step, ``... < -d^2 / D^2``, runs the wrong way (``1 - e^{-D^2} < 1``).
What does follow is ``w <= exp(-beta (1 - e^{-D^2}) d^2 / D^2)``, so the
Lemma and the Theorem hold with ``beta`` replaced by ``beta (1 - e^{-D^2})``:

    |V - V~| <= gamma * L * D * n / ((1 - gamma) * sqrt(2 e beta (1 - e^{-D^2}))).

For ``D >= 2`` the two differ by less than 1 %, but for states packed closer
than the kernel's width the thesis's formula can fail:
:func:`two_state_instance` is a counterexample, and ``bias_bound(...,
corrected=True)`` is the bound that the proof does establish.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from torchrl_attention.functional import attention_gae

__all__ = [
    "bias_bound",
    "bound_sweep",
    "diameter",
    "exact_values",
    "implicit_values",
    "lipschitz_constant",
    "measure_instance",
    "random_instance",
    "sweep_ratios",
    "sweep_summary",
    "two_state_instance",
]


def bias_bound(gamma: float, lipschitz: float, radius: float, n: int, beta: float, *,
               corrected: bool = False) -> float:
    """Theorem 1's bound on ``max_i |V(s_i) - V~(s_i)|``.

    Args:
        gamma (float): discount in ``[0, 1)``.
        lipschitz (float): ``L``, a Lipschitz constant of ``V`` over the buffer's states (>= 0).
        radius (float): ``D``, a bound on the distance between any two buffer
            states (the proof's use of D; see the module docstring). > 0.
        n (int): number of states in the buffer (>= 1).
        beta (float): the softmax's inverse temperature (> 0).

    Keyword Args:
        corrected (bool): False (default) gives the thesis's formula
            ``gamma L D n / ((1 - gamma) sqrt(2 e beta))``; True the bound the
            proof actually establishes, with ``beta (1 - exp(-D^2))`` in place
            of ``beta``.

    Returns:
        float: the bound.

    Examples:
        >>> round(bias_bound(0.9, 1.0, 1.0, 10, 100.0), 4)
        3.8599
        >>> round(bias_bound(0.9, 1.0, 1.0, 10, 100.0, corrected=True), 4)
        4.8549
    """
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"gamma must be in [0, 1), got {gamma}")
    if not lipschitz >= 0.0:
        raise ValueError(f"lipschitz must be >= 0, got {lipschitz}")
    if not radius > 0.0:
        raise ValueError(f"radius must be > 0, got {radius}")
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if not beta > 0.0:
        raise ValueError(f"beta must be > 0, got {beta}")
    effective = beta * (-math.expm1(-radius * radius)) if corrected else beta
    return gamma * lipschitz * radius * n / ((1.0 - gamma) * math.sqrt(2.0 * math.e * effective))


def random_instance(generator: torch.Generator, *, n_trajectories: int = 3, max_length: int = 8,
                    scale: float = 1.0, dim: int = 2, dtype: torch.dtype = torch.float64) -> dict[str, Tensor]:
    """A random deterministic MDP under a deterministic policy: one trajectory per start.

    Each trajectory starts at ``scale * N(0, I)`` and follows the fixed
    smooth map ``s' = s + scale * 0.5 * tanh(A s / scale + c)`` for a random
    length in ``[2, max_length]``, ending in a terminal step; the reward of a
    step is ``sin(w . s / scale + phi)`` of its state. ``A, c, w, phi`` are
    drawn once per instance. Everything is a function of the state, so ``V``
    is each trajectory's discounted reward-to-go.

    Args:
        generator (torch.Generator): all randomness.

    Keyword Args:
        n_trajectories (int): starts. max_length (int): longest trajectory (>= 2).
        scale (float): the instance's length scale (> 0): states spread over
            about ``scale``, against the kernel's width 1.
        dim (int): state dimension. dtype: float dtype.

    Returns:
        dict: ``state [N, dim]``, ``next_state [N, dim]``, ``reward [N]``,
        ``done [N]``, ``terminated [N]`` (the last step of each trajectory).

    Examples:
        >>> inst = random_instance(torch.Generator().manual_seed(0), n_trajectories=2, max_length=4)
        >>> inst["state"].shape[1], int(inst["terminated"].sum())
        (2, 2)
    """
    if n_trajectories < 1 or max_length < 2 or dim < 1 or not scale > 0:
        raise ValueError(f"need n_trajectories >= 1, max_length >= 2, dim >= 1, scale > 0; got "
                         f"{n_trajectories}, {max_length}, {dim}, {scale}")
    g = generator
    A = torch.randn(dim, dim, generator=g, dtype=dtype)
    c = torch.randn(dim, generator=g, dtype=dtype)
    w = torch.randn(dim, generator=g, dtype=dtype)
    phi = float(torch.rand(1, generator=g, dtype=dtype)) * 2 * math.pi
    states, next_states, rewards, terminal = [], [], [], []
    for _ in range(n_trajectories):
        length = int(torch.randint(2, max_length + 1, (1,), generator=g))
        s = scale * torch.randn(dim, generator=g, dtype=dtype)
        for t in range(length):
            nxt = s + scale * 0.5 * torch.tanh(A @ s / scale + c)
            states.append(s)
            next_states.append(nxt)
            rewards.append(torch.sin(w @ s / scale + phi))
            terminal.append(t == length - 1)
            s = nxt
    terminated = torch.tensor(terminal)
    return {"state": torch.stack(states), "next_state": torch.stack(next_states),
            "reward": torch.stack(rewards), "done": terminated.clone(), "terminated": terminated}


def two_state_instance(distance: float = 0.01, *, dtype: torch.dtype = torch.float64) -> dict[str, Tensor]:
    """The smallest counterexample to the thesis's formula: ``s_a -> s_b -> end``, ``d(s_a, s_b) = distance``.

    Rewards are 1 then 0, so ``V(s_a) = 1``, ``V(s_b) = 0``, ``L = 1 / distance``, ``D = distance``, ``n = 2``.

    Examples:
        >>> inst = two_state_instance()
        >>> exact_values(inst, gamma=0.9).tolist()
        [1.0, 0.0]
    """
    if not distance > 0:
        raise ValueError(f"distance must be > 0, got {distance}")
    state = torch.tensor([[0.0, 0.0], [distance, 0.0]], dtype=dtype)
    next_state = torch.tensor([[distance, 0.0], [2 * distance, 0.0]], dtype=dtype)
    terminated = torch.tensor([False, True])
    return {"state": state, "next_state": next_state, "reward": torch.tensor([1.0, 0.0], dtype=dtype),
            "done": terminated.clone(), "terminated": terminated}


def exact_values(instance: dict[str, Tensor], *, gamma: float) -> Tensor:
    """``V`` of every state: the discounted reward-to-go along its own trajectory.

    Examples:
        >>> inst = {"reward": torch.tensor([1.0, 1.0, 1.0]), "done": torch.tensor([False, True, True])}
        >>> exact_values(inst, gamma=0.5).tolist()
        [1.5, 1.0, 1.0]
    """
    reward, done = instance["reward"], instance["done"].bool()
    out = torch.empty_like(reward)
    acc = 0.0
    for t in range(len(reward) - 1, -1, -1):
        acc = float(reward[t]) + (0.0 if bool(done[t]) else gamma * acc)
        out[t] = acc
    return out


def implicit_values(instance: dict[str, Tensor], *, gamma: float, beta: float) -> Tensor:
    """``V~``: the implicit-MDP value, i.e. the attention return (``attention_gae``, lambda = 1, beta_ker = 1).

    Examples:
        >>> inst = two_state_instance(5.0)  # far apart: the soft transition is hard
        >>> implicit_values(inst, gamma=0.9, beta=100.0).tolist()
        [1.0, 0.0]
    """
    zeros = torch.zeros_like(instance["reward"])
    _, value_target = attention_gae(
        instance["state"], instance["next_state"], instance["reward"], zeros, zeros,
        instance["done"], instance["terminated"], gamma=gamma, lmbda=1.0, beta_ret=beta, beta_ker=1.0,
        solver="dense",
    )
    return value_target


def lipschitz_constant(state: Tensor, value: Tensor) -> float:
    """Largest ``|V_i - V_j| / ||s_i - s_j||`` over pairs of distinct states.

    Examples:
        >>> lipschitz_constant(torch.tensor([[0.0], [2.0], [3.0]]), torch.tensor([0.0, 1.0, 3.0]))
        2.0
    """
    d = torch.cdist(state, state)
    dv = (value[:, None] - value[None, :]).abs()
    ok = d > 0
    if not bool(ok.any()):
        return 0.0
    return float((dv[ok] / d[ok]).max())


def diameter(state: Tensor) -> float:
    """Largest distance between two states.

    Examples:
        >>> diameter(torch.tensor([[0.0, 0.0], [3.0, 4.0], [1.0, 1.0]]))
        5.0
    """
    return float(torch.cdist(state, state).max())


def measure_instance(instance: dict[str, Tensor], *, gamma: float, betas) -> dict:
    """The measured bias ``max_i |V - V~|`` at each beta, beside both bounds, on one instance.

    Returns:
        dict: ``n``, ``lipschitz``, ``radius`` (the diameter) and, per beta (lists
        in the order of ``betas``), ``bias``, ``bound`` (thesis) and
        ``bound_corrected``.

    Examples:
        >>> m = measure_instance(two_state_instance(), gamma=0.9, betas=[1000.0])
        >>> m["bias"][0] > m["bound"][0], m["bias"][0] <= m["bound_corrected"][0]
        (True, True)
    """
    v = exact_values(instance, gamma=gamma)
    lip = lipschitz_constant(instance["state"], v)
    rad = diameter(instance["state"])
    n = int(instance["state"].shape[0])
    out = {"n": n, "lipschitz": lip, "radius": rad, "beta": [float(b) for b in betas],
           "bias": [], "bound": [], "bound_corrected": []}
    for b in betas:
        out["bias"].append(float((v - implicit_values(instance, gamma=gamma, beta=float(b))).abs().max()))
        out["bound"].append(bias_bound(gamma, lip, rad, n, float(b)))
        out["bound_corrected"].append(bias_bound(gamma, lip, rad, n, float(b), corrected=True))
    return out


def bound_sweep(generator: torch.Generator, *, n_instances: int, betas, scale_range=(0.03, 3.0),
                gammas=(0.5, 0.9, 0.99), max_trajectories: int = 4, max_length: int = 8,
                progress=None) -> list[dict]:
    """:func:`measure_instance` over many :func:`random_instance` draws.

    Instance k uses ``gammas[k % len(gammas)]``, a log-uniform ``scale`` in
    ``scale_range`` and 1 to ``max_trajectories`` trajectories.

    Keyword Args:
        progress: optional callable wrapping the instance range (e.g. ``tqdm``).

    Returns:
        list of dicts as from :func:`measure_instance`, each with ``gamma`` and ``scale`` added.

    Examples:
        >>> rows = bound_sweep(torch.Generator().manual_seed(0), n_instances=2, betas=[10.0])
        >>> len(rows), all(r["bias"][0] <= r["bound_corrected"][0] for r in rows)
        (2, True)
    """
    lo, hi = scale_range
    if n_instances < 1 or not 0 < lo <= hi:
        raise ValueError(f"need n_instances >= 1 and 0 < scale_range[0] <= scale_range[1], got "
                         f"{n_instances}, {scale_range}")
    rows = []
    indices = range(n_instances) if progress is None else progress(range(n_instances))
    for k in indices:
        scale = math.exp(float(torch.empty(1, dtype=torch.float64).uniform_(math.log(lo), math.log(hi),
                                                                              generator=generator)))
        n_traj = int(torch.randint(1, max_trajectories + 1, (1,), generator=generator))
        gamma = float(gammas[k % len(gammas)])
        inst = random_instance(generator, n_trajectories=n_traj, max_length=max_length, scale=scale)
        row = measure_instance(inst, gamma=gamma, betas=betas)
        row.update({"gamma": gamma, "scale": scale})
        rows.append(row)
    return rows


def sweep_ratios(rows: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(bias, bias / thesis bound, bias / corrected bound)``, each ``[instances, betas]``, of
    :func:`bound_sweep`'s rows.

    Examples:
        >>> bias, ratio, ratio_c = sweep_ratios([{"bias": [0.5], "bound": [1.0], "bound_corrected": [2.0]}])
        >>> bias.tolist(), ratio.tolist(), ratio_c.tolist()
        ([[0.5]], [[0.5]], [[0.25]])
    """
    bias = np.array([r["bias"] for r in rows])
    return bias, bias / np.array([r["bound"] for r in rows]), bias / np.array([r["bound_corrected"] for r in rows])


def sweep_summary(rows: list[dict], *, betas) -> dict:
    """The numbers ``scripts/bound_check.py`` prints and saves, from :func:`bound_sweep`'s rows.

    Returns:
        dict: ``betas``; per beta, the largest and mean measured bias and the largest ratio to
        each bound (``max_bias``, ``mean_bias``, ``max_ratio_thesis``, ``max_ratio_corrected``);
        how many of the ``pairs`` (instance, beta) exceed each bound (``violations_thesis``,
        ``violations_corrected``), on how many instances and the largest diameter among them;
        ``instances_detail`` (each instance's ``n``, L, D, gamma, scale and largest ratios), and
        ``example_instance``, the instance of median ``L * D``.

    Examples:
        >>> rows = bound_sweep(torch.Generator().manual_seed(0), n_instances=3, betas=[10.0, 1e3])
        >>> summary = sweep_summary(rows, betas=[10.0, 1e3])
        >>> summary["pairs"], summary["violations_corrected"]
        (6, 0)
    """
    bias, ratio, ratio_c = sweep_ratios(rows)
    violated = ratio > 1
    return {
        "betas": list(betas),
        "max_bias": bias.max(0).tolist(), "mean_bias": bias.mean(0).tolist(),
        "max_ratio_thesis": ratio.max(0).tolist(), "max_ratio_corrected": ratio_c.max(0).tolist(),
        "violations_thesis": int(violated.sum()), "violations_corrected": int((ratio_c > 1).sum()),
        "pairs": int(bias.size),
        "instances_violating_thesis": int(violated.any(1).sum()),
        "largest_diameter_violating_thesis": float(max((r["radius"] for r, v in zip(rows, violated) if v.any()),
                                                       default=float("nan"))),
        "instances_detail": [
            {k: r[k] for k in ("n", "lipschitz", "radius", "gamma", "scale")}
            | {"max_ratio_thesis": float(rt.max()), "max_ratio_corrected": float(rc.max())}
            for r, rt, rc in zip(rows, ratio, ratio_c)
        ],
        "example_instance": rows[int(np.argsort([r["lipschitz"] * r["radius"] for r in rows])[len(rows) // 2])],
    }
