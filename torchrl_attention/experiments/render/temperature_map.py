"""A temperature map as Markdown and its figure's labels: ``plot_temperatures``' ``temperatures.md``
(:func:`grid_markdown`), a cell's text (:func:`cell_label`, :func:`difference_label`) and the
baseline's (:func:`baseline_caption`).

The map and its rows are :mod:`torchrl_attention.experiments.grid_map`'s.
"""

from __future__ import annotations

import math
from collections import Counter

from torchrl_attention.experiments.formats import axis, number, on_off

__all__ = ["baseline_caption", "cell_label", "difference_label", "grid_markdown"]


def _whole(x: float, **signs) -> str:
    """A temperature map's number: 4 significant digits, whole from 1000."""
    return number(x, digits=4, whole_from=1000, **signs)


def difference_label(difference: dict, n: int) -> str:
    """A cell's ``variant - baseline`` text: ``"+1408 [+1100, +1700] helps"``, or ``"missing"``.

    Args:
        difference (dict): the cell's ``auc_diff``, ``auc_diff_ci_low``, ``auc_diff_ci_high``, ``verdict``
            (:func:`~torchrl_attention.experiments.grid_map.cell_differences`).
        n (int): the cell's number of seeds.

    Returns:
        str: the label: ``"missing"`` for no seed, ``"no baseline"``, the difference with
        ``"(n=k, no interval)"`` where it has none, else the difference, its interval and verdict.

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
    signed = {"minus": "−", "plus": "+"}
    if math.isnan(difference["auc_diff_ci_low"]):  # the one-seed rule: no interval
        return f"{_whole(difference['auc_diff'], **signed)} (n={n}, no interval)"
    return (f"{_whole(difference['auc_diff'], **signed)} [{_whole(difference['auc_diff_ci_low'], **signed)}, "
            f"{_whole(difference['auc_diff_ci_high'], **signed)}] {difference['verdict']}")


def cell_label(mean: float, se: float, n: int) -> str:
    """A cell's text: ``"mean ± SE (n=k)"``, ``"missing"`` for an empty cell, no SE with one seed.

    Args:
        mean, se (float): the cell's mean and standard error over seeds.
        n (int): its number of seeds.

    Returns:
        str: the label.

    Examples:
        >>> cell_label(8123.4, 56.78, 3), cell_label(12.5, float("nan"), 1), cell_label(float("nan"), 0, 0)
        ('8123 ± 56.78 (n=3)', '12.5 (n=1)', 'missing')
    """
    if n == 0:
        return "missing"
    return f"{_whole(mean)} ± {_whole(se)} (n={n})" if n > 1 else f"{_whole(mean)} (n=1)"


def baseline_caption(baseline, *, source: str) -> str:
    """One line on the baseline's AUC and where it came from, or that none was found.

    Args:
        baseline (dict or None): :func:`~torchrl_attention.experiments.grid_map.baseline_scores`' row.

    Keyword Args:
        source (str): where the baseline runs were read from.

    Returns:
        str: the caption.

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


def _grid_table(grid, labels: list) -> list:
    """A Markdown table, rows beta_critic, columns beta_ret, of one label per cell in ``grid.rows``' order."""
    width = len(grid.beta_ret)
    return ["| beta_critic \\ beta_ret | " + " | ".join(axis(r) for r in grid.beta_ret) + " |",
            "| --- |" + " --- |" * width,
            *(f"| {axis(c)} | " + " | ".join(labels[i * width:(i + 1) * width]) + " |"
              for i, c in enumerate(grid.beta_critic))]


def grid_markdown(grid, baseline, baseline_notes, *, metric: str, fraction: float, source: str, differences,
                  confidence: float = 0.95, num_resamples: int = 10_000) -> str:
    """A temperature map as Markdown (``temperatures.md``): a header counting the complete runs, the AUC
    grid, the final-return grid, the baseline, each cell's AUC minus the baseline's with its interval and
    verdict (and how many cells have each verdict), then notes listing every missing or left-out run.

    Args:
        grid (TemperatureGrid): from :func:`~torchrl_attention.experiments.grid_map.temperature_grid`.
        baseline (dict or None): from :func:`~torchrl_attention.experiments.grid_map.baseline_scores`.
        baseline_notes (list of str): its notes.

    Keyword Args:
        metric, fraction: as used, for the text.
        source (str): where the baseline runs were read from.
        differences (list of dict): from :func:`~torchrl_attention.experiments.grid_map.cell_differences`.
        confidence, num_resamples: of the bootstrap, for the text.

    Returns:
        str: the Markdown document.

    Examples:
        >>> from torchrl_attention.experiments.grid_map import TemperatureGrid
        >>> grid = TemperatureGrid(rows=[{"n_seeds": 0, "auc_mean": float("nan"), "auc_se": float("nan"),
        ...                               "final_mean": float("nan"), "final_se": float("nan")}], scores={},
        ...                        missing=[(10.0, 3.0, 0)], notes=["missing: beta_ret=10, beta_critic=3, seed=0"],
        ...                        complete=0, expected=1, beta_ret=(10.0,), beta_critic=(3.0,), seeds=(0,),
        ...                        env_name="Hopper-v5", variant="att_ppo", reward_norm=True)
        >>> text = grid_markdown(grid, None, [], metric="m", fraction=0.1, source="runs",
        ...                      differences=[dict.fromkeys(("auc_diff", "verdict"))])
        >>> text.splitlines()[0], text.splitlines()[8]
        ('# Temperature map: att_ppo on Hopper-v5, reward_norm on', '| 3 | missing |')
    """
    rn = on_off(grid.reward_norm)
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
