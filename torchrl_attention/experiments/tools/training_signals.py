"""What else differs between two variants, task by task: training signals beside the AUC difference.

Usage:
    python -m torchrl_attention.experiments training_signals docs/results/thesis9/runs --variant att_ppo \
        --reference-variant ppo --reward-norm true --out docs/results/thesis9/signals_rn_on \
        [--columns train/advantage_std train/entropy train/kl_approx train/clip_fraction] [--by-cell]

For every task with complete runs of both variants (same reward setting): the AUC difference
(``--variant`` minus ``--reference-variant``) and, for each column, each run's mean over training,
the two variants' means and their difference with its 95% bootstrap interval over runs (bold where
it excludes 0). Writes ``signals.md`` and ``signals.csv`` into ``--out``. With ``--by-cell`` a run's group is
the cell it was started with (``att_ppo_rn_residual``), not its variant, so two designs of one variant compare.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from torchrl_attention.experiments import comparisons, groups, render, run_folders, tables  # noqa: E402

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
    parser.add_argument("--out", type=Path, required=True)
    return parser.parse_args(argv)


#: the rows as signals.md's table (render.signals_markdown)
markdown = render.signals_markdown


def main(argv=None) -> None:
    args = parse_args(argv)
    reward_norm = args.reward_norm == "true"
    runs = [r for r in run_folders.load_runs(args.dirs) if r.reward_norm == reward_norm]
    if args.by_cell:
        runs = groups.by_cell(runs)
    rows = comparisons.column_differences([r for r in runs if r.variant == args.variant],
                                     [r for r in runs if r.variant == args.reference_variant], columns=args.columns)
    if not rows:
        raise SystemExit(f"training_signals: no task has complete runs of both {args.variant} and "
                         f"{args.reference_variant} (reward_norm={args.reward_norm})")
    args.out.mkdir(parents=True, exist_ok=True)
    tables.write_csv(rows, args.out / "signals.csv")
    text = markdown(rows, args.columns, args.variant, args.reference_variant)
    (args.out / "signals.md").write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
