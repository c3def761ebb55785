"""Two sets of runs compared, as Markdown: ``compare_runs``' ``compare.md`` (:func:`compare_markdown`),
``screen_table``'s ``screen.md`` (:func:`screen_markdown`, with :func:`tally`), ``training_signals``'
``signals.md`` (:func:`signals_markdown`) and ``reach_table``'s ``reach.md`` (:func:`reach_markdown`).

The rows are those of :mod:`torchrl_attention.experiments.comparisons`.
"""

from __future__ import annotations

import math

from torchrl_attention.experiments.formats import number

__all__ = ["compare_markdown", "reach_markdown", "screen_markdown", "signals_markdown", "tally"]


def compare_markdown(rows, label: str, reference_label: str = "reference") -> str:
    """:func:`~torchrl_attention.experiments.comparisons.compare_tasks`' rows as a Markdown table (``compare.md``).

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


def signals_markdown(rows, columns, variant: str, reference: str, *, verdicts: str | None = None) -> str:
    """:func:`~torchrl_attention.experiments.comparisons.column_differences`' rows as ``signals.md``.

    Args:
        rows (list of dict): the rows, one per task.
        columns (sequence of str): the metrics.csv columns compared.
        variant, reference (str): the two variants' names, for the header.

    Keyword Args:
        verdicts (str or None): the verdict table the rows' ``verdict_*`` keys come from (``training_signals
            --verdicts``): the AUC column is its difference, interval, runs and verdict, and a note under the
            table names it. None: the runs' own AUC difference.

    Returns:
        str: the table.

    Examples:
        >>> row = {"task": "A-v5", "n": 2, "ref_n": 1, "auc": 5.0, "ref_auc": 4.0, "auc_diff": 1.0,
        ...        "auc_low": float("nan"), "auc_high": float("nan")}
        >>> signals_markdown([row], [], "att_ppo", "ppo").splitlines()[2]
        '| A-v5 | 2 vs 1 | 1 (no interval) |  |'
        >>> row.update(verdict_auc_diff=2.0, verdict_auc_low=1.0, verdict_auc_high=3.5, verdict_runs="5 vs 5",
        ...            verdict="helps")
        >>> signals_markdown([row], [], "att_ppo", "ppo", verdicts="v/results.csv").splitlines()[2]
        '| A-v5 | 2 vs 1 | **+2 [+1, +3.5]** helps (5 vs 5 runs) |  |'
    """
    head = " | ".join(f"{c}: {variant} vs {reference}, difference [95% CI]" for c in columns)
    auc = "AUC difference [95% CI]" if verdicts is None else "AUC difference [95% CI], verdict (the verdict table)"
    lines = [f"| task | runs | {auc} | {head} |", "|---|---|---:|" + "---:|" * len(columns)]
    for r in rows:
        cells = " | ".join(_signal(r, c) for c in columns)
        lines.append(f"| {r['task']} | {r['n']} vs {r['ref_n']} | {_auc_cell(r, verdicts)} | {cells} |")
    if verdicts is not None:
        lines += ["", f"The AUC column is {verdicts}'s, of its own runs (counted in the column); the other "
                  "columns are of the runs counted under runs."]
    return "\n".join(lines) + "\n"


def _auc_cell(row: dict, verdicts: str | None) -> str:
    """The AUC column's cell: the runs' own difference, or the verdict table's with its verdict and runs."""
    if verdicts is None:
        return _signal(row, "auc", with_values=False)
    if not row["verdict_runs"]:
        return "– (not in the verdict table)"
    diff, low, high = (number(row[k], plus="+", minus="−") for k in
                       ("verdict_auc_diff", "verdict_auc_low", "verdict_auc_high"))
    bold = "**" if row["verdict"] in ("helps", "hurts") else ""
    return f"{bold}{diff} [{low}, {high}]{bold} {row['verdict']} ({row['verdict_runs']} runs)"


def reach_markdown(rows, *, variant: str, reference: str, share: float = 0.5) -> str:
    """:func:`~torchrl_attention.experiments.comparisons.reach`'s rows as a table, with a count of the tasks
    where ``variant``'s mean curve reaches ``reference``'s final return within ``share`` of the frames
    ``reference``'s own mean curve needs.

    Args:
        rows (list of dict): the rows, one per task (one reward setting).

    Keyword Args:
        variant, reference (str): the two sides' names, for the header.
        share (float): the share the rows were asked to reach the level within.

    Returns:
        str: the count's line and the table.

    Examples:
        >>> row = {"task": "A-v5", "n": 2, "ref_n": 1, "target": 3.0, "frames": 20.0, "ref_frames": 40.0,
        ...        "share": 0.5, "within": True, "runs_within": 1}
        >>> text = reach_markdown([row], variant="att_ppo", reference="ppo")
        >>> text.splitlines()[0]
        "att_ppo's mean curve reaches ppo's final return in 0.5 of ppo's frames or fewer on 1 of 1 tasks."
        >>> text.splitlines()[-1]
        '| A-v5 | 2 vs 1 | 3 | 20 | 40 | 0.50 | 1 of 2 |'
    """
    def frames(x):
        return "never" if math.isnan(x) else f"{x:,.0f}"

    within = sum(r["within"] for r in rows)
    lines = [f"{variant}'s mean curve reaches {reference}'s final return in {share:g} of {reference}'s frames or "
             f"fewer on {within} of {len(rows)} tasks.", "",
             f"| task | runs | {reference}'s final return | frames {variant}'s mean curve reaches it | "
             f"{reference}'s | share | {variant}'s runs in {share:g} of {reference}'s frames |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        ratio = "–" if math.isnan(r["share"]) else f"{r['share']:.2f}"
        lines.append(f"| {r['task']} | {r['n']} vs {r['ref_n']} | {number(r['target'])} | {frames(r['frames'])} | "
                     f"{frames(r['ref_frames'])} | {ratio} | {r['runs_within']} of {r['n']} |")
    return "\n".join(lines) + "\n"
