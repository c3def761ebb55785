"""What else differs between two variants, task by task: training signals beside the AUC difference.

Usage:
    python -m torchrl_attention.experiments training_signals docs/results/thesis9/runs --variant att_ppo \
        --reference-variant ppo --reward-norm true --out docs/results/thesis9/signals_rn_on \
        [--columns train/advantage_std train/entropy train/kl_approx train/clip_fraction] [--by-cell] [--figure]

For every task with complete runs of both variants (same reward setting): the AUC difference
(``--variant`` minus ``--reference-variant``) and, for each column, each run's mean over training,
the two variants' means and their difference with its 95% bootstrap interval over runs (bold where
it excludes 0). Writes ``signals.md`` and ``signals.csv`` into ``--out``, and with ``--figure``
``signals.png`` (a panel per column, the tasks coloured by the AUC verdict). With ``--by-cell`` a
run's group is the cell it was started with (``att_ppo_rn_residual``), not its variant, so two
designs of one variant compare. With ``--verdicts``, the AUC column and the figure's colours are another
table's verdict instead of the runs' own: a ``plot_curves`` ``results.csv`` of the same two variants made
at the runs' frames per batch, say with more seeds than the runs here (refused where the ``runs.csv``
beside it lists runs made at another ratio; a note where it cannot be checked).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from torchrl_attention.experiments import comparisons, groups, render, run_folders, scores, tables  # noqa: E402
from torchrl_attention.experiments.verdict_tables import check_ratio, read_verdict_rows  # noqa: E402

#: the signals of a PPO update that the AUC does not show: the advantages' scale, the policy's entropy,
#: how far each update moved it (approximate KL) and how often the clip bit
COLUMNS = ("train/advantage_std", "train/entropy", "train/kl_approx", "train/clip_fraction")


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="directories holding the run dirs (both variants)")
    parser.add_argument("--variant", default="att_ppo")
    parser.add_argument("--reference-variant", default="ppo")
    parser.add_argument("--reward-norm", choices=("true", "false"), default="true")
    parser.add_argument("--columns", nargs="+", default=list(COLUMNS))
    parser.add_argument("--by-cell", action="store_true",
                        help="group by the cell a run was started with (att_ppo_rn_reuse), not its variant")
    parser.add_argument("--figure", action="store_true",
                        help="also signals.png: each column's difference per task, coloured by the AUC verdict")
    parser.add_argument("--verdicts", type=Path, default=None, metavar="RESULTS_CSV",
                        help="a verdict table (plot_curves' results.csv) of the same two variants at the runs' "
                             "ratio: its AUC difference and verdict replace the runs' own")
    parser.add_argument("--out", type=Path, required=True)
    return parser.parse_args(argv)


def verdict(row: dict) -> str:
    """The row's AUC verdict: a verdict table's where the row carries one (:func:`with_verdicts`), else
    :func:`~torchrl_attention.experiments.scores.verdict` of its own interval.

    Examples:
        >>> verdict({"auc_low": 1.0, "auc_high": 3.0}), verdict({"auc_low": -1.0, "auc_high": 3.0})
        ('helps', 'cannot be told apart')
        >>> verdict({"auc_low": 1.0, "auc_high": 3.0, "verdict": "hurts"})
        'hurts'
    """
    return row["verdict"] if "verdict" in row else scores.verdict(row["auc_low"], row["auc_high"])


def with_verdicts(rows, table: dict) -> list:
    """The rows with a verdict table's AUC difference, interval, seed counts and verdict for their task
    (``verdict_auc_diff``, ``verdict_auc_low``, ``verdict_auc_high``, ``verdict_runs``, ``verdict``);
    a task the table lacks gets NaNs and ``"no interval"``.

    Args:
        rows (list of dict): :func:`~torchrl_attention.experiments.comparisons.column_differences`' rows.
        table (dict): ``{env_name: row}`` of a verdict table
            (:func:`~torchrl_attention.experiments.verdict_tables.read_verdict_rows`, one reward setting).

    Returns:
        list of dict: new rows.

    Examples:
        >>> row = {"task": "A-v5", "auc_low": -1.0, "auc_high": 3.0}
        >>> table = {"A-v5": {"auc_diff": "5", "auc_diff_ci_low": "2", "auc_diff_ci_high": "9", "n_seeds": "5",
        ...                   "n_baseline": "5", "verdict": "helps"}}
        >>> new = with_verdicts([row], table)[0]
        >>> new["verdict"], new["verdict_auc_low"], new["verdict_runs"], verdict(new)
        ('helps', 2.0, '5 vs 5', 'helps')
    """
    def number(row, key):
        return float(row[key]) if row.get(key, "") != "" else math.nan

    out = []
    for row in rows:
        found = table.get(row["task"])
        if found is None:
            out.append({**row, "verdict_auc_diff": math.nan, "verdict_auc_low": math.nan,
                        "verdict_auc_high": math.nan, "verdict_runs": "", "verdict": "no interval"})
            continue
        out.append({**row, "verdict_auc_diff": number(found, "auc_diff"),
                    "verdict_auc_low": number(found, "auc_diff_ci_low"),
                    "verdict_auc_high": number(found, "auc_diff_ci_high"),
                    "verdict_runs": f"{found.get('n_seeds', '?')} vs {found.get('n_baseline', '?')}",
                    "verdict": found["verdict"]})
    return out


def read_table(path: Path, runs, *, variant: str, reference: str, reward_norm: bool) -> dict:
    """``--verdicts``' table for one reward setting, ``{env_name: row}``, checked against the runs' ratio."""
    try:
        table = read_verdict_rows(path, variant=variant, baseline=reference)
        ratio = groups.one_ratio(runs)
    except ValueError as error:
        raise SystemExit(f"training_signals: {error}") from None
    try:
        note = check_ratio(path, ratio)
    except ValueError as error:
        raise SystemExit(f"training_signals: --verdicts {path}: {error} (the runs here)") from None
    if note:
        print(f"training_signals: {note}", file=sys.stderr)
    return {env: row for (rn, env), row in table.items() if rn == reward_norm}


#: the colour of each verdict in signals.png
VERDICT_COLOURS = {"helps": "tab:green", "cannot be told apart": "tab:gray", "no interval": "tab:gray",
                   "hurts": "tab:red"}


def plot(rows, columns, path: Path, *, variant: str, reference: str) -> None:
    """One panel per column: each task's difference (``variant`` minus ``reference``) with its 95% interval,
    the tasks ordered and coloured by the AUC verdict."""
    order = {"helps": 0, "cannot be told apart": 1, "no interval": 1, "hurts": 2}
    rows = sorted(rows, key=lambda r: (order[verdict(r)], r["task"]))
    fig, axes = plt.subplots(1, len(columns), figsize=(3.2 * len(columns) + 1.6, 0.42 * len(rows) + 1.6),
                             sharey=True, squeeze=False)
    y = np.arange(len(rows))[::-1]
    for ax, column in zip(axes[0], columns):
        for yi, row in zip(y, rows):
            point, low, high = row[f"{column}_diff"], row[f"{column}_low"], row[f"{column}_high"]
            err = None if math.isnan(low) else [[point - low], [high - point]]
            ax.errorbar(point, yi, xerr=err, fmt="o", ms=4, capsize=2, color=VERDICT_COLOURS[verdict(row)])
        ax.axvline(0.0, color="black", lw=0.6)
        ax.set_title(column, fontsize=9)
        ax.tick_params(labelsize=8)
    def label(r):
        if "verdict_runs" in r:  # the verdict is another table's: name its runs too
            return f"{r['task']} (n={r['n']} vs {r['ref_n']}; {verdict(r)}, {r['verdict_runs'] or 'no'} runs)"
        return f"{r['task']} ({verdict(r)}, n={r['n']} vs {r['ref_n']})"

    axes[0][0].set_yticks(y, [label(r) for r in rows], fontsize=8)
    whose = "the verdict table's AUC verdict" if rows and "verdict_runs" in rows[0] else "AUC verdict"
    fig.suptitle(f"{variant} minus {reference}: mean over training per run, difference of the means [95% CI]; "
                 f"colour: {whose} (green helps, grey cannot be told apart, red hurts)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: the rows as signals.md's table (render.signals_markdown)
markdown = render.signals_markdown


def main(argv=None) -> None:
    args = parse_args(argv)
    reward_norm = args.reward_norm == "true"
    try:
        runs = groups.labelled([r for r in run_folders.load_runs(args.dirs) if r.reward_norm == reward_norm],
                               cell=args.by_cell)
    except ValueError as e:
        raise SystemExit(f"training_signals: {e}") from None
    rows = comparisons.column_differences([r for r in runs if r.variant == args.variant],
                                     [r for r in runs if r.variant == args.reference_variant], columns=args.columns)
    if not rows:
        raise SystemExit(f"training_signals: no task has complete runs of both {args.variant} and "
                         f"{args.reference_variant} (reward_norm={args.reward_norm})")
    if args.verdicts is not None:
        pair = [r for r in runs if r.variant in (args.variant, args.reference_variant)]
        rows = with_verdicts(rows, read_table(args.verdicts, pair, variant=args.variant,
                                              reference=args.reference_variant, reward_norm=reward_norm))
    args.out.mkdir(parents=True, exist_ok=True)
    tables.write_csv(rows, args.out / "signals.csv")
    text = markdown(rows, args.columns, args.variant, args.reference_variant,
                    verdicts=None if args.verdicts is None else str(args.verdicts))
    (args.out / "signals.md").write_text(text)
    if args.figure:
        plot(rows, args.columns, args.out / "signals.png", variant=args.variant, reference=args.reference_variant)
    print(text, end="")


if __name__ == "__main__":
    main()
