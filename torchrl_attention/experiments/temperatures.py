"""The temperature map (``experiment=temperatures``): AUC over a grid of ``beta_ret`` x ``beta_critic``.

Runs (from :mod:`torchrl_attention.experiments.run_folders`) of one task, variant and reward_norm
(by default ``att_ppo`` on ``InvertedDoublePendulum-v5`` with reward normalisation) are put in the
cells of a grid by the two top-level config keys ``beta_ret`` and ``beta_critic`` of their
``.hydra/config.yaml``; the runs of a cell are its seeds. The expected grid is the preset's,
:data:`BETA_RET` x :data:`BETA_CRITIC` x :data:`SEEDS` (45 runs), or the values passed in.

Definitions (the numbers are :mod:`torchrl_attention.experiments.stats`', as in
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
  below two seeds) and the verdict it gives (helps, hurts, cannot be told apart).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torchrl_attention.experiments import run_folders, stats, tables

__all__ = ["BETA_CRITIC", "BETA_RET", "SEEDS", "TemperatureGrid", "baseline_caption", "baseline_scores",
           "cell_differences", "cell_label", "difference_label", "read_temperatures", "summarise_grid",
           "temperature_grid", "temperatures_markdown"]

#: ``experiment=temperatures``'s axes (``torchrl_attention/conf/experiment/temperatures.yaml``).
BETA_RET = (10.0, 30.0, 100.0, 300.0, 1000.0)
BETA_CRITIC = (3.0, 10.0, 30.0)
SEEDS = (0, 1, 2)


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


def _g(x: float) -> str:
    return f"{x:g}"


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
    grid = {(r, c, s) for r in beta_ret for c in beta_critic for s in seeds}
    cells: dict = {}
    for key, (final, auc) in scores.items():
        if len(key) != 3 or (float(key[0]), float(key[1]), int(key[2])) not in grid:
            raise ValueError(f"scores: {key!r} is not a (beta_ret, beta_critic, seed) of the grid")
        cells.setdefault((float(key[0]), float(key[1])), {})[int(key[2])] = (final, auc)
    rows, missing = [], []
    for c in beta_critic:
        for r in beta_ret:
            by_seed = cells.get((r, c), {})
            present = [s for s in seeds if s in by_seed]
            absent = [s for s in seeds if s not in by_seed]
            missing += [(r, c, s) for s in absent]
            finals = [by_seed[s][0] for s in present]
            aucs = [by_seed[s][1] for s in present]
            final_mean, final_se, _ = stats.mean_se(finals) if finals else (math.nan, math.nan, 0)
            auc_mean, auc_se, _ = stats.mean_se(aucs) if aucs else (math.nan, math.nan, 0)
            rows.append({"beta_ret": r, "beta_critic": c, "n_seeds": len(present),
                         "seeds": " ".join(map(str, present)), "auc_mean": auc_mean, "auc_se": auc_se,
                         "final_mean": final_mean, "final_se": final_se,
                         "missing_seeds": " ".join(map(str, absent))})
    missing.sort(key=lambda k: (beta_critic.index(k[1]), beta_ret.index(k[0]), seeds.index(k[2])))
    return rows, missing


def read_temperatures(run_dir) -> tuple:
    """A run's ``(beta_ret, beta_critic)``: the top-level keys of its ``.hydra/config.yaml``.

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
    """
    from omegaconf import OmegaConf  # installed with hydra-core

    try:
        cfg = OmegaConf.load(Path(run_dir) / ".hydra" / "config.yaml")
    except Exception:  # any YAML or OmegaConf error: the run cannot be placed, not the analysis fails
        return None, None
    out = []
    for key in ("beta_ret", "beta_critic"):
        try:
            value = OmegaConf.select(cfg, key, default=None)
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
        """One column of :attr:`rows` as an array of shape ``(len(beta_critic), len(beta_ret))``."""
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
                     env_name: str = "InvertedDoublePendulum-v5", variant: str = "att_ppo",
                     reward_norm: bool = True) -> TemperatureGrid:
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
        env_name, variant, reward_norm: the runs the grid is of.

    Returns:
        TemperatureGrid: cells, missing pairs, notes and counts.

    Raises:
        ValueError: a bad ``metric``, ``fraction`` or axis, naming it.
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
            notes.append(f"outside the grid (beta_ret={_g(r)}, beta_critic={_g(c)}, seed={run.seed}): "
                         f"{run.describe()}")
            continue
        by_key.setdefault((r, c, run.seed), []).append(run)
    scores, reasons = {}, {}
    for key, candidates in by_key.items():
        usable = [run for run in candidates if _usable(run, metric)]
        if usable:
            scores[key] = tables.run_scores(usable[0], metric=metric, fraction=fraction)
            notes += [f"excluded (duplicate of {usable[0].display_path}): {run.describe()}"
                      for run in usable[1:]]
            notes += [f"excluded ({_why_not(run, metric)}): {run.describe()}"
                      for run in candidates if not _usable(run, metric)]
        else:
            reasons[key] = "; ".join(f"{_why_not(run, metric)} ({run.display_path})" for run in candidates)
    rows, missing = summarise_grid(scores, beta_ret=beta_ret, beta_critic=beta_critic, seeds=seeds)
    notes = [f"missing: beta_ret={_g(r)}, beta_critic={_g(c)}, seed={s}: "
             + reasons.get((r, c, s), "no run folder") for r, c, s in missing] + notes
    return TemperatureGrid(rows=rows, scores=scores, missing=missing, notes=notes, complete=len(scores),
                           expected=len(expected), beta_ret=beta_ret, beta_critic=beta_critic, seeds=seeds, env_name=env_name,
                           variant=variant, reward_norm=reward_norm)


def baseline_scores(runs, *, metric: str = "train/episode_return", fraction: float = 0.1,
                    env_name: str = "InvertedDoublePendulum-v5", variant: str = "ppo",
                    reward_norm: bool = True) -> tuple:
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
    scores = np.array([tables.run_scores(used[s], metric=metric, fraction=fraction) for s in seeds])
    final_mean, final_se, _ = stats.mean_se(scores[:, 0])
    auc_mean, auc_se, _ = stats.mean_se(scores[:, 1])
    return {"variant": variant, "n_seeds": len(seeds), "seeds": " ".join(map(str, seeds)), "auc_mean": auc_mean,
            "auc_se": auc_se, "final_mean": final_mean, "final_se": final_se, "aucs": tuple(scores[:, 1])}, notes


def cell_differences(grid: TemperatureGrid, baseline, *, num_resamples: int = 10_000, confidence: float = 0.95,
                     seed: int = 0) -> list:
    """Each cell's AUC minus the baseline's, with a percentile bootstrap interval and its verdict.

    The interval is :func:`~torchrl_attention.experiments.stats.bootstrap_diff_ci` of the cell's
    per-seed AUCs against the baseline's (the two resampled independently), as ``thesis9``'s
    tables do; the verdict is :func:`~torchrl_attention.experiments.tables.verdict` of it. A cell
    needs two seeds for an interval: with one, its difference is given and its interval is ``NaN``
    ("no interval"), since resampling one value shows none of the cell's spread.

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
    out = []
    for c in grid.beta_critic:
        for r in grid.beta_ret:
            aucs = [grid.scores[(r, c, s)][1] for s in grid.seeds if (r, c, s) in grid.scores]
            if not aucs or baseline is None:
                out.append(dict.fromkeys(("auc_diff", "auc_diff_ci_low", "auc_diff_ci_high", "verdict")))
                continue
            if len(aucs) < 2:
                diff, low, high = aucs[0] - float(np.mean(baseline["aucs"])), math.nan, math.nan
            else:
                diff, low, high = stats.bootstrap_diff_ci(aucs, baseline["aucs"], num_resamples=num_resamples,
                                                          confidence=confidence, seed=seed)
            out.append({"auc_diff": diff, "auc_diff_ci_low": low, "auc_diff_ci_high": high,
                        "verdict": tables.verdict(low, high)})
    return out


