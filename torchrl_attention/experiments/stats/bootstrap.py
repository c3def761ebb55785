"""Bootstrap intervals of aggregates over groups of scores, and the aggregates: rliable's method.

Small pure numpy functions over arrays (:mod:`torchrl_attention.experiments.stats`).
:func:`bootstrap_interval` is the one resampling routine: each group of scores resampled with
replacement, independently of the others, an aggregate of the groups per resample, the percentile
interval of those aggregates. Its aggregates here: :func:`mean_difference` (two groups compared) and
:func:`pooled_iqm` (the interquartile mean of the groups pooled: with the tasks as the groups, rliable's
stratified bootstrap of the IQM). :func:`bootstrap_diff_ci` and :func:`stratified_bootstrap_iqm_ci` are
those two calls by the names the results' READMEs give them.
"""

from __future__ import annotations

import numpy as np

from torchrl_attention.experiments.stats.curves import _as_1d

__all__ = ["bootstrap_interval", "check_resampling", "iqm", "mean_difference", "pooled_iqm"]


def check_resampling(num_resamples: int, confidence: float) -> None:
    """Raise ``ValueError`` unless ``num_resamples`` is a positive integer and ``confidence`` lies in (0, 1).

    Args:
        num_resamples (int): number of bootstrap resamples.
        confidence (float): coverage of an interval.

    Returns:
        None.

    Examples:
        >>> check_resampling(10_000, 0.95)
        >>> check_resampling(10_000, 1.0)
        Traceback (most recent call last):
        ...
        ValueError: confidence must lie in (0, 1), got 1.0
    """
    if int(num_resamples) != num_resamples or num_resamples < 1:
        raise ValueError(f"num_resamples must be a positive integer, got {num_resamples}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")


def _percentile_interval(samples: np.ndarray, confidence: float) -> tuple[float, float]:
    """The percentile bootstrap interval of ``samples`` at level ``confidence``."""
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(samples, [tail, 100.0 - tail])
    return float(low), float(high)


def mean_difference(a, b):
    """``mean(a) - mean(b)`` over the last axis: the aggregate of two groups that
    :func:`bootstrap_interval` compares by default.

    Args:
        a (np.ndarray): scores of the first group, shape ``[..., n_a]``.
        b (np.ndarray): scores of the second group, shape ``[..., n_b]``.

    Returns:
        np.ndarray or np.float64: the difference of the means, the last axis removed.

    Examples:
        >>> print(mean_difference(np.array([1.0, 3.0]), np.array([0.5])))
        1.5
        >>> mean_difference(np.array([[1.0, 3.0], [0.0, 0.0]]), np.array([[1.0], [2.0]])).tolist()
        [1.0, -2.0]
    """
    return a.mean(axis=-1) - b.mean(axis=-1)


def pooled_iqm(*groups):
    """Interquartile mean of the groups' scores pooled, over the last axis: the aggregate of
    :func:`iqm` and of a stratified bootstrap of it (the groups: the tasks, each resampled within itself).

    Sort the ``n`` pooled values, drop ``int(0.25 * n)`` from each end, average the rest.

    Args:
        *groups (np.ndarray): scores, shapes ``[..., n_i]`` (the same leading shape).

    Returns:
        np.ndarray or np.float64: the IQM of the ``n = sum(n_i)`` values, the last axis removed.

    Examples:
        >>> print(pooled_iqm(np.array([0.0, 1.0]), np.array([5.0, 5.0, 5.0])))  # the middle three of five
        3.6666666666666665
        >>> pooled_iqm(np.array([[4.0, 1.0], [0.0, 0.0]]), np.array([[3.0, 2.0], [1.0, 1.0]])).tolist()
        [2.5, 0.5]
    """
    pooled = np.sort(np.concatenate(groups, axis=-1), axis=-1)
    n = pooled.shape[-1]
    cut = int(0.25 * n)
    return pooled[..., cut : n - cut].mean(axis=-1)


def iqm(scores) -> float:
    """Interquartile mean of all ``scores`` pooled: the mean of the middle 50%.

    Exactly rliable's ``aggregate_iqm``, i.e. ``scipy.stats.trim_mean(scores,
    0.25, axis=None)``: :func:`pooled_iqm` of the values.

    Args:
        scores (array_like): scores of any shape (pooled), no ``NaN``.

    Returns:
        float: the interquartile mean.

    Examples:
        >>> iqm([4.0, 1.0, 3.0, 2.0])  # drops 1 and 4
        2.5
        >>> iqm([1.0, 2.0, 3.0, 4.0, 100.0])  # int(1.25) = 1 from each end
        3.0
    """
    x = np.asarray(scores, dtype=np.float64).reshape(-1)
    if x.size == 0:
        raise ValueError("scores must not be empty")
    if np.isnan(x).any():
        raise ValueError("scores must not contain NaN")
    return float(pooled_iqm(x))


