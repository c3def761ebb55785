"""Statistics over run results: small pure numpy functions over arrays.

In the manner of rliable's ``library.py``: every function takes arrays (and
keyword-only settings), returns numbers or arrays, holds no state and never
modifies its inputs. Missing values are ``NaN``: the per-run functions
(:func:`final_return`, :func:`auc`) skip rows whose value is ``NaN``, and
:func:`mean_se` ignores ``NaN`` entries.

The interquartile mean and its stratified bootstrap confidence interval follow
rliable (Agarwal et al., 2021, "Deep RL at the Edge of the Statistical
Precipice") but are written here rather than imported: rliable 1.2.0 fails to
import with the current ``arch`` and pandas 3 (it needs ``arch==7.2.0`` and
``pandas<3``, and a bare ``import rliable`` succeeds even when it is broken),
and we chose these few lines over pinning ``arch`` and pandas for everyone.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "align_curves",
    "auc",
    "bootstrap_diff_ci",
    "bootstrap_interval",
    "check_resampling",
    "final_return",
    "iqm",
    "mean_difference",
    "mean_se",
    "normalise_min_max",
    "stratified_bootstrap_iqm_ci",
]


def _as_1d(x, name: str, *, allow_nan: bool = True) -> np.ndarray:
    """``x`` as a 1-D float64 array, or ``ValueError`` naming ``name``."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if not allow_nan and np.isnan(arr).any():
        raise ValueError(f"{name} must not contain NaN")
    return arr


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


def mean_se(x, *, axis: int | None = None):
    """Mean and standard error of the mean, ignoring ``NaN`` entries.

    The standard error is ``std(x, ddof=1) / sqrt(n)`` with ``n`` the number of
    non-``NaN`` entries; it is ``NaN`` when ``n < 2`` (and the mean is ``NaN``
    when ``n == 0``). No warning is raised for those cases.

    Args:
        x (array_like): values; ``NaN`` marks a missing one.

    Keyword Args:
        axis (int, optional): axis to reduce; ``None`` (default) reduces all.

    Returns:
        (mean, se, n): floats when ``axis`` is ``None``, else arrays with
        ``axis`` removed; ``n`` counts the non-``NaN`` entries.

    Examples:
        >>> m, se, n = mean_se([1.0, 2.0, 3.0])
        >>> print(m, round(se, 6), n)
        2.0 0.57735 3
        >>> m, se, n = mean_se([[1.0, 4.0], [3.0, float("nan")]], axis=0)
        >>> print(m.tolist(), se.tolist(), n.tolist())
        [2.0, 4.0] [1.0, nan] [2, 1]
    """
    arr = np.asarray(x, dtype=np.float64)
    if axis is None:
        arr = arr.reshape(-1)
        axis = 0
    valid = ~np.isnan(arr)
    n = valid.sum(axis=axis)
    filled = np.where(valid, arr, 0.0)
    safe_n = np.maximum(n, 1)
    mean = filled.sum(axis=axis) / safe_n
    dev = np.where(valid, arr - np.expand_dims(mean, axis), 0.0)
    var = (dev**2).sum(axis=axis) / np.maximum(n - 1, 1)
    se = np.sqrt(var) / np.sqrt(safe_n)
    mean = np.where(n > 0, mean, np.nan)
    se = np.where(n > 1, se, np.nan)
    if np.ndim(mean) == 0:
        return float(mean), float(se), int(n)
    return mean, se, n


def final_return(frames, values, *, fraction: float = 0.1) -> float:
    """Final score of one run: the mean over the last ``fraction`` of its frames.

    The window is the rows whose ``frames`` exceed ``(1 - fraction)`` times the
    run's last ``frames`` value (with 50 evenly spaced rows and
    ``fraction=0.1``, the last 5 rows). Rows whose value is ``NaN`` are
    skipped; if no row of the window has a value, the last row that has one is
    used. ``NaN`` if no row has a value.

    Args:
        frames (array_like): 1-D, frames collected so far at each row, increasing.
        values (array_like): 1-D, the metric at each row (``NaN``: absent).

    Keyword Args:
        fraction (float): share of the frames that forms the window, in (0, 1].

    Returns:
        float: the final score.

    Examples:
        >>> frames = [100, 200, 300, 400, 500, 600, 700, 800, 900, 1000]
        >>> final_return(frames, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9])
        9.0
        >>> final_return(frames, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], fraction=0.2)
        8.5
        >>> final_return(frames, [0, 1, 2, 3, 4, 5, 6, 7, 8, float("nan")])
        8.0
    """
    f = _as_1d(frames, "frames", allow_nan=False)
    v = _as_1d(values, "values")
    if f.shape != v.shape:
        raise ValueError(f"frames and values must have the same shape, got {f.shape} and {v.shape}")
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must lie in (0, 1], got {fraction}")
    if f.size == 0:
        raise ValueError("frames must not be empty")
    has_value = ~np.isnan(v)
    if not has_value.any():
        return float("nan")
    window = has_value & (f > f[-1] * (1.0 - fraction))
    if not window.any():
        return float(v[has_value][-1])
    return float(v[window].mean())