def _signed(x: float) -> str:
    return ("+" if x >= 0 else "−") + _num(abs(x))


def difference_label(difference: dict, n: int) -> str:
    """A cell's ``variant - baseline`` text: ``"+1408 [+1100, +1700] helps"``, or ``"missing"``.

    Examples:
        >>> difference_label({"auc_diff": 1408.2, "auc_diff_ci_low": 1101.0, "auc_diff_ci_high": 1702.5,
        ...                   "verdict": "helps"}, 3)
        '+1408 [+1101, +1702] helps'
        >>> difference_label({"auc_diff": -12.5, "auc_diff_ci_low": float("nan"),
        ...                   "auc_diff_ci_high": float("nan"), "verdict": "no interval"}, 1)
        '−12.5 (n=1, no interval)'
        >>> difference_label(dict.fromkeys(("auc_diff", "verdict")), 0)
        'missing'
    """
    if n == 0:
        return "missing"
    if difference["auc_diff"] is None:
        return "no baseline"
    if n < 2:
        return f"{_signed(difference['auc_diff'])} (n=1, no interval)"
    return (f"{_signed(difference['auc_diff'])} [{_signed(difference['auc_diff_ci_low'])}, "
            f"{_signed(difference['auc_diff_ci_high'])}] {difference['verdict']}")


def _num(x: float) -> str:
    return f"{x:.0f}" if abs(x) >= 1000 else f"{x:.4g}"


def cell_label(mean: float, se: float, n: int) -> str:
    """A cell's text: ``"mean ± SE (n=k)"``, ``"missing"`` for an empty cell, no SE with one seed.

    Examples:
        >>> cell_label(8123.4, 56.78, 3), cell_label(12.5, float("nan"), 1), cell_label(float("nan"), 0, 0)
        ('8123 ± 56.78 (n=3)', '12.5 (n=1)', 'missing')
    """
    if n == 0:
        return "missing"
    return f"{_num(mean)} ± {_num(se)} (n={n})" if n > 1 else f"{_num(mean)} (n=1)"


