"""Scoring runs and comparing groups of runs: the one way every table does it, in rliable's shape.

- A run's scores (:func:`run_scores`): the final return and the AUC of one metrics.csv column
  (:func:`~torchrl_attention.experiments.stats.final_return`, :func:`~torchrl_attention.experiments.stats.auc`).
- A group's scores: an array with one row per run (seed) and the columns :data:`SCORES`
  (:func:`score_runs` gives a dict of them, one per group), summarised as mean and standard error
  over its runs (:func:`summarise`).
- Comparing groups (:func:`get_interval_estimates`): as rliable's ``get_interval_estimates``, a dict
  of score arrays in (each entry the groups one aggregate compares, e.g. ``(variant, baseline)``),
  an aggregate function (by default the difference of the means), point estimates and percentile
  bootstrap intervals out, each entry with its own ``numpy.random.default_rng(seed)``.

**The one-seed rule**, here and nowhere else: an entry where a group holds fewer than two scores
(or a score that is not finite) gets its point estimate and no interval (``NaN``, ``NaN``), which
:func:`verdict` reads as ``"no interval"``: resampling one value shows none of a group's spread. A
stratified bootstrap (an aggregate over tasks, its groups the tasks) resamples within each task and
keeps a task with one run (``min_scores=1``).
"""

from __future__ import annotations

import math

import numpy as np

from torchrl_attention.experiments import stats

__all__ = ["SCORES", "get_interval_estimates", "mean_of", "run_mean", "run_scores", "score_runs", "summarise",
           "verdict"]

#: The scores of a run, in the order of :func:`run_scores` (the columns of a score array), and their names.
SCORES = {"final": "final return", "auc": "AUC"}


def run_scores(run, *, metric: str, fraction: float = 0.1) -> tuple[float, float]:
    """``(final return, AUC)`` of one run's ``metric`` over its ``frames``.

    Args:
        run (Run): a run with a ``frames`` and a ``metric`` column.

    Keyword Args:
        metric (str): metrics.csv column.
        fraction (float): share of the frames that forms the final window.

    Returns:
        (final, auc): floats.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> run = Run(Path("r"), "Hopper-v5", "ppo", 0, True, 40, 10, metrics={
        ...     "frames": np.array([10.0, 20.0, 30.0, 40.0]), "m": np.array([0.0, 1.0, 2.0, 3.0])})
        >>> run_scores(run, metric="m", fraction=0.25)
        (3.0, 1.5)
    """
    frames, values = run.metrics["frames"], run.metrics[metric]
    return stats.final_return(frames, values, fraction=fraction), stats.auc(frames, values)


def score_runs(groups: dict, *, metric: str, fraction: float = 0.1) -> dict:
    """The score array of each group of runs: a dict of score arrays, as rliable takes.

    Args:
        groups (dict): key -> sequence of Run (the runs of a group; their order is kept).

    Keyword Args:
        metric (str): metrics.csv column scored.
        fraction (float): share of the frames that forms the final window.

    Returns:
        dict: key -> float64 array of shape ``[n_runs, 2]``, the columns :data:`SCORES` (final, AUC).

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> run = Run(Path("r"), "Hopper-v5", "ppo", 0, True, 20, 10, metrics={
        ...     "frames": np.array([10.0, 20.0]), "m": np.array([1.0, 3.0])})
        >>> score_runs({"ppo": [run, run]}, metric="m")["ppo"].tolist()
        [[3.0, 2.0], [3.0, 2.0]]
    """
    return {key: np.array([run_scores(r, metric=metric, fraction=fraction) for r in runs], dtype=np.float64)
            .reshape(-1, len(SCORES)) for key, runs in groups.items()}


def summarise(scores) -> dict:
    """Mean and standard error over runs of a group's scores (``NaN`` means for no run, ``NaN`` SEs below two).

    Args:
        scores (array_like): shape ``[n_runs, 2]``, the columns :data:`SCORES` (final, AUC).

    Returns:
        dict: ``n_seeds``, ``final_mean``, ``final_se``, ``auc_mean``, ``auc_se`` (floats).

    Examples:
        >>> summarise([[1.0, 10.0], [3.0, 12.0]])
        {'n_seeds': 2, 'final_mean': 2.0, 'final_se': 1.0, 'auc_mean': 11.0, 'auc_se': 1.0}
        >>> summarise([])["auc_mean"]
        nan
    """
    scores = np.asarray(scores, dtype=np.float64).reshape(-1, len(SCORES))
    final_mean, final_se, _ = stats.mean_se(scores[:, 0])
    auc_mean, auc_se, _ = stats.mean_se(scores[:, 1])
    return {"n_seeds": len(scores), "final_mean": final_mean, "final_se": final_se, "auc_mean": auc_mean,
            "auc_se": auc_se}


def mean_of(x):
    """The mean over the last axis: the aggregate of one group (its mean, or the mean of paired differences).

    Args:
        x (np.ndarray): scores, shape ``[..., n]``.

    Returns:
        np.ndarray or np.float64: the means, the last axis removed.

    Examples:
        >>> print(mean_of(np.array([1.0, 2.0, 6.0])))
        3.0
    """
    return x.mean(axis=-1)