def auc(frames, values) -> float:
    """Area under a learning curve per frame: the mean of the metric over training.

    The trapezoid integral of ``values`` over ``frames`` divided by the frame
    span, over the rows that have a value (``NaN`` rows skipped, i.e. linearly
    bridged). A single valued row gives its value; none gives ``NaN``.

    Args:
        frames (array_like): 1-D, increasing.
        values (array_like): 1-D, same shape (``NaN``: absent).

    Returns:
        float: the normalised area, in the units of ``values``.

    Examples:
        >>> auc([0, 10, 20], [0.0, 1.0, 1.0])
        0.75
        >>> auc([0, 10, 20], [0.0, float("nan"), 2.0])
        1.0
    """
    f = _as_1d(frames, "frames", allow_nan=False)
    v = _as_1d(values, "values")
    if f.shape != v.shape:
        raise ValueError(f"frames and values must have the same shape, got {f.shape} and {v.shape}")
    keep = ~np.isnan(v)
    f, v = f[keep], v[keep]
    if f.size == 0:
        return float("nan")
    if f.size == 1:
        return float(v[0])
    if np.any(np.diff(f) <= 0):
        raise ValueError("frames must be strictly increasing")
    area = np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(f))
    return float(area / (f[-1] - f[0]))


def mean_difference(a, b):
    """``mean(a) - mean(b)`` over the last axis: the aggregate of two groups that
    :func:`bootstrap_diff_ci` and :func:`bootstrap_interval` compare by default.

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


def bootstrap_diff_ci(
    a,
    b,
    *,
    num_resamples: int = 10_000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """Difference of means ``mean(a) - mean(b)`` with a percentile bootstrap interval.

    :func:`bootstrap_interval` of ``(a, b)`` with :func:`mean_difference`: each resample draws
    ``len(a)`` values of ``a`` and, independently, ``len(b)`` values of ``b`` with replacement (a
    and b are the per-seed scores of two groups), and takes the difference of their means.

    Args:
        a (array_like): 1-D scores of the first group, no ``NaN``.
        b (array_like): 1-D scores of the second group, no ``NaN``.

    Keyword Args:
        num_resamples (int): number of bootstrap resamples.
        confidence (float): coverage of the interval, in (0, 1).
        seed (int): seed of the numpy Generator.

    Returns:
        (diff, low, high): the observed difference and the interval bounds.

    Examples:
        >>> diff, low, high = bootstrap_diff_ci([3.0, 3.0], [1.0, 1.0, 1.0])
        >>> print(diff, low, high)
        2.0 2.0 2.0
        >>> diff, low, high = bootstrap_diff_ci([1.0, 2.0, 3.0], [0.0, 0.0], seed=1)
        >>> print(diff, 1.0 <= low <= diff <= high <= 3.0)
        2.0 True
    """
    return bootstrap_interval((a, b), mean_difference, num_resamples=num_resamples, confidence=confidence, seed=seed)


def iqm(scores) -> float:
    """Interquartile mean of all ``scores`` pooled: the mean of the middle 50%.

    Exactly rliable's ``aggregate_iqm``, i.e. ``scipy.stats.trim_mean(scores,
    0.25, axis=None)``: sort the ``n`` pooled values, drop ``int(0.25 * n)``
    from each end, average the rest.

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
    x = np.sort(np.asarray(scores, dtype=np.float64).reshape(-1))
    if x.size == 0:
        raise ValueError("scores must not be empty")
    if np.isnan(x).any():
        raise ValueError("scores must not contain NaN")
    cut = int(0.25 * x.size)
    return float(x[cut : x.size - cut].mean())