def baseline_caption(baseline, *, source: str) -> str:
    """One line on the baseline's AUC and where it came from, or that none was found.

    Examples:
        >>> baseline_caption(None, source="multirun/thesis9")
        'no ppo baseline runs found (under multirun/thesis9)'
        >>> baseline_caption({"variant": "ppo", "n_seeds": 2, "seeds": "0 1", "auc_mean": 120.0,
        ...                   "auc_se": 1.5}, source="multirun/thesis9")
        'ppo baseline AUC 120 ± 1.5 (n=2 seeds: 0 1; complete runs under multirun/thesis9)'
    """
    if baseline is None:
        return f"no ppo baseline runs found (under {source})"
    value = cell_label(baseline["auc_mean"], baseline["auc_se"], baseline["n_seeds"]).rsplit(" (", 1)[0]
    return (f"{baseline['variant']} baseline AUC {value} (n={baseline['n_seeds']} seeds: {baseline['seeds']}; "
            f"complete runs under {source})")


def _grid_table(grid: TemperatureGrid, labels: list) -> list:
    """A Markdown table, rows beta_critic, columns beta_ret, of one label per cell in ``grid.rows``' order."""
    width = len(grid.beta_ret)
    return ["| beta_critic \\ beta_ret | " + " | ".join(_g(r) for r in grid.beta_ret) + " |",
            "| --- |" + " --- |" * width,
            *(f"| {_g(c)} | " + " | ".join(labels[i * width:(i + 1) * width]) + " |"
              for i, c in enumerate(grid.beta_critic))]


def temperatures_markdown(grid: TemperatureGrid, baseline, baseline_notes, *, metric: str, fraction: float,
                          source: str, differences=None, confidence: float = 0.95,
                          num_resamples: int = 10_000) -> str:
    """The temperature map as Markdown: a header counting the complete runs, the AUC grid, the
    final-return grid, the baseline, each cell's AUC minus the baseline's with its interval and
    verdict (and how many cells have each verdict), then notes listing every missing or left-out run.

    Args:
        grid (TemperatureGrid): from :func:`temperature_grid`.
        baseline (dict or None): from :func:`baseline_scores`.
        baseline_notes (list of str): its notes.

    Keyword Args:
        metric, fraction: as used, for the text.
        source (str): where the baseline runs were read from.
        differences (list of dict or None): from :func:`cell_differences` (computed here with
            ``confidence`` and ``num_resamples`` if ``None``).
        confidence, num_resamples: of the bootstrap, for the text (and the computation).

    Returns:
        str: the Markdown document.
    """
    if differences is None:
        differences = cell_differences(grid, baseline, num_resamples=num_resamples, confidence=confidence)
    rn = "on" if grid.reward_norm else "off"
    whole = grid.complete == grid.expected
    lines = [f"# Temperature map: {grid.variant} on {grid.env_name}, reward_norm {rn}", "",
             f"**{grid.complete} of {grid.expected} runs complete**"
             + ("." if whole else f": the grid is partial, {len(grid.missing)} (cell, seed) pairs are missing "
                                  "(listed in the notes)."), ""]
    for title, key in ((f"AUC of `{metric}`", "auc"), (f"Final return of `{metric}`", "final")):
        lines += [f"## {title} (mean ± SE over seeds)", "", *_grid_table(grid, [
            cell_label(row[f"{key}_mean"], row[f"{key}_se"], row["n_seeds"]) for row in grid.rows]), ""]
    lines += ["## Baseline", "", f"{baseline_caption(baseline, source=source)}, {grid.env_name}, reward_norm {rn}"
              + (f"; final return {cell_label(baseline['final_mean'], baseline['final_se'], baseline['n_seeds'])}."
                 if baseline else "."), ""]
    level = f"{100 * confidence:g}%"
    name = baseline["variant"] if baseline else "baseline"
    lines += [f"## AUC − {name} [{level} CI], verdict", "", *_grid_table(grid, [
        difference_label(d, row["n_seeds"]) for d, row in zip(differences, grid.rows)])]
    counts = Counter(d["verdict"] for d, row in zip(differences, grid.rows) if row["n_seeds"] and d["verdict"])
    lines += ["", "Cells by verdict: " + (", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
                                           if counts else "none (no cell with runs, or no baseline)") + ".", ""]
    lines += ["## Notes", "",
              f"- metric `{metric}`; AUC: trapezoid integral over frames / frame span (the mean over training); "
              f"final return: mean over the last {100 * fraction:g}% of a run's frames.",
              "- mean ± SE over seeds (SE = std with ddof=1 / sqrt(n); none with one seed); a cell is scored over "
              f"the seeds it has of {', '.join(map(str, grid.seeds))}.",
              "- only complete runs (every row of metrics.csv and final_eval.json) are used.",
              f"- AUC − {name}: difference of the means; percentile bootstrap, {num_resamples} resamples, the cell's "
              "seeds and the baseline's resampled independently; a cell with one seed has no interval. verdict: the "
              "interval above 0 helps, below 0 hurts, holding 0 cannot be told apart (at these seeds)."]
    notes = grid.notes + baseline_notes
    lines += [f"- {n}" for n in notes] if notes else ["- every run found was complete and used."]
    return "\n".join(lines) + "\n"
