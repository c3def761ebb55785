"""Monte Carlo returns against attention returns in the rocks world (thesis 6.1, Fig 6.4).

The protocol, for one transition ``(s_t, a_t, r_t, s_{t+1})`` of the crossroad policy:

* **return** distribution: ``G_t = r_t + gamma * G(s_{t+1})`` over ``n`` fresh
  rollouts of the policy from ``s_{t+1}``;
* **attention-return** distribution, ``n`` times: roll out the policy
  ``n_fresh = 7`` times from the start and once from ``s_t`` (taking ``a_t``
  first, so that trajectory begins with the transition itself), and take the
  attention return (:func:`torchrl_attention.analysis.stitching.attention_returns`,
  i.e. ``attention_gae`` with lambda = 1 over the raw states) of that first
  transition over those 8 trajectories.

The same 8 trajectories serve every ``beta`` of one repetition.
"""

from __future__ import annotations

import numpy as np
from tqdm.auto import tqdm

from torchrl_attention.analysis.rocks import RocksWorldEnv, crossroad_rollout, discounted_return
from torchrl_attention.analysis.stitching import attention_returns, stack_trajectories

__all__ = ["attention_return_samples", "interval_inside", "monte_carlo_returns", "summarize"]


def monte_carlo_returns(transition: dict, *, n: int, gamma: float, generator: np.random.Generator,
                        progress: bool = False) -> np.ndarray:
    """``G_t = r_t + gamma * G(s_{t+1})`` for ``n`` rollouts of the crossroad policy from ``s_{t+1}``.

    Args:
        transition (dict): ``observation``, ``action``, ``reward``,
            ``next_observation`` and ``terminated`` of the transition.

    Keyword Args:
        n (int): number of rollouts. gamma (float): discount.
        generator (np.random.Generator): the rollouts' randomness.
        progress (bool): show a progress bar.

    Returns:
        np.ndarray: ``[n]`` returns.

    Examples:
        >>> tr = {"observation": np.array([0.5, 0.5]), "action": np.array([1.0, 0.0]), "reward": -0.06,
        ...       "next_observation": np.array([1.0, 0.5]), "terminated": False}
        >>> g = monte_carlo_returns(tr, n=20, gamma=0.99, generator=np.random.default_rng(0))
        >>> g.shape, bool(g.std() > 0)
        ((20,), True)
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if bool(transition["terminated"]):
        return np.full(n, float(transition["reward"]))
    env = RocksWorldEnv()
    out = np.empty(n)
    for k in tqdm(range(n), desc="Monte Carlo returns", disable=not progress):
        rollout = crossroad_rollout(env, generator, start=transition["next_observation"])
        out[k] = float(transition["reward"]) + gamma * discounted_return(rollout["reward"], gamma)
    return out


def attention_return_samples(transition: dict, *, n: int, gamma: float, betas, generator: np.random.Generator,
                             n_fresh: int = 7, beta_ker: float = 1.0, progress: bool = False) -> dict[float, np.ndarray]:
    """Attention returns of ``(s_t, a_t)`` over ``n_fresh`` fresh trajectories plus one from ``s_t``, ``n`` times.

    Args:
        transition (dict): as for :func:`monte_carlo_returns`.

    Keyword Args:
        n (int): repetitions. gamma (float): discount.
        betas: the beta_ret values to evaluate (each on the same trajectories).
        generator (np.random.Generator): all randomness.
        n_fresh (int): trajectories from the start per repetition (7 in the thesis).
        beta_ker (float): kernel width. progress (bool): show a progress bar.

    Returns:
        dict: beta -> ``[n]`` attention returns.

    Examples:
        >>> tr = {"observation": np.array([0.5, 0.5]), "action": np.array([1.0, 0.0]), "reward": -0.06,
        ...       "next_observation": np.array([1.0, 0.5]), "terminated": False}
        >>> q = attention_return_samples(tr, n=3, gamma=0.99, betas=[30.0], generator=np.random.default_rng(0))
        >>> q[30.0].shape
        (3,)
    """
    if n < 1 or n_fresh < 0:
        raise ValueError(f"n must be >= 1 and n_fresh >= 0, got n={n}, n_fresh={n_fresh}")
    betas = [float(b) for b in betas]
    env = RocksWorldEnv()
    out = {b: np.empty(n) for b in betas}
    for k in tqdm(range(n), desc="attention returns", disable=not progress):
        trajectories = [crossroad_rollout(env, generator) for _ in range(n_fresh)]
        own = crossroad_rollout(env, generator, start=transition["observation"], first_action=transition["action"])
        batch = stack_trajectories(trajectories + [own])
        first = len(batch["reward"]) - len(own["reward"])
        for b in betas:
            out[b][k] = float(attention_returns(batch, gamma=gamma, beta=b, beta_ker=beta_ker)[first])
    return out


def interval_inside(inner: np.ndarray, outer: np.ndarray) -> bool:
    """Whether ``mean +- std`` of ``inner`` lies inside ``mean +- std`` of ``outer``.

    Examples:
        >>> interval_inside(np.array([0.0, 1.0]), np.array([-1.0, 2.0]))
        True
    """
    lo_i, hi_i = inner.mean() - inner.std(), inner.mean() + inner.std()
    lo_o, hi_o = outer.mean() - outer.std(), outer.mean() + outer.std()
    return bool(lo_o <= lo_i and hi_i <= hi_o)


def summarize(returns: np.ndarray, attention: dict[float, np.ndarray]) -> dict:
    """Means, stds (population), bias (attention mean minus return mean) and interval containment.

    Examples:
        >>> s = summarize(np.array([0.0, 2.0]), {10.0: np.array([1.5, 1.5])})
        >>> s["attention"]["10.0"]["bias"], s["attention"]["10.0"]["std_interval_inside_return"]
        (0.5, True)
    """
    out = {"return": {"mean": float(returns.mean()), "std": float(returns.std()), "n": int(returns.size)},
           "attention": {}}
    for b, q in attention.items():
        out["attention"][str(float(b))] = {
            "mean": float(q.mean()), "std": float(q.std()), "n": int(q.size),
            "bias": float(q.mean() - returns.mean()),
            "std_ratio": float(q.std() / returns.std()) if returns.std() > 0 else float("nan"),
            "std_interval_inside_return": interval_inside(q, returns),
        }
    return out
