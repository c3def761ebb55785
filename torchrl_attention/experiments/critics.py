"""Which critic predicts better: a run's own critic against its shadow, held out, task by task.

A run trained with ``shadow_critic=true`` logs, every iteration, the held-out explained variance
``1 - Var(y - V) / Var(y)`` of its own critic (``critic/explained_variance``) and of the other kind of
critic trained beside it on the same minibatches and targets (``shadow/explained_variance``), both
taken on the new batch before either is updated on it. ``y`` is the run's value target, or, with
the ``_mc`` suffix, the discounted return of each episode that terminates in the batch: targets neither
critic made, the fair comparison (the value targets bootstrap from the run's own critic, which
favours it). In a ``ppo`` run the MLP is its own critic and the attention critic the shadow; in an
attention run the other way round.

The gap is the attention critic's explained variance minus the MLP's, per iteration, over a window
of frames (the same frames at every update-to-data ratio: by default 20,000 to 60,000, the thesis
protocol's iterations 10 to 30). Per group (reward setting, task, variant), :func:`critic_gaps`
gives both critics' median explained variance, the median gap over the group's iterations pooled,
how many of those iterations the attention critic is ahead, and the mean over seeds of each seed's
median gap with its percentile bootstrap interval over seeds. Variants renamed by
:func:`~torchrl_attention.experiments.groups.by_ratio` (``ppo@500``) keep their kind.

:func:`attention_worse` reads those rows by one rule: where the attention critic predicts worse than
the MLP on targets that do not favour it (the Monte Carlo returns in both kinds of run, or, where no
episode terminates, the attention run's own value targets), by more than a margin.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from torchrl_attention.experiments import stats
from torchrl_attention.experiments.groups import group_by

__all__ = ["DEFAULT_FRAMES", "TARGETS", "attention_worse", "critic_gap", "critic_gaps", "gap_curves",
           "own_critic"]

#: the frames whose iterations are compared (both ends included)
DEFAULT_FRAMES = (20_000, 60_000)
#: the targets the explained variance is taken against: column suffix -> name in the tables
TARGETS = {"_mc": "Monte Carlo returns", "": "value targets"}


def own_critic(variant: str) -> str:
    """``"mlp"`` for a ppo run (``ppo``, ``ppo@500``), ``"attention"`` for an attention variant's.

    Examples:
        >>> own_critic("ppo@500"), own_critic("att_ppo")
        ('mlp', 'attention')
    """
    return "mlp" if variant.partition("@")[0] == "ppo" else "attention"


def _columns(run, suffix: str):
    if suffix not in TARGETS:
        raise ValueError(f"suffix must be one of {sorted(TARGETS)}, got {suffix!r}")
    absent = np.full(np.shape(run.metrics["frames"]), np.nan)
    # metrics.csv has the columns always, empty without a shadow; the Monte Carlo ones are empty too where
    # no episode terminates (a task that ends only by its time limit), so the value targets' column tells
    if not np.isfinite(np.asarray(run.metrics.get("shadow/explained_variance", absent), dtype=float)).any():
        raise ValueError(f"run {run.path} has no values in shadow/explained_variance: "
                         "it was not trained with shadow_critic=true")
    names = (f"critic/explained_variance{suffix}", f"shadow/explained_variance{suffix}")
    own, shadow = (np.asarray(run.metrics.get(n, absent), dtype=float) for n in names)
    return (own, shadow) if own_critic(run.variant) == "attention" else (shadow, own)


def _check_window(frames) -> tuple[float, float]:
    try:
        frames = tuple(frames)
    except TypeError:
        raise ValueError(f"frames must be two numbers (low, high), got {frames!r}") from None
    if len(frames) != 2 or not all(isinstance(f, numbers.Real) and not isinstance(f, bool) and math.isfinite(f)
                                   for f in frames) or frames[0] > frames[1]:
        raise ValueError(f"frames must be two finite numbers (low, high) with low <= high, got {frames!r}")
    return float(frames[0]), float(frames[1])


def critic_gap(run, *, frames=DEFAULT_FRAMES, suffix: str = "_mc") -> dict:
    """One run's two critics over the window: per kept iteration, each one's explained variance and the gap.

    Args:
        run (Run): a run whose metrics.csv has both critics' explained variance.

    Keyword Args:
        frames (tuple): ``(low, high)``, the frames of the kept iterations (both included).
        suffix (str): ``"_mc"`` (the Monte Carlo returns, default) or ``""`` (the value targets).

    Returns:
        dict: ``frames``, ``attention``, ``mlp`` and ``gap`` (attention minus MLP), arrays over the
        iterations in the window where both critics have a value.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> run = Run(Path("r"), "Hopper-v5", "ppo", 0, True, 600, 200, metrics={
        ...     "frames": np.array([200.0, 400.0, 600.0]),
        ...     "critic/explained_variance_mc": np.array([0.5, 0.6, np.nan]),
        ...     "shadow/explained_variance_mc": np.array([0.7, 0.5, 0.9]),
        ...     "shadow/explained_variance": np.array([0.8, 0.8, 0.8])})
        >>> critic_gap(run, frames=(0, 600))["gap"].round(2).tolist()  # attention (the shadow) minus the MLP
        [0.2, -0.1]
    """
    low, high = _check_window(frames)
    attention, mlp = _columns(run, suffix)
    at = np.asarray(run.metrics["frames"], dtype=float)
    keep = (at >= low) & (at <= high) & np.isfinite(attention) & np.isfinite(mlp)
    return {"frames": at[keep], "attention": attention[keep], "mlp": mlp[keep], "gap": (attention - mlp)[keep]}


def _group_key(group):
    """Reward normalisation on first, then by task, the largest frames per iteration first, ppo first."""
    reward_norm, env_name, variant = group
    ratio = variant.partition("@")[2]
    return (not reward_norm, env_name, -int(ratio) if ratio.isdigit() else 0, own_critic(variant) != "mlp", variant)


def _groups(runs) -> dict:
    """Runs by ``(reward_norm, env_name, variant)`` in :func:`_group_key`'s order, seeds sorted within."""
    return group_by(runs, key=lambda run: run.group, sort_groups=_group_key, sort_runs=lambda run: run.seed)