def bootstrap_interval(
    arrays,
    func=mean_difference,
    *,
    num_resamples: int = 10_000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """An aggregate of one or more groups' scores with a percentile bootstrap interval.

    Each resample draws, for each array in turn, as many values as it holds with replacement,
    independently of the others (the arrays are the per-seed scores of different groups), and
    applies ``func``; the interval is the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2``
    percentiles of those aggregates. Draws come from ``numpy.random.default_rng(seed)``, array by
    array, so the result is reproducible.

    Args:
        arrays (sequence of array_like): 1-D non-empty score arrays, no ``NaN``.
        func (callable): the aggregate, ``func(*arrays)``; it reduces the last axis (it is called on
            the 1-D arrays for the point estimate and on ``[num_resamples, n]`` resamples).

    Keyword Args:
        num_resamples (int): number of bootstrap resamples.
        confidence (float): coverage of the interval, in (0, 1).
        seed (int): seed of the numpy Generator.

    Returns:
        (point, low, high): the aggregate of the arrays and the interval bounds, floats.

    Examples:
        >>> print(bootstrap_interval([[3.0, 3.0], [1.0, 1.0, 1.0]]))
        (2.0, 2.0, 2.0)
        >>> print(bootstrap_interval([[1.0, 5.0]], lambda a: a.max(axis=-1), num_resamples=100))
        (5.0, 1.0, 5.0)
    """
    names = "ab" if len(arrays) == 2 else [f"arrays[{i}]" for i in range(len(arrays))]
    arrays = [_as_1d(x, name, allow_nan=False) for x, name in zip(arrays, names)]
    for x, name in zip(arrays, names):
        if x.size == 0:
            raise ValueError(f"{name} must not be empty")
    check_resampling(num_resamples, confidence)
    rng = np.random.default_rng(seed)
    resampled = [x[rng.integers(0, x.size, size=(num_resamples, x.size))] for x in arrays]
    low, high = _percentile_interval(func(*resampled), confidence)
    return float(func(*arrays)), low, high


def bootstrap_diff_ci(a, b, **resampling) -> tuple[float, float, float]:
    """``bootstrap_interval((a, b), mean_difference, **resampling)``: the difference of two groups'
    means, ``mean(a) - mean(b)``, with its percentile bootstrap interval (each group resampled on its own).

    Args:
        a, b (array_like): 1-D scores of the two groups, non-empty, no ``NaN``.
        **resampling: ``num_resamples``, ``confidence``, ``seed``, as :func:`bootstrap_interval`'s.

    Returns:
        (diff, low, high): the observed difference and the interval bounds.

    Examples:
        >>> print(bootstrap_diff_ci([3.0, 3.0], [1.0, 1.0, 1.0]))
        (2.0, 2.0, 2.0)
        >>> diff, low, high = bootstrap_diff_ci([1.0, 2.0, 3.0], [0.0, 0.0], seed=1)
        >>> print(diff, 1.0 <= low <= diff <= high <= 3.0)
        2.0 True
    """
    return bootstrap_interval((a, b), mean_difference, **resampling)


def stratified_bootstrap_iqm_ci(scores_per_task, **resampling) -> tuple[float, float, float]:
    """``bootstrap_interval(scores_per_task, pooled_iqm, **resampling)``: the IQM of pooled scores with a
    stratified percentile bootstrap interval.

    rliable's method: each resample draws, independently for every task, as many runs as that task has,
    with replacement, from that task's runs only; the IQM of the pooled resampled scores is one bootstrap
    sample; the interval is the percentile interval of those samples. Tasks may hold different numbers
    of runs (rliable requires equal numbers); the pooled IQM then weights a task by its number of runs.

    Args:
        scores_per_task (sequence of array_like): one 1-D array of (normalised) run scores per task,
            each non-empty, no ``NaN``.
        **resampling: ``num_resamples``, ``confidence``, ``seed``, as :func:`bootstrap_interval`'s.

    Returns:
        (iqm, low, high): the IQM of all scores and the interval bounds.

    Examples:
        >>> # every resample pools {0, 0} with {1, 1}: the interval is a point
        >>> print(stratified_bootstrap_iqm_ci([[0.0, 0.0], [1.0, 1.0]]))
        (0.5, 0.5, 0.5)
    """
    tasks = [_as_1d(s, f"scores_per_task[{i}]", allow_nan=False) for i, s in enumerate(scores_per_task)]
    if not tasks:
        raise ValueError("scores_per_task must hold at least one task")
    for i, s in enumerate(tasks):
        if s.size == 0:
            raise ValueError(f"scores_per_task[{i}] must not be empty")
    return bootstrap_interval(tasks, pooled_iqm, **resampling)