def stratified_bootstrap_iqm_ci(
    scores_per_task,
    *,
    num_resamples: int = 10_000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """IQM of pooled scores with a stratified percentile bootstrap interval.

    rliable's method: each resample draws, independently for every task, as
    many runs as that task has, with replacement, from that task's runs only;
    the IQM of the pooled resampled scores is one bootstrap sample; the
    interval is the percentile interval of those samples. Tasks may hold
    different numbers of runs (rliable requires equal numbers); the pooled
    IQM then weights a task by its number of runs.

    Args:
        scores_per_task (sequence of array_like): one 1-D array of (normalised)
            run scores per task, each non-empty, no ``NaN``.

    Keyword Args:
        num_resamples (int): number of bootstrap resamples.
        confidence (float): coverage of the interval, in (0, 1).
        seed (int): seed of the numpy Generator.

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
    check_resampling(num_resamples, confidence)
    rng = np.random.default_rng(seed)
    resampled = np.concatenate(
        [s[rng.integers(0, s.size, size=(num_resamples, s.size))] for s in tasks], axis=1
    )
    resampled.sort(axis=1)
    cut = int(0.25 * resampled.shape[1])
    samples = resampled[:, cut : resampled.shape[1] - cut].mean(axis=1)
    low, high = _percentile_interval(samples, confidence)
    return iqm(np.concatenate(tasks)), low, high


def normalise_min_max(scores, *, low: float, high: float) -> np.ndarray:
    """Min-max normalisation ``(scores - low) / (high - low)``.

    Args:
        scores (array_like): scores of any shape.

    Keyword Args:
        low (float): score mapped to 0 (e.g. the minimum over all runs of a task).
        high (float): score mapped to 1; must exceed ``low``.

    Returns:
        np.ndarray: the normalised scores, float64.

    Examples:
        >>> normalise_min_max([10.0, 15.0, 20.0], low=10.0, high=20.0).tolist()
        [0.0, 0.5, 1.0]
    """
    if not np.isfinite(low) or not np.isfinite(high) or not high > low:
        raise ValueError(f"high must exceed low (both finite), got low={low}, high={high}")
    return (np.asarray(scores, dtype=np.float64) - low) / (high - low)


def align_curves(frames_list, values_list):
    """Put several runs' learning curves on one frame grid.

    The grid is the sorted union of the frames at which any run has a value.
    Each run is linearly interpolated between its own valued rows onto the
    grid and is ``NaN`` outside its own valued range (no extrapolation). When
    all runs share their frames and have a value on every row, this is the
    runs' own values, unchanged.

    Args:
        frames_list (sequence of array_like): per run, 1-D increasing frames.
        values_list (sequence of array_like): per run, 1-D values (``NaN``: absent).

    Returns:
        (grid, curves): ``grid`` of shape ``[G]`` and ``curves`` of shape
        ``[num_runs, G]``.

    Examples:
        >>> grid, curves = align_curves([[1, 2, 3], [1, 3]], [[0.0, 1.0, 2.0], [4.0, 6.0]])
        >>> print(grid.tolist(), curves.tolist())
        [1.0, 2.0, 3.0] [[0.0, 1.0, 2.0], [4.0, 5.0, 6.0]]
    """
    if len(frames_list) != len(values_list):
        raise ValueError("frames_list and values_list must have the same length")
    if len(frames_list) == 0:
        raise ValueError("frames_list must hold at least one run")
    runs = []
    for i, (f, v) in enumerate(zip(frames_list, values_list)):
        f = _as_1d(f, f"frames_list[{i}]", allow_nan=False)
        v = _as_1d(v, f"values_list[{i}]")
        if f.shape != v.shape:
            raise ValueError(f"frames_list[{i}] and values_list[{i}] must have the same shape")
        keep = ~np.isnan(v)
        f, v = f[keep], v[keep]
        if np.any(np.diff(f) <= 0):
            raise ValueError(f"frames_list[{i}] must be strictly increasing")
        runs.append((f, v))
    grid = np.unique(np.concatenate([f for f, _ in runs]))
    curves = np.full((len(runs), grid.size), np.nan)
    for i, (f, v) in enumerate(runs):
        if f.size == 0:
            continue
        inside = (grid >= f[0]) & (grid <= f[-1])
        curves[i, inside] = np.interp(grid[inside], f, v)
    return grid, curves