def critic_gaps(runs, *, frames=DEFAULT_FRAMES, suffix: str = "_mc", **resampling) -> list[dict]:
    """:func:`critic_gap` per ``(reward_norm, env_name, variant)`` group.

    Args:
        runs (sequence of Run): runs with a shadow critic.

    Keyword Args:
        frames, suffix: as :func:`critic_gap`'s.
        **resampling: ``num_resamples``, ``confidence``, ``seed`` of the bootstrap over seeds
            (:func:`~torchrl_attention.experiments.stats.bootstrap_interval`).

    Returns:
        rows with keys ``reward_norm, env_name, variant, critic`` (the run's own), ``targets``,
        ``seeds``, ``iterations``, ``mlp``, ``attention`` (each critic's median explained variance over
        the pooled iterations), ``median_gap``, ``attention_ahead`` (iterations with a gap above 0) and
        ``seed_gap, seed_gap_low, seed_gap_high`` (the mean over seeds of each seed's median gap and its
        interval; no interval with one seed).

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> run = Run(Path("r"), "Hopper-v5", "ppo", 0, True, 600, 200, metrics={
        ...     "frames": np.array([200.0, 400.0]), "critic/explained_variance_mc": np.array([0.5, 0.6]),
        ...     "shadow/explained_variance_mc": np.array([0.7, 0.5]), "shadow/explained_variance": np.ones(2)})
        >>> row, = critic_gaps([run], frames=(0, 400))
        >>> row["iterations"], round(row["median_gap"], 2), row["attention_ahead"], row["critic"]
        (2, 0.05, 1, 'mlp')
    """
    rows = []
    groups = _groups(runs)
    for (reward_norm, env_name, variant), group in groups.items():
        per_run = [critic_gap(r, frames=frames, suffix=suffix) for r in group]
        pooled = {k: np.concatenate([g[k] for g in per_run]) for k in ("attention", "mlp", "gap")}
        seed_medians = np.array([np.median(g["gap"]) for g in per_run if g["gap"].size])
        if seed_medians.size > 1:
            point, low, high = stats.bootstrap_interval([seed_medians], lambda a: a.mean(axis=-1), **resampling)
        else:
            point, low, high = (float(seed_medians[0]) if seed_medians.size else math.nan), math.nan, math.nan
        median = (lambda x: float(np.median(x)) if x.size else math.nan)
        rows.append({"reward_norm": reward_norm, "env_name": env_name, "variant": variant,
                     "critic": own_critic(variant), "targets": TARGETS[suffix],
                     "seeds": " ".join(str(r.seed) for r in group), "iterations": int(pooled["gap"].size),
                     "mlp": median(pooled["mlp"]), "attention": median(pooled["attention"]),
                     "median_gap": median(pooled["gap"]), "attention_ahead": int((pooled["gap"] > 0).sum()),
                     "seed_gap": point, "seed_gap_low": low, "seed_gap_high": high})
    return rows


