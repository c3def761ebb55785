"""``plot_curves``' ``results.md`` as Markdown: per reward_norm the per-task table and the aggregate
tables (:func:`results_markdown`), and the cost per run (:func:`costs_markdown`).

The rows are :func:`~torchrl_attention.experiments.tables.summarise_groups`',
:func:`~torchrl_attention.experiments.tables.aggregate_scores`' and
:func:`~torchrl_attention.experiments.sweeps.run_costs`'.
"""

from __future__ import annotations

from torchrl_attention.experiments.formats import cell as _fmt
from torchrl_attention.experiments.formats import on_off
from torchrl_attention.experiments.scores import SCORES

__all__ = ["costs_markdown", "results_markdown"]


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
        table_rows (list of dict): from :func:`~torchrl_attention.experiments.tables.summarise_groups`.
        aggregate_rows (list of dict): from :func:`~torchrl_attention.experiments.tables.aggregate_scores`.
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
