"""The tables as Markdown: every rendering of the experiments' tables, apart from the tables' data.

The data (rows of dicts, the same that go to the csv files) come from
:mod:`torchrl_attention.experiments.tables`, :mod:`~torchrl_attention.experiments.sweeps` and
:mod:`~torchrl_attention.experiments.grid_map`; the numbers are written by
:mod:`~torchrl_attention.experiments.formats`. Nothing here computes a statistic.

- :func:`results_markdown`: ``plot_curves``' ``results.md`` (with :func:`costs_markdown`);
- :func:`compare_markdown`: ``compare_runs``' ``compare.md``;
- :func:`screen_markdown`: ``screen_table``'s ``screen.md``;
- :func:`signals_markdown`: ``training_signals``' ``signals.md``;
- :func:`ablation_markdown`: ``ablation_table``'s ``ablation.md``;
- :func:`grid_markdown`, :func:`cell_label`, :func:`difference_label`, :func:`baseline_caption`:
  ``plot_temperatures``' ``temperatures.md`` and its figure's labels.
"""

from __future__ import annotations

import math
import os
from collections import Counter

from torchrl_attention.experiments.formats import cell as _fmt
from torchrl_attention.experiments.formats import number, on_off
from torchrl_attention.experiments.run_folders import COMPLETE
from torchrl_attention.experiments.scores import SCORES

__all__ = ["ablation_markdown", "baseline_caption", "cell_label", "compare_markdown", "costs_markdown",
           "difference_label", "grid_markdown", "results_markdown", "screen_markdown", "signals_markdown", "tally"]