def get_interval_estimates(score_dict: dict, func=stats.mean_difference, *, num_resamples: int = 10_000,
                           confidence: float = 0.95, seed: int = 0, min_scores: int = 2) -> tuple[dict, dict]:
    """Point estimates and percentile bootstrap intervals of ``func`` over each entry's groups.

    Each entry is bootstrapped on its own (:func:`~torchrl_attention.experiments.stats.bootstrap_interval`:
    each group resampled independently, from ``numpy.random.default_rng(seed)``), so an entry's
    interval does not depend on the others. The one-seed rule (this module's docstring): an entry
    where a group holds fewer than two scores, or a score that is not finite, gets ``func`` of its
    groups as the point estimate and ``(NaN, NaN)`` as its interval.

    A stratified bootstrap is an entry whose groups are the strata of one sample (the tasks of an
    aggregate over tasks, each task's runs resampled within it, as rliable does:
    :func:`~torchrl_attention.experiments.stats.pooled_iqm` as ``func``); it passes ``min_scores=1``,
    since a task with one run only adds that run's score to every resample.

    Args:
        score_dict (dict): key -> tuple of 1-D score arrays (the groups ``func`` compares, e.g.
            ``(variant's, baseline's)``; a one-group tuple for a mean or paired differences; a
            stratified aggregate's strata).
        func (callable): the aggregate, ``func(*groups)``, reducing the last axis (default:
            :func:`~torchrl_attention.experiments.stats.mean_difference`, the first group's mean
            minus the second's; :func:`mean_of` for one group).

    Keyword Args:
        num_resamples (int): number of bootstrap resamples.
        confidence (float): coverage of the intervals, in (0, 1).
        seed (int): seed of every entry's Generator.
        min_scores (int): the fewest scores a group holds for its entry to get an interval: 2, the
            one-seed rule; 1 for a stratified bootstrap.

    Returns:
        (point_estimates, interval_estimates): dicts with the keys of ``score_dict``, of floats and
        of ``(low, high)`` pairs of floats.

    Examples:
        >>> points, intervals = get_interval_estimates({"same": ([3.0, 3.0], [1.0, 1.0]), "one seed": ([3.0], [1.0, 2.0])})
        >>> points
        {'same': 2.0, 'one seed': 1.5}
        >>> intervals
        {'same': (2.0, 2.0), 'one seed': (nan, nan)}
        >>> points, intervals = get_interval_estimates({"iqm": ([0.0, 0.0, 0.0], [1.0])}, stats.pooled_iqm,
        ...                                            min_scores=1)
        >>> points, intervals  # a stratified IQM over two tasks, one with a single run: each resample pools 0, 0, 0, 1
        ({'iqm': 0.0}, {'iqm': (0.0, 0.0)})
        >>> get_interval_estimates({"d": ([1.0, 3.0],)}, mean_of, num_resamples=0)
        Traceback (most recent call last):
        ...
        ValueError: num_resamples must be a positive integer, got 0
    """
    stats.check_resampling(num_resamples, confidence)
    if isinstance(min_scores, bool) or not isinstance(min_scores, int) or min_scores < 1:
        raise ValueError(f"min_scores must be a positive integer, got {min_scores!r}")
    points, intervals = {}, {}
    for key, groups in score_dict.items():
        groups = tuple(np.asarray(g, dtype=np.float64) for g in groups)
        if any(g.size < min_scores or not np.isfinite(g).all() for g in groups):  # the one-seed rule
            points[key], intervals[key] = float(func(*groups)), (math.nan, math.nan)
            continue
        point, low, high = stats.bootstrap_interval(groups, func, num_resamples=num_resamples,
                                                    confidence=confidence, seed=seed)
        points[key], intervals[key] = point, (low, high)
    return points, intervals


def verdict(ci_low: float, ci_high: float) -> str:
    """What an interval of ``variant - baseline`` (of the AUC: data efficiency) says.

    Args:
        ci_low, ci_high: the bootstrap interval's bounds (``NaN``: no interval).

    Returns:
        ``"helps"`` (the interval lies above 0), ``"hurts"`` (below 0), ``"cannot be told apart"``
        (it holds 0) or ``"no interval"``.

    Examples:
        >>> verdict(120.0, 480.0), verdict(-300.0, -10.0), verdict(-50.0, 90.0), verdict(float("nan"), float("nan"))
        ('helps', 'hurts', 'cannot be told apart', 'no interval')
    """
    if math.isnan(ci_low) or math.isnan(ci_high):
        return "no interval"
    if ci_low > 0:
        return "helps"
    if ci_high < 0:
        return "hurts"
    return "cannot be told apart"


def run_mean(run, column: str) -> float:
    """The mean of one run's ``column`` over its iterations (those where it is logged), NaN if none.

    Args:
        run (Run): a run.
        column (str): a metrics.csv column.

    Returns:
        float: the mean over the finite values.

    Examples:
        >>> from pathlib import Path
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> run = Run(Path("r"), "Hopper-v5", "ppo", 0, True, 600, 200,
        ...           metrics={"train/entropy": np.array([1.0, np.nan, 2.0])})
        >>> run_mean(run, "train/entropy")
        1.5
    """
    values = run.metrics.get(column)
    if values is None:
        return math.nan
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else math.nan
