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
designs of one variant compare.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from torchrl_attention.experiments import comparisons, groups, render, run_folders, scores, tables  # noqa: E402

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
    parser.add_argument("--out", type=Path, required=True)
    return parser.parse_args(argv)


def verdict(row: dict) -> str:
    """The row's AUC verdict (:func:`~torchrl_attention.experiments.scores.verdict` of its interval).

    Examples:
        >>> verdict({"auc_low": 1.0, "auc_high": 3.0}), verdict({"auc_low": -1.0, "auc_high": 3.0})
        ('helps', 'cannot be told apart')
    """
    return scores.verdict(row["auc_low"], row["auc_high"])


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
    axes[0][0].set_yticks(y, [f"{r['task']} ({verdict(r)}, n={r['n']} vs {r['ref_n']})" for r in rows], fontsize=8)
    fig.suptitle(f"{variant} minus {reference}: mean over training per run, difference of the means [95% CI]; "
                 f"colour: AUC verdict (green helps, grey cannot be told apart, red hurts)", fontsize=9)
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
    args.out.mkdir(parents=True, exist_ok=True)
    tables.write_csv(rows, args.out / "signals.csv")
    text = markdown(rows, args.columns, args.variant, args.reference_variant)
    (args.out / "signals.md").write_text(text)
    if args.figure:
        plot(rows, args.columns, args.out / "signals.png", variant=args.variant, reference=args.reference_variant)
    print(text, end="")


if __name__ == "__main__":
    main()
