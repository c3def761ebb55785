"""A map of runs over a grid of two temperatures: AUC per ``beta_ret`` x ``beta_critic`` cell, of one task.

Runs (from :mod:`torchrl_attention.experiments.run_folders`) of one task, variant and reward_norm
(arguments; :data:`TEMPERATURES` holds those of the ``experiment=temperatures`` preset, the
defaults) are put in the cells of a grid by their two temperatures, read from their
``.hydra/config.yaml`` (:func:`read_temperatures`): ``ret_temperature.beta`` (beta_ret) and
``critic_temperature.beta`` (beta_critic) where a run has those groups, the top-level keys
``beta_ret`` and ``beta_critic`` in runs made before; the runs of a cell are its seeds. The expected grid
is the axes passed in (default: the preset's, :data:`BETA_RET` x :data:`BETA_CRITIC` x
:data:`SEEDS`, 45 runs). The Markdown and the labels of the map are
:mod:`torchrl_attention.experiments.render`'s (:func:`~torchrl_attention.experiments.render.grid_markdown`).

Definitions (the numbers are :mod:`torchrl_attention.experiments.scores`', as in
:mod:`torchrl_attention.experiments.tables`):

- a run is used only when it is ``complete`` (every row of ``metrics.csv`` and ``final_eval.json``)
  and has a value of the metric; every expected (cell, seed) pair without such a run is reported
  as missing, with what its folder holds if it has one (partial, failed, ...);
- AUC of a run: the trapezoid integral of the metric over frames divided by the frame span;
  final return: the mean over the last ``fraction`` of its frames;
- per cell: mean and standard error (ddof=1) over its seeds (the SE is ``NaN`` below two seeds);
- baseline (:func:`baseline_scores`): the same over the complete ``ppo`` runs of the task with the
  same reward_norm, one per seed;
- per cell against the baseline (:func:`cell_differences`): the difference of the mean AUCs with a
  percentile bootstrap interval (the cell's seeds and the baseline's resampled independently; none
  where either has fewer than two seeds: the one-seed rule of
  :func:`~torchrl_attention.experiments.scores.get_interval_estimates`) and the verdict it gives
  (helps, hurts, cannot be told apart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torchrl_attention.experiments import groups, run_folders
from torchrl_attention.experiments.formats import axis
from torchrl_attention.experiments.scores import get_interval_estimates, run_scores, score_runs, summarise, verdict

__all__ = ["BETA_CRITIC", "BETA_RET", "SEEDS", "TEMPERATURES", "TemperatureGrid", "baseline_scores",
           "cell_differences", "read_temperatures", "summarise_grid", "temperature_grid"]

#: ``experiment=temperatures``'s axes (``torchrl_attention/conf/experiment/temperatures.yaml``).
BETA_RET = (10.0, 30.0, 100.0, 300.0, 1000.0)
BETA_CRITIC = (3.0, 10.0, 30.0)
SEEDS = (0, 1, 2)
#: ``experiment=temperatures``'s runs: its task, the variant it maps and its reward setting (the defaults
#: of :func:`temperature_grid`, of :func:`baseline_scores` but for the baseline's variant, and of
#: ``plot_temperatures``' options).
TEMPERATURES = {"env_name": "InvertedDoublePendulum-v5", "variant": "att_ppo", "reward_norm": True}


def _check_axis(name: str, values, *, kind) -> tuple:
    """``values`` as a tuple of positive numbers (``kind=float``) or ints >= 0 (``kind=int``)."""
    try:
        values = tuple(values)
    except TypeError:
        raise ValueError(f"{name} must be a sequence, got {values!r}") from None
    if not values:
        raise ValueError(f"{name} must not be empty")
    for v in values:
        if kind is int and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0):
            raise ValueError(f"{name} must hold ints >= 0, got {v!r}")
        if kind is float and (isinstance(v, bool) or not isinstance(v, (int, float, np.number))
                              or not math.isfinite(v) or v <= 0):
            raise ValueError(f"{name} must hold positive numbers, got {v!r}")
    values = tuple(kind(v) for v in values)
    if len(set(values)) != len(values):
        raise ValueError(f"{name} must not repeat a value, got {list(values)}")
    return values


def summarise_grid(scores: dict, *, beta_ret=BETA_RET, beta_critic=BETA_CRITIC, seeds=SEEDS) -> tuple[list, list]:
    """Mean and standard error over seeds of each cell's scores, and the (cell, seed) pairs without one.

    Args:
        scores (dict): ``(beta_ret, beta_critic, seed) -> (final, auc)``, one entry per used run;
            every key must lie in the grid.

    Keyword Args:
        beta_ret (sequence of float): the grid's columns, in order (positive, no repeats).
        beta_critic (sequence of float): the grid's rows, in order.
        seeds (sequence of int): the seeds every cell should have.

    Returns:
        (rows, missing): one dict per cell, row by row (``beta_critic`` outer, ``beta_ret`` inner),
        with keys ``beta_ret, beta_critic, n_seeds, seeds, auc_mean, auc_se, final_mean, final_se,
        missing_seeds`` (means ``NaN`` for an empty cell, SEs ``NaN`` below two seeds); and the
        ``(beta_ret, beta_critic, seed)`` triples that have no score, in the same order.

    Raises:
        ValueError: an axis empty, repeating a value, or holding a non-positive beta or a
            negative seed (naming it); a key of ``scores`` outside the grid.

    Examples:
        >>> rows, missing = summarise_grid({(10, 3, 0): (5.0, 1.0), (10, 3, 1): (7.0, 3.0),
        ...                                 (30, 3, 0): (2.0, 4.0)}, beta_ret=(10, 30), beta_critic=(3,),
        ...                                 seeds=(0, 1))
        >>> [(r["beta_ret"], r["n_seeds"], r["auc_mean"], r["auc_se"]) for r in rows]
        [(10.0, 2, 2.0, 1.0), (30.0, 1, 4.0, nan)]
        >>> missing
        [(30.0, 3.0, 1)]
        >>> summarise_grid({}, beta_ret=(10, -1))
        Traceback (most recent call last):
        ...
        ValueError: beta_ret must hold positive numbers, got -1
    """
    beta_ret = _check_axis("beta_ret", beta_ret, kind=float)
    beta_critic = _check_axis("beta_critic", beta_critic, kind=float)
    seeds = _check_axis("seeds", seeds, kind=int)
    found = {}
    for key in scores:
        if len(key) != 3:
            raise ValueError(f"scores: {key!r} is not a (beta_ret, beta_critic, seed) of the grid")
        found[float(key[0]), float(key[1]), int(key[2])] = key
    pairs, extra = groups.expected_against_found(
        ((r, c, s) for c in beta_critic for r in beta_ret for s in seeds), found)
    if extra:
        raise ValueError(f"scores: {found[extra[0]]!r} is not a (beta_ret, beta_critic, seed) of the grid")
    rows, missing = [], [key for key, original in pairs if original is None]
    for i, (c, r) in enumerate((c, r) for c in beta_critic for r in beta_ret):
        cell = pairs[i * len(seeds):(i + 1) * len(seeds)]
        present = [key[2] for key, original in cell if original is not None]
        absent = [key[2] for key, original in cell if original is None]
        summary = summarise([scores[original] for _, original in cell if original is not None])
        rows.append({"beta_ret": r, "beta_critic": c, "n_seeds": len(present),
                     "seeds": " ".join(map(str, present)), "auc_mean": summary["auc_mean"],
                     "auc_se": summary["auc_se"], "final_mean": summary["final_mean"],
                     "final_se": summary["final_se"], "missing_seeds": " ".join(map(str, absent))})
    return rows, missing


def read_temperatures(run_dir) -> tuple:
    """A run's ``(beta_ret, beta_critic)`` from its ``.hydra/config.yaml``: the fixed temperatures' beta
    (``ret_temperature.beta``, ``critic_temperature.beta``), or, in a run made when they were top-level keys,
    ``beta_ret`` and ``beta_critic``.

    Args:
        run_dir (path-like): the run directory.

    Returns:
        (beta_ret, beta_critic): floats, ``None`` for a key that is absent, unreadable or not a number.

    Examples:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp()); (d / ".hydra").mkdir()
        >>> _ = (d / ".hydra" / "config.yaml").write_text("beta_ret: 300.0\\nbeta_critic: 3\\n")
        >>> read_temperatures(d)
        (300.0, 3.0)
        >>> _ = (d / ".hydra" / "config.yaml").write_text("beta_ret: 300.0\\n")
        >>> read_temperatures(d)
        (300.0, None)
        >>> _ = (d / ".hydra" / "config.yaml").write_text(
        ...     "ret_temperature: {beta: 30.0}\\ncritic_temperature: {effective_keys: 64}\\n")
        >>> read_temperatures(d)  # a calibrated critic temperature has no beta
        (30.0, None)
    """
    from omegaconf import OmegaConf  # installed with hydra-core

    try:
        cfg = OmegaConf.load(Path(run_dir) / ".hydra" / "config.yaml")
    except Exception:  # any YAML or OmegaConf error: the run cannot be placed, not the analysis fails
        return None, None
    out = []
    for key, old in (("ret_temperature.beta", "beta_ret"), ("critic_temperature.beta", "beta_critic")):
        try:  # today's key where the run has its group, else the top-level key of the runs made before
            value = OmegaConf.select(cfg, key if key.split(".")[0] in cfg else old, default=None)
        except Exception:
            value = None
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        out.append(float(value) if ok else None)
    return tuple(out)


@dataclass(frozen=True)
class TemperatureGrid:
    """The temperature map of a set of runs (:func:`temperature_grid`).

    Attributes:
        rows: per cell, :func:`summarise_grid`'s rows.
        scores: per used run, ``(beta_ret, beta_critic, seed) -> (final, auc)``.
        missing: the expected ``(beta_ret, beta_critic, seed)`` triples without a used run.
        notes: one line per missing pair (and what its folder holds) and per run left out.
        complete: the number of used runs (complete, in the grid).
        expected: the number of runs of the whole grid.
        beta_ret, beta_critic, seeds: the grid's axes.
        env_name, variant, reward_norm: the runs the grid is of.

    Examples:
        >>> grid = temperature_grid([], beta_ret=(10, 30), beta_critic=(3,), seeds=(0,))
        >>> grid.matrix("n_seeds").tolist(), grid.expected
        ([[0.0, 0.0]], 2)
    """

    rows: list
    scores: dict
    missing: list
    notes: list
    complete: int
    expected: int
    beta_ret: tuple
    beta_critic: tuple
    seeds: tuple
    env_name: str
    variant: str
    reward_norm: bool

    def matrix(self, key: str = "auc_mean") -> np.ndarray:
        """One column of :attr:`rows` as an array of shape ``(len(beta_critic), len(beta_ret))``.

        Args:
            key (str): the column (``auc_mean``, ``auc_se``, ``n_seeds``, ...).

        Returns:
            np.ndarray: float64, rows beta_critic, columns beta_ret.
        """
        return np.array([row[key] for row in self.rows], dtype=np.float64).reshape(
            len(self.beta_critic), len(self.beta_ret))


def _usable(run, metric: str) -> bool:
    values = run.metrics.get(metric)
    return run.status == run_folders.COMPLETE and values is not None and not np.isnan(values).all()


def _why_not(run, metric: str) -> str:
    if run.status == run_folders.COMPLETE:
        return f"no value of {metric}"
    return f"{run.status}: {'; '.join(run.problems)}" if run.problems else run.status


def _check_metric(metric, fraction) -> None:
    if not isinstance(metric, str) or not metric:
        raise ValueError(f"metric must be a non-empty metrics.csv column name, got {metric!r}")
    if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must lie in (0, 1], got {fraction!r}")


def temperature_grid(runs, *, metric: str = "train/episode_return", fraction: float = 0.1,
                     beta_ret=BETA_RET, beta_critic=BETA_CRITIC, seeds=SEEDS,
                     env_name: str = TEMPERATURES["env_name"], variant: str = TEMPERATURES["variant"],
                     reward_norm: bool = TEMPERATURES["reward_norm"]) -> TemperatureGrid:
    """Place runs in the ``beta_ret`` x ``beta_critic`` grid and score each cell over its seeds.

    Runs of another task, variant or reward_norm, or with temperatures or a seed outside the
    grid, are left out with a note. Of several runs of one (cell, seed), the first complete one
    in path order is used, the others noted as duplicates.

    Args:
        runs (sequence of Run): as from :func:`~torchrl_attention.experiments.run_folders.load_runs`.

    Keyword Args:
        metric (str): the metrics.csv column scored.
        fraction (float): share of the frames that forms the final window, in (0, 1].
        beta_ret, beta_critic, seeds: the expected grid (default: ``experiment=temperatures``'s).
        env_name, variant, reward_norm: the runs the grid is of (default: :data:`TEMPERATURES`).

    Returns:
        TemperatureGrid: cells, missing pairs, notes and counts.

    Raises:
        ValueError: a bad ``metric``, ``fraction`` or axis, naming it.

    Examples:
        >>> grid = temperature_grid([], env_name="Hopper-v5", beta_ret=(10,), beta_critic=(3,), seeds=(0, 1))
        >>> grid.env_name, grid.complete, grid.expected, grid.notes[0]
        ('Hopper-v5', 0, 2, 'missing: beta_ret=10, beta_critic=3, seed=0: no run folder')
    """
    _check_metric(metric, fraction)
    beta_ret = _check_axis("beta_ret", beta_ret, kind=float)
    beta_critic = _check_axis("beta_critic", beta_critic, kind=float)
    seeds = _check_axis("seeds", seeds, kind=int)
    expected = {(r, c, s) for r in beta_ret for c in beta_critic for s in seeds}
    wanted = (reward_norm, env_name, variant)
    notes, by_key = [], {}
    for run in sorted(runs, key=lambda r: str(r.path)):
        if run.status == run_folders.INVALID:
            notes.append(f"excluded ({run.status}: {'; '.join(run.problems)}): {run.path}")
            continue
        if run.group != wanted:
            notes.append(f"not part of the grid (not {variant} on {env_name} with reward_norm={reward_norm}): "
                         f"{run.describe()}")
            continue
        r, c = read_temperatures(run.path)
        if r is None or c is None:
            notes.append(f"excluded (config keys beta_ret and beta_critic not both numbers): {run.describe()}")
            continue
        if (r, c, run.seed) not in expected:
            notes.append(f"outside the grid (beta_ret={axis(r)}, beta_critic={axis(c)}, seed={run.seed}): "
                         f"{run.describe()}")
            continue
        by_key.setdefault((r, c, run.seed), []).append(run)
    scores, reasons = {}, {}
    for key, candidates in by_key.items():
        usable = [run for run in candidates if _usable(run, metric)]
        if usable:
            scores[key] = run_scores(usable[0], metric=metric, fraction=fraction)
            notes += [f"excluded (duplicate of {usable[0].display_path}): {run.describe()}"
                      for run in usable[1:]]
            notes += [f"excluded ({_why_not(run, metric)}): {run.describe()}"
                      for run in candidates if not _usable(run, metric)]
        else:
            reasons[key] = "; ".join(f"{_why_not(run, metric)} ({run.display_path})" for run in candidates)
    rows, missing = summarise_grid(scores, beta_ret=beta_ret, beta_critic=beta_critic, seeds=seeds)
    notes = [f"missing: beta_ret={axis(r)}, beta_critic={axis(c)}, seed={s}: "
             + reasons.get((r, c, s), "no run folder") for r, c, s in missing] + notes
    return TemperatureGrid(rows=rows, scores=scores, missing=missing, notes=notes, complete=len(scores),
                           expected=len(expected), beta_ret=beta_ret, beta_critic=beta_critic, seeds=seeds, env_name=env_name,
                           variant=variant, reward_norm=reward_norm)


def baseline_scores(runs, *, metric: str = "train/episode_return", fraction: float = 0.1,
                    env_name: str = TEMPERATURES["env_name"], variant: str = "ppo",
                    reward_norm: bool = TEMPERATURES["reward_norm"]) -> tuple:
    """AUC and final return (mean, SE over seeds) of the complete baseline runs, one per seed.

    Args:
        runs (sequence of Run): any runs; only those of ``variant`` on ``env_name`` with
            ``reward_norm`` are candidates (the others are ignored without a note).

    Keyword Args:
        metric (str): the metrics.csv column scored.
        fraction (float): share of the frames that forms the final window, in (0, 1].
        env_name, variant, reward_norm: the baseline's runs.

    Returns:
        (row, notes): a dict with keys ``variant, n_seeds, seeds, auc_mean, auc_se, final_mean,
        final_se, aucs`` (``aucs``: the per-seed AUCs, in seed order; ``None`` if no candidate is
        usable), and one line per candidate left out.

    Raises:
        ValueError: a bad ``metric`` or ``fraction``, naming it.

    Examples:
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> run = Run(Path("p"), "Hopper-v5", "ppo", 0, True, 20, 10, status="complete", metrics={
        ...     "frames": np.array([10.0, 20.0]), "train/episode_return": np.array([0.0, 4.0])})
        >>> row, notes = baseline_scores([run], env_name="Hopper-v5")
        >>> row["seeds"], row["auc_mean"], row["final_mean"], [float(a) for a in row["aucs"]], notes
        ('0', 2.0, 4.0, [2.0], [])
    """
    _check_metric(metric, fraction)
    used, notes = {}, []
    candidates = [r for r in runs if r.status != run_folders.INVALID and r.group == (reward_norm, env_name, variant)]
    for run in sorted(candidates, key=lambda r: str(r.path)):
        if not _usable(run, metric):
            notes.append(f"baseline excluded ({_why_not(run, metric)}): {run.describe()}")
        elif run.seed in used:
            notes.append(f"baseline excluded (duplicate of {used[run.seed].display_path}): {run.describe()}")
        else:
            used[run.seed] = run
    if not used:
        return None, notes
    seeds = sorted(used)
    scores = score_runs({"baseline": [used[s] for s in seeds]}, metric=metric, fraction=fraction)["baseline"]
    summary = summarise(scores)
    return {"variant": variant, "n_seeds": len(seeds), "seeds": " ".join(map(str, seeds)),
            **{k: summary[k] for k in ("auc_mean", "auc_se", "final_mean", "final_se")},
            "aucs": tuple(scores[:, 1])}, notes


def cell_differences(grid: TemperatureGrid, baseline, *, num_resamples: int = 10_000, confidence: float = 0.95,
                     seed: int = 0) -> list:
    """Each cell's AUC minus the baseline's, with a percentile bootstrap interval and its verdict.

    The interval is :func:`~torchrl_attention.experiments.scores.get_interval_estimates` of the
    cell's per-seed AUCs against the baseline's (the two resampled independently), as ``thesis9``'s
    tables do; the verdict is :func:`~torchrl_attention.experiments.scores.verdict` of it. The
    one-seed rule holds: a cell (or a baseline) with one seed gives its difference and no interval
    (``NaN``, "no interval"), since resampling one value shows none of its spread.

    Args:
        grid (TemperatureGrid): from :func:`temperature_grid`.
        baseline (dict or None): from :func:`baseline_scores` (its ``aucs``).

    Keyword Args:
        num_resamples, confidence, seed: of the bootstrap (every cell uses the same ``seed``).

    Returns:
        list of dict: per cell, in the order of ``grid.rows``, keys ``auc_diff, auc_diff_ci_low,
        auc_diff_ci_high, verdict`` (all ``None`` for an empty cell or without a baseline).

    Examples:
        >>> grid = TemperatureGrid(rows=[], scores={(10.0, 3.0, 0): (0.0, 5.0), (10.0, 3.0, 1): (0.0, 7.0),
        ...                                         (30.0, 3.0, 0): (0.0, 4.0)}, missing=[], notes=[],
        ...                        complete=3, expected=4, beta_ret=(10.0, 30.0), beta_critic=(3.0,), seeds=(0, 1),
        ...                        env_name="IDP", variant="att_ppo", reward_norm=True)
        >>> [(d["auc_diff"], d["verdict"]) for d in cell_differences(grid, {"aucs": (1.0, 2.0)})]
        [(4.5, 'helps'), (2.5, 'no interval')]
        >>> cell_differences(grid, None)[0]["verdict"] is None
        True
    """
    cells = {}
    for c in grid.beta_critic:
        for r in grid.beta_ret:
            cells[r, c] = [grid.scores[(r, c, s)][1] for s in grid.seeds if (r, c, s) in grid.scores]
    pairs = {key: (aucs, baseline["aucs"]) for key, aucs in cells.items() if aucs} if baseline is not None else {}
    points, intervals = get_interval_estimates(pairs, num_resamples=num_resamples, confidence=confidence,
                                               seed=seed) if pairs else ({}, {})
    out = []
    for key in cells:
        if key not in pairs:
            out.append(dict.fromkeys(("auc_diff", "auc_diff_ci_low", "auc_diff_ci_high", "verdict")))
            continue
        low, high = intervals[key]
        out.append({"auc_diff": points[key], "auc_diff_ci_low": low, "auc_diff_ci_high": high,
                    "verdict": verdict(low, high)})
    return out