def gap_curves(runs, *, suffix: str = "_mc") -> dict:
    """Each group's gap over the whole run, mean over its seeds, on the group's frame grid.

    Args:
        runs (sequence of Run): runs with a shadow critic.

    Keyword Args:
        suffix (str): as :func:`critic_gap`'s.

    Returns:
        dict: group tuple -> ``(frames, mean_gap, n)``, ``n`` the seeds with a value at each frame.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> runs = [Run(Path(f"r{s}"), "Hopper-v5", "att_ppo", s, True, 400, 200, metrics={
        ...     "frames": np.array([200.0, 400.0]), "critic/explained_variance_mc": np.array([0.5, 0.6]),
        ...     "shadow/explained_variance_mc": np.array([0.5 - s, 0.5]), "shadow/explained_variance": np.ones(2)})
        ...     for s in (0, 1)]
        >>> frames, gap, n = gap_curves(runs)[(True, "Hopper-v5", "att_ppo")]
        >>> frames.tolist(), gap.round(2).tolist(), n.tolist()
        ([200.0, 400.0], [0.5, 0.1], [2, 2])
    """
    curves = {}
    groups = _groups(runs)
    for key, group in groups.items():
        per_run = [_whole_gap(r, suffix) for r in group]
        grid, values = stats.align_curves([f for f, _ in per_run], [g for _, g in per_run])
        with np.errstate(invalid="ignore"):
            n = np.isfinite(values).sum(axis=0)
            mean = np.where(n > 0, np.nansum(values, axis=0) / np.maximum(n, 1), np.nan)
        curves[key] = (grid, mean, n)
    return curves


def _whole_gap(run, suffix: str):
    attention, mlp = _columns(run, suffix)
    return np.asarray(run.metrics["frames"], dtype=float), attention - mlp


def _below(row, margin: float) -> bool:
    """The row's gap has an interval, below 0, and is more than ``margin`` below it."""
    high = row["seed_gap_high"]
    return not math.isnan(high) and high < 0 and row["seed_gap"] < -margin


def attention_worse(rows, *, margin: float = 0.01) -> list[dict]:
    """Where the attention critic predicts worse than the MLP on targets that do not favour it.

    Per reward setting, task and update-to-data ratio (the ``@`` of a variant's name), from
    :func:`critic_gaps`' rows for both targets, one of three bases:

    - **Monte Carlo returns**, where both kinds of run (the MLP's own, e.g. ``ppo``, and an attention
      variant's) have iterations with them: the task counts where the gap is worse in both;
    - **the attention run's value targets**, where no run of either kind has a Monte Carlo return (no
      episode terminates): those targets bootstrap from the attention critic, so they favour it, and the
      task counts where the gap is worse there all the same;
    - **none**, where only one kind of run has Monte Carlo returns: the task cannot count.

    A gap is worse where its interval over seeds lies below 0 and the gap is more than ``margin`` below
    0 (a gap without an interval, one seed, is not).

    Args:
        rows (sequence of dict): :func:`critic_gaps` rows, both targets.

    Keyword Args:
        margin (float): how far below 0 a gap must be, >= 0 (explained variance: 0.01 is 1% of the
            targets' variance).

    Returns:
        One dict per (reward setting, task, ratio): ``reward_norm``, ``env_name``, ``ratio`` (``""``
        without one), ``basis`` (``"Monte Carlo returns"``, ``"value targets of the attention run"`` or
        ``"none"``), ``gaps`` (the gaps read, ``{variant: seed_gap}``) and ``worse`` (bool).

    Examples:
        >>> def row(variant, targets, gap, high, iterations=4):
        ...     return {"reward_norm": True, "env_name": "A-v5", "variant": variant, "targets": targets,
        ...             "iterations": iterations, "seed_gap": gap, "seed_gap_low": gap - 0.01, "seed_gap_high": high}
        >>> mc, vt = "Monte Carlo returns", "value targets"
        >>> rows = [row("ppo@500", mc, -0.05, -0.02), row("att_ppo@500", mc, -0.03, -0.01),
        ...         row("ppo@500", vt, -0.2, -0.1), row("att_ppo@500", vt, 0.1, 0.2)]
        >>> (found,) = attention_worse(rows)
        >>> found["ratio"], found["basis"], found["worse"]
        ('500', 'Monte Carlo returns', True)
        >>> attention_worse(rows, margin=0.04)[0]["worse"]  # the attention run's gap is 0.03
        False
    """
    if not margin >= 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    by_key = {}
    for r in rows:
        variant, _, ratio = r["variant"].partition("@")
        key = (r["reward_norm"], r["env_name"], ratio)
        by_key.setdefault(key, {})[(own_critic(r["variant"]), r["targets"])] = r
    found = []
    for (reward_norm, env_name, ratio), sides in by_key.items():
        mc = [sides.get((kind, TARGETS["_mc"])) for kind in ("mlp", "attention")]
        with_mc = [r for r in mc if r is not None and r["iterations"]]
        att_vt = sides.get(("attention", TARGETS[""]))
        if len(with_mc) == 2:
            basis, read = TARGETS["_mc"], with_mc
        elif not with_mc and att_vt is not None:
            basis, read = "value targets of the attention run", [att_vt]
        else:
            basis, read = "none", []
        found.append({"reward_norm": reward_norm, "env_name": env_name, "ratio": ratio, "basis": basis,
                      "gaps": {r["variant"]: r["seed_gap"] for r in read},
                      "worse": bool(read) and all(_below(r, margin) for r in read)})
    return found