def results_markdown(
    table_rows,
    aggregate_rows,
    notes,
    *,
    metric: str,
    fraction: float,
    confidence: float,
    num_resamples: int,
    baseline: str = "ppo",
    header=(),
    costs=(),
) -> str:
    """The results as Markdown: per reward_norm a per-task table and an aggregate table, then notes.

    Args:
        table_rows (list of dict): from :func:`summarise_groups`.
        aggregate_rows (list of dict): from :func:`aggregate_scores`.
        notes (list of str): one line per excluded or imperfect run, or left-out task.

    Keyword Args:
        metric, fraction, confidence, num_resamples, baseline: as used, for the text.
        header (list of str): lines put under the title (how complete an expected sweep is).
        costs (list of dict): rows of :func:`torchrl_attention.experiments.sweeps.run_costs`,
            tabulated before the notes (none: no cost table).

    Returns:
        str: the Markdown document.

    Examples:
        >>> row = {"reward_norm": True, "env_name": "Hopper-v5", "variant": "ppo", "n_seeds": 1, "final_mean": 2.0,
        ...        "final_se": float("nan"), "auc_mean": 1.0, "auc_se": float("nan"), "final_diff": None,
        ...        "auc_diff": None, "verdict": None}
        >>> text = results_markdown([row], [], [], metric="m", fraction=0.1, confidence=0.95, num_resamples=10)
        >>> text.splitlines()[6]
        '| Hopper-v5 | ppo | 1 | 2 ± nan | 1 ± nan |  |  |  |'
    """
    level = f"{100 * confidence:g}%"
    lines = [f"# Results: `{metric}`", ""]
    if header:
        lines += [*header, ""]
    for reward_norm in sorted({r["reward_norm"] for r in table_rows}):
        lines += [
            f"## reward_norm = {on_off(reward_norm)}",
            "",
            f"| task | variant | seeds | final return (mean ± SE) | AUC (mean ± SE) | final − {baseline} [{level} CI] "
            f"| AUC − {baseline} [{level} CI] | verdict (AUC) |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in (r for r in table_rows if r["reward_norm"] == reward_norm):
            diffs = []
            for measure in ("final", "auc"):
                d = r.get(f"{measure}_diff")
                diffs.append("" if d is None else
                             f"{_fmt(d)} [{_fmt(r[f'{measure}_diff_ci_low'])}, {_fmt(r[f'{measure}_diff_ci_high'])}]")
            lines.append(
                f"| {r['env_name']} | {r['variant']} | {r['n_seeds']} | {_fmt(r['final_mean'])} ± {_fmt(r['final_se'])}"
                f" | {_fmt(r['auc_mean'])} ± {_fmt(r['auc_se'])} | {diffs[0]} | {diffs[1]} | {r.get('verdict') or ''} |"
            )
        for score, name in SCORES.items():
            agg = [a for a in aggregate_rows if a["reward_norm"] == reward_norm and a["score"] == score]
            if not agg:
                continue
            lines += [
                "",
                f"Aggregate over the tasks every variant here has runs on ({', '.join(agg[0]['tasks'].split())}): "
                f"IQM of min-max normalised {name} [{level} stratified bootstrap CI]",
                "",
                f"| variant | tasks | runs | IQM of {name} [CI] |",
                "| --- | --- | --- | --- |",
            ]
            for a in agg:
                lines.append(
                    f"| {a['variant']} | {a['n_tasks']} | {a['n_runs']} "
                    f"| {_fmt(a['iqm'])} [{_fmt(a['iqm_ci_low'])}, {_fmt(a['iqm_ci_high'])}] |"
                )
        lines.append("")
    if costs:
        lines += costs_markdown(costs)
    lines += [
        "## Notes",
        "",
        f"- metric `{metric}`; rows with an empty value are skipped.",
        f"- final return: mean of the metric over the rows in the last {100 * fraction:g}% of a run's frames "
        "(the last valued row if none there); AUC: trapezoid integral over frames / frame span.",
        "- mean ± SE over seeds (SE = std with ddof=1 / sqrt(n)).",
        f"- final − {baseline}, AUC − {baseline}: difference of the means, same task and reward_norm; percentile "
        f"bootstrap, {num_resamples} resamples, seeds of the two groups resampled independently. verdict: the AUC's "
        "interval above 0 helps, below 0 hurts, holding 0 cannot be told apart (at these seeds).",
        "- aggregate: final returns (and, in their own table, AUCs) min-max normalised per task over all used runs "
        "of the task (all variants, both "
        "reward_norm values); within one reward_norm setting every variant over the same tasks, those where all its "
        "variants have runs; IQM = mean of the middle 50% of the pooled scores; stratified bootstrap "
        f"(runs resampled within each task), {num_resamples} resamples.",
    ]
    lines += [f"- {n}" for n in notes] if notes else ["- every run found was complete and used."]
    return "\n".join(lines) + "\n"


def costs_markdown(costs) -> list[str]:
    """:func:`~torchrl_attention.experiments.sweeps.run_costs`' rows as Markdown lines (a table, minutes per run).

    Args:
        costs (list of dict): the rows, the last one ``env_name`` ``"all"``.

    Returns:
        list of str: the lines, ending with an empty one.

    Examples:
        >>> costs_markdown([{"env_name": "all", "runs": 0, "total_s": 0.0}])[-2]
        '| all | | | 0 | | total 0.0 h |'
    """
    lines = ["## Cost per run", "",
             "Wall time of the complete runs (last `time/wall_s`: training and its evaluations; on the machine that "
             "ran them, which each run's sitting names).", "",
             "| task | variant | reward_norm | runs | mean min | min–max min |", "| --- | --- | --- | --- | --- | --- |"]
    for row in costs:
        if row["env_name"] == "all":
            lines.append(f"| all | | | {row['runs']} | | total {row['total_s'] / 3600:.1f} h |")
        else:
            lines.append(f"| {row['env_name']} | {row['variant']} | {on_off(row['reward_norm'])} "
                         f"| {row['runs']} | {row['mean_s'] / 60:.1f} | {row['min_s'] / 60:.1f}–{row['max_s'] / 60:.1f} |")
    return lines + [""]


def compare_markdown(rows, label: str, reference_label: str = "reference") -> str:
    """:func:`~torchrl_attention.experiments.tables.compare_tasks`' rows as a Markdown table (``compare.md``).

    Args:
        rows (list of dict): the rows, one per task.
        label (str): the name of the compared runs' column.
        reference_label (str): the name of the reference's column.

    Returns:
        str: the table.

    Examples:
        >>> row = {"task": "A-v5", "seeds": "0", "auc": 10.0, "auc_se": float("nan"), "ref_auc": 20.0,
        ...        "ref_auc_se": float("nan"), "ref_auc_low": float("nan"), "ref_auc_high": float("nan"),
        ...        "inside": None, "auc_diff": -10.0, "auc_diff_low": float("nan"), "auc_diff_high": float("nan"),
        ...        "verdict": "no interval", "final": 1.0, "ref_final": 2.0, "final_diff": -1.0,
        ...        "final_diff_low": float("nan"), "final_diff_high": float("nan")}
        >>> compare_markdown([row], "new").splitlines()[2]
        '| A-v5 | 0 | 10 ± nan | 20 ± nan [nan, nan] | - | -10 [nan, nan] | no interval | 1 | 2 | -1 [nan, nan] |'
    """
    g = number
    ref = reference_label
    lines = [f"| task | seeds | {label} AUC | {ref} AUC [95% CI of its mean] | inside | AUC difference [95% CI] "
             f"| verdict | {label} final | {ref} final | final difference [95% CI] |",
             "|---|---|---:|---:|---|---:|---|---:|---:|---:|"]
    for r in rows:
        lines.append(
            f"| {r['task']} | {r['seeds']} | {g(r['auc'])} ± {g(r['auc_se'])} | {g(r['ref_auc'])} ± {g(r['ref_auc_se'])} "
            f"[{g(r['ref_auc_low'])}, {g(r['ref_auc_high'])}] | { {True: 'yes', False: 'no', None: '-'}[r['inside']] } | "
            f"{g(r['auc_diff'])} [{g(r['auc_diff_low'])}, {g(r['auc_diff_high'])}] | {r['verdict']} | "
            f"{g(r['final'])} | {g(r['ref_final'])} | {g(r['final_diff'])} [{g(r['final_diff_low'])}, "
            f"{g(r['final_diff_high'])}] |")
    return "\n".join(lines) + "\n"


def tally(rows, side: str = "vs_baseline") -> dict:
    """``{design: {verdict: count}}`` over the tasks of screening rows (``screen_table``'s).

    Args:
        rows (list of dict): rows with ``design`` and ``<side>_verdict``.
        side (str): the comparison counted: ``"vs_baseline"``, ``"vs_pair"``, ``"vs_corner"``.

    Returns:
        dict: design -> verdict -> count, every verdict present, designs in the rows' order.

    Examples:
        >>> tally([{"design": "x", "vs_baseline_verdict": "helps"}, {"design": "x", "vs_baseline_verdict": "hurts"}])
        {'x': {'helps': 1, 'hurts': 1, 'cannot be told apart': 0, 'no interval': 0}}
    """
    out = {}
    for r in rows:
        counts = out.setdefault(r["design"], {"helps": 0, "hurts": 0, "cannot be told apart": 0, "no interval": 0})
        counts[r[f"{side}_verdict"]] += 1
    return out


def screen_markdown(rows, *, baseline: str = "ppo") -> str:
    """Screening rows (one per design and task) as ``screen.md``: the per-task table and the verdict counts.

    Args:
        rows (list of dict): ``screen_table``'s rows (``design``, ``task``, ``seeds``, ``auc``, ``auc_se``,
            ``final_beta`` and per side ``<side>_diff``, ``_low``, ``_high``, ``_verdict``).

    Keyword Args:
        baseline (str): the baseline variant's name, for the headers.

    Returns:
        str: the two tables.

    Examples:
        >>> row = {"design": "learned", "task": "A-v5", "seeds": "0 1", "auc": 812.0, "auc_se": 3.25,
        ...        "final_beta": float("nan"), "vs_corner_diff": None}
        >>> row.update({f"{s}_{k}": v for s in ("vs_baseline", "vs_pair") for k, v in
        ...             (("diff", -12.5), ("low", -20.0), ("high", -5.0), ("verdict", "hurts"))})
        >>> screen_markdown([row]).splitlines()[2]
        '| learned | A-v5 | 0 1 | 812 ± 3.25 | **−12.5** [−20, −5] | **−12.5** [−20, −5] | - | nan |'
    """
    def diff(r, side):
        if r[f"{side}_diff"] is None:
            return "-"
        bold = "**" if r[f"{side}_verdict"] in ("helps", "hurts") else ""
        return (f"{bold}{number(r[f'{side}_diff'], minus='−', plus='+')}{bold} "
                f"[{number(r[f'{side}_low'], minus='−')}, {number(r[f'{side}_high'], minus='−')}]")

    def g(x):
        return number(x, minus="−")

    lines = [f"| design | task | seeds | AUC | − {baseline} [95% CI] | − thesis pair [95% CI] | − fixed corner [95% CI] "
             "| critic beta at the end |", "|---|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['design']} | {r['task']} | {r['seeds']} | {g(r['auc'])} ± {g(r['auc_se'])} | "
                     f"{diff(r, 'vs_baseline')} | {diff(r, 'vs_pair')} | {diff(r, 'vs_corner')} | {g(r['final_beta'])} |")
    lines += ["", f"| design | tasks | ahead of {baseline} | behind | cannot be told apart | "
              "ahead of the thesis pair | behind it |", "|---|---:|---:|---:|---:|---:|---:|"]
    pair = tally(rows, "vs_pair")
    for design, counts in tally(rows).items():
        lines.append(f"| {design} | {sum(counts.values())} | {counts['helps']} | {counts['hurts']} | "
                     f"{counts['cannot be told apart']} | {pair[design]['helps']} | {pair[design]['hurts']} |")
    return "\n".join(lines) + "\n"


def _signal(row: dict, name: str, *, with_values: bool = True) -> str:
    """One ``signals.md`` cell: the two sides' means and their difference (bold where its interval excludes 0)."""
    def g(x):
        return number(x, nan="–")

    diff, low, high = row[f"{name}_diff"], row[f"{name}_low"], row[f"{name}_high"]
    text = f"{g(diff):s} [{g(low)}, {g(high)}]" if not math.isnan(low) else f"{g(diff)} (no interval)"
    if not math.isnan(low) and (low > 0 or high < 0):
        text = f"**{text}**"
    return f"{g(row[name])} vs {g(row[f'ref_{name}'])}: {text}" if with_values else text


def signals_markdown(rows, columns, variant: str, reference: str) -> str:
    """:func:`~torchrl_attention.experiments.tables.column_differences`' rows as ``signals.md``.

    Args:
        rows (list of dict): the rows, one per task.
        columns (sequence of str): the metrics.csv columns compared.
        variant, reference (str): the two variants' names, for the header.

    Returns:
        str: the table.

    Examples:
        >>> row = {"task": "A-v5", "n": 2, "ref_n": 1, "auc": 5.0, "ref_auc": 4.0, "auc_diff": 1.0,
        ...        "auc_low": float("nan"), "auc_high": float("nan")}
        >>> signals_markdown([row], [], "att_ppo", "ppo").splitlines()[2]
        '| A-v5 | 2 vs 1 | 1 (no interval) |  |'
    """
    head = " | ".join(f"{c}: {variant} vs {reference}, difference [95% CI]" for c in columns)
    lines = [f"| task | runs | AUC difference [95% CI] | {head} |", "|---|---|---:|" + "---:|" * len(columns)]
    for r in rows:
        cells = " | ".join(_signal(r, c) for c in columns)
        lines.append(f"| {r['task']} | {r['n']} vs {r['ref_n']} | {_signal(r, 'auc', with_values=False)} | {cells} |")
    return "\n".join(lines) + "\n"


def ablation_markdown(rows, runs, *, metric: str, fraction: float, extra) -> str:
    """:func:`~torchrl_attention.experiments.tables.summarise_cells`' rows as ``ablation.md``.

    Args:
        rows (list of dict): the cells' rows.
        runs (sequence of Run): every run found (those not complete are listed as not scored).

    Keyword Args:
        metric (str), fraction (float): as scored, for the text.
        extra (sequence of str): the four gradient-norm and Adam-step columns of the rows
            (actor, critic; actor, critic).

    Returns:
        str: the document.

    Examples:
        >>> row = {"cell": "-", "variant": "ppo", "n_seeds": 1, "seeds": "0", "auc_mean": 812.4,
        ...        "auc_se": float("nan"), "final_mean": 900.0, "final_se": float("nan"), "g": float("nan")}
        >>> ablation_markdown([row], [], metric="m", fraction=0.1, extra=("g",) * 4).splitlines()[4]
        '| - | ppo | 1 (0) | 812 | 900 |  |  |'
    """
    def fmt(m, se):
        return f"{number(m, whole_from=0)} ± {number(se, whole_from=0)}" if math.isfinite(se) else number(m, whole_from=0)

    def g(x):
        return number(x, whole_from=math.inf)

    lines = [f"Metric `{metric}`; final = mean over the last {fraction:.0%} of frames; "
             "AUC = mean over training (trapezoid); ± one standard error over seeds.", "",
             "| cell | variant | seeds | AUC | final | grad norm actor / critic | Adam step actor / critic |",
             "|---|---|---|---:|---:|---:|---:|"]
    for r in rows:
        grads = " / ".join(g(r[c]) for c in extra[:2]) if math.isfinite(r[extra[0]]) else ""
        steps = " / ".join(g(r[c]) for c in extra[2:]) if math.isfinite(r[extra[2]]) else ""
        lines.append(f"| {r['cell']} | {r['variant']} | {r['n_seeds']} ({r['seeds']}) | "
                     f"{fmt(r['auc_mean'], r['auc_se'])} | {fmt(r['final_mean'], r['final_se'])} | {grads} | {steps} |")
    unfinished = [r for r in runs if r.status != COMPLETE]
    if unfinished:
        lines += ["", "Not scored (not complete): " + ", ".join(
            f"`{os.path.relpath(r.path)}` ({r.status})" for r in unfinished)]
    return "\n".join(lines) + "\n"


def _whole(x: float, **signs) -> str:
    """A temperature map's number: 4 significant digits, whole from 1000."""
    return number(x, digits=4, whole_from=1000, **signs)


def _axis(x: float) -> str:
    """An axis value, as ``f"{x:g}"``."""
    return number(x, digits=6, whole_from=math.inf)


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
    return ["| beta_critic \\ beta_ret | " + " | ".join(_axis(r) for r in grid.beta_ret) + " |",
            "| --- |" + " --- |" * width,
            *(f"| {_axis(c)} | " + " | ".join(labels[i * width:(i + 1) * width]) + " |"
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
