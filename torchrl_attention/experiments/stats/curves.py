"""A learning curve's numbers: a run's final return and AUC, several runs on one frame grid, mean and
standard error over runs, min-max normalisation, the frames a curve takes to reach a level.

Small pure numpy functions over arrays (:mod:`torchrl_attention.experiments.stats`). Missing values
are ``NaN``: the per-run functions (:func:`final_return`, :func:`auc`) skip rows whose value is
``NaN``, and :func:`mean_se` ignores ``NaN`` entries.
"""

from __future__ import annotations

import numpy as np

__all__ = ["align_curves", "auc", "final_return", "frames_to_reach", "mean_se", "normalise_min_max"]


def _as_1d(x, name: str, *, allow_nan: bool = True) -> np.ndarray:
    """``x`` as a 1-D float64 array, or ``ValueError`` naming ``name``."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if not allow_nan and np.isnan(arr).any():
        raise ValueError(f"{name} must not contain NaN")
    return arr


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


def frames_to_reach(frames, values, target: float) -> float:
    """The frames at which a learning curve first reaches ``target``: the ``frames`` of the first row
    whose value is at least ``target``, unsmoothed and not interpolated (a row is an iteration).

    Rows whose value is ``NaN`` are skipped. ``NaN`` if no row reaches ``target`` or ``target`` is
    ``NaN``.

    Args:
        frames (array_like): 1-D, frames collected so far at each row, increasing.
        values (array_like): 1-D, the metric at each row (``NaN``: absent).
        target (float): the level to reach.

    Returns:
        float: the frames, or ``NaN``.

    Examples:
        >>> frames_to_reach([100, 200, 300, 400], [0.0, 5.0, 4.0, 9.0], 4.5)
        200.0
        >>> frames_to_reach([100, 200, 300, 400], [0.0, float("nan"), 4.0, 9.0], 9.0)
        400.0
        >>> frames_to_reach([100, 200], [0.0, 1.0], 2.0)
        nan
    """
    f = _as_1d(frames, "frames", allow_nan=False)
    v = _as_1d(values, "values")
    if f.shape != v.shape:
        raise ValueError(f"frames and values must have the same shape, got {f.shape} and {v.shape}")
    reached = np.flatnonzero(v >= target)  # NaN compares False either side
    return float(f[reached[0]]) if reached.size else float("nan")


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
