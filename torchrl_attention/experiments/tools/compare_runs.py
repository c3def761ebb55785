"""Compare a sweep's runs with reference runs of the same variant, task by task (a learning check).

``--paired``: both sides ran the same seeds as pairs (same seed, two settings of one variant); the
difference's interval is then a bootstrap of the per-seed differences, and ``compare.csv`` gives the
AUC difference as a share of the reference's mean AUC (``auc_diff_share``).

Usage:
    python -m torchrl_attention.experiments compare_runs multirun/memory_sample --reference docs/results/thesis9/runs \
        --variant att_ppo --reward-norm true --out docs/results/memory_sample [--label memory_sample=1500]

For every task the sweep has (complete runs only), the reference's runs of the same task, variant
and reward_norm setting, on the same seeds: each side's AUC (mean return over training) and final
return (mean over the last 10% of frames), mean ± SE over seeds; the reference's 95% bootstrap
interval of its mean AUC, and whether the sweep's mean lies in it; and the difference of the
means (sweep − reference) with its 95% bootstrap interval and verdict. Writes ``compare.md``,
``compare.csv`` and ``compare.png`` (one panel per task: both sides' mean learning curve ± one
standard error over the shared seeds) into ``--out``.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from torchrl_attention.experiments import comparisons, groups, render, run_folders, tables  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="directories holding the sweep's run dirs")
    parser.add_argument("--reference", nargs="+", type=Path, required=True, help="directories of reference runs")
    parser.add_argument("--variant", default="att_ppo")
    parser.add_argument("--reward-norm", choices=("true", "false"), default="true")
    parser.add_argument("--label", default="sweep", help="name of the sweep's column")
    parser.add_argument("--reference-label", default="reference", help="name of the reference's column")
    parser.add_argument("--metric", default="train/episode_return")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--paired", action="store_true",
                        help="the two sides ran the same seeds as pairs: a paired bootstrap of the per-seed differences")
    return parser.parse_args(argv)


#: one row per task of the sweep against the reference on their shared seeds (comparisons.compare_tasks)
compare = comparisons.compare_tasks


#: the rows as compare.md's table (render.compare_markdown)
markdown = render.compare_markdown


def plot(sweep, reference, rows, *, metric: str, label: str, reference_label: str, path) -> None:
    """One panel per compared task: each side's mean curve ± SE over the seeds both have."""
    fig, axes = plt.subplots(1, len(rows), figsize=(4.2 * len(rows), 3.4), squeeze=False)
    for ax, row in zip(axes[0], rows):
        seeds = {int(s) for s in row["seeds"].split()}
        for runs, name, colour in ((reference, reference_label, "tab:blue"), (sweep, label, "tab:orange")):
            used = [r for r in runs if r.env_name == row["task"] and r.seed in seeds
                    and r.status == run_folders.COMPLETE]
            ((frames, mean, se, _),) = tables.group_curves(used, metric=metric).values()
            ax.plot(frames, mean, color=colour, label=name)
            ax.fill_between(frames, mean - se, mean + se, color=colour, alpha=0.25, linewidth=0)
        ax.set_title(f"{row['task']} ({len(seeds)} seeds)")
        ax.set_xlabel("frames")
    axes[0][0].set_ylabel(f"{metric}, mean ± SE")
    axes[0][0].legend(loc="best", fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    args = parse_args(argv)
    reward_norm = args.reward_norm == "true"
    keep = lambda runs: [r for r in runs if r.variant == args.variant and r.reward_norm == reward_norm]  # noqa: E731
    try:  # a side's runs of two ratios are not seeds of one setting: refused, not pooled
        sweep, reference = (groups.labelled(keep(run_folders.load_runs(d))) for d in (args.dirs, args.reference))
    except ValueError as e:
        raise SystemExit(f"compare_runs: {e}") from None
    rows = compare(sweep, reference, metric=args.metric, paired=args.paired)
    if not rows:
        raise SystemExit("compare_runs: no task has complete runs on both sides with the same seeds")
    args.out.mkdir(parents=True, exist_ok=True)
    tables.write_csv(rows, args.out / "compare.csv")
    text = markdown(rows, args.label, args.reference_label)
    (args.out / "compare.md").write_text(text)
    plot(sweep, reference, rows, metric=args.metric, label=args.label,
         reference_label=args.reference_label, path=args.out / "compare.png")
    print(text, end="")


if __name__ == "__main__":
    main()
