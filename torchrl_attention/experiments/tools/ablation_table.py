"""Tabulate and plot an ablation: runs grouped by the overrides in which they differ.

Usage:
    python -m torchrl_attention.experiments ablation_table runs/abl [more dirs ...] --out docs/results/raw_reward_ablation
        [--metric train/episode_return] [--fraction 0.1]

Runs are found by walking the dirs for ``.hydra/config.yaml`` (complete runs only: a run still
going or crashed is listed, not scored). A cell is the set of command-line overrides
(``.hydra/overrides.yaml``) that not every run shares, seed and variant aside. Writes into
``--out``: ``ablation.md`` and ``ablation.csv`` (per cell and variant: final return and AUC,
mean ± SE over seeds, and the mean per-module gradient norms and Adam step ratios where
logged), ``ablation.png`` (one panel per variant, mean ± SE per cell), ``runs.csv``.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from torchrl_attention.experiments import ablations, groups, render, run_folders, stats, tables  # noqa: E402

EXTRA = ("train/grad_norm_actor", "train/grad_norm_critic", "train/adam_step_actor", "train/adam_step_critic")


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="directories holding run dirs")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--metric", default="train/episode_return", help="metrics.csv column scored")
    parser.add_argument("--fraction", type=float, default=0.1, help="share of the frames averaged as final return")
    return parser.parse_args(argv)


def main(argv=None) -> None:
    args = parse_args(argv)
    runs = run_folders.load_runs(args.dirs)
    try:  # an ablation's cells at two ratios would differ by more than their option
        groups.one_ratio(runs)
    except ValueError as e:
        raise SystemExit(f"ablation_table: {e}") from None
    done = [r for r in runs if r.status == run_folders.COMPLETE]
    cells = ablations.ablation_cells(done, [run_folders.run_overrides(r.path) for r in done])
    rows = ablations.summarise_cells(cells, metric=args.metric, fraction=args.fraction, extra=EXTRA)
    args.out.mkdir(parents=True, exist_ok=True)
    tables.write_csv(rows, args.out / "ablation.csv")
    tables.write_csv([{"path": os.path.relpath(r.path), "variant": r.variant, "seed": r.seed,
                        "status": r.status} for r in runs], args.out / "runs.csv")
    (args.out / "ablation.md").write_text(render.ablation_markdown(rows, runs, metric=args.metric,
                                                                  fraction=args.fraction, extra=EXTRA))

    variants = sorted({v for _, v in cells}, key=tables.variant_sort_key)
    fig, axes = plt.subplots(1, len(variants), figsize=(6 * len(variants), 4), squeeze=False)
    for ax, variant in zip(axes[0], variants):
        for (cell, v), members in cells.items():
            if v != variant:
                continue
            frames, values = stats.align_curves([r.metrics["frames"] for r in members],
                                                [r.metrics[args.metric] for r in members])
            mean, se, _ = stats.mean_se(values, axis=0)
            ax.plot(frames, mean, label=f"{cell} (n={len(members)})")
            ax.fill_between(frames, mean - np.nan_to_num(se), mean + np.nan_to_num(se), alpha=0.2)
        ax.set(title=variant, xlabel="frames", ylabel=args.metric)
        ax.legend(fontsize=7)
    fig.suptitle(f"{args.metric}: mean ± 1 standard error over seeds (n per cell in the legend), unsmoothed",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "ablation.png", dpi=110)
    print(f"{len(done)} complete runs of {len(runs)}; wrote {args.out}/ablation.md")


if __name__ == "__main__":
    main()
