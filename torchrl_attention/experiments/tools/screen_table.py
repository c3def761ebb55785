"""The temperature designs' screening table: each design against ppo and the thesis's pair.

Usage:
    python -m torchrl_attention.experiments screen_table docs/results/temperature_screen/runs --reference docs/results/thesis9/runs \
        --corners docs/results/temperatures/runs --out docs/results/temperature_screen

The sweep's runs (``experiment=temperature_screen``, complete runs only) are grouped into designs by the
``cell`` they were started with and by any ``beta_ret``/``beta_critic`` given on the command line (the
corners). For every design and task, on the seeds both sides have:

- its AUC (mean training return: data efficiency), mean ± SE;
- its difference with the reference's ppo and with its att_ppo at the thesis's temperatures (same task,
  variant and reward setting as the sweep's), with 95% bootstrap intervals and verdicts
  (:func:`~torchrl_attention.experiments.comparisons.compare_tasks`);
- the critic's temperature at the end (``critic/beta`` of the last row, mean over seeds).

``--design NAME`` counts every run of the dirs as one design instead (runs of two cells that compute the
same, e.g. a memory option that never acts on tasks without terminations; no corners).

A corner design is also compared with the fixed-temperature run of the same corner (``--corners``: the
temperature map's runs, told apart by their ``beta_ret``/``beta_critic`` overrides): did choosing the
temperature from the data recover what fixing it there lost? Writes ``screen.md``, ``screen.csv`` and
``screen.png`` (per task: each design's AUC per seed and mean, ppo's and the thesis pair's means on the
seeds of the task's design with the most).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from torchrl_attention.experiments import comparisons, groups, render, run_folders, tables  # noqa: E402
from torchrl_attention.experiments.scores import run_scores  # noqa: E402

def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="directories holding the screening's run dirs")
    parser.add_argument("--reference", nargs="+", type=Path, required=True,
                        help="runs of ppo and of att_ppo at the thesis's temperatures (thesis9)")
    parser.add_argument("--corners", nargs="*", type=Path, default=[],
                        help="fixed-temperature runs at the corners (the temperature map), told apart by their "
                             "beta_ret/beta_critic overrides")
    parser.add_argument("--baseline-variant", default="ppo")
    parser.add_argument("--metric", default="train/episode_return")
    parser.add_argument("--design", default=None,
                        help="count every run of the dirs as this one design, whatever its cell (e.g. one design's "
                             "runs from two cells that compute the same runs); default: by cell and corner")
    parser.add_argument("--out", type=Path, required=True)
    return parser.parse_args(argv)


#: the screening's rows (comparisons.screen) and what it reads of a run
screen, corner_of, design_of, final_beta = (comparisons.screen, comparisons.corner_of, comparisons.design_of,
                                           comparisons.final_beta)


#: the verdict counts per design, and the rows as screen.md (render.tally, render.screen_markdown)
tally, markdown = render.tally, render.screen_markdown


def _short(design: str) -> str:
    """``learned at beta_ret 10, beta_critic 3`` -> ``learned @ 10/3`` (a tick label)."""
    name, _, corner = design.partition(" at ")
    if not corner:
        return name
    return f"{name} @ " + "/".join(part.split()[-1] for part in corner.split(", "))


def plot(rows, sweep, *, metric: str, path, design: str | None = None) -> None:
    """Per task: each design's AUC per seed (dots) and mean (a bar across them), ppo's and the pair's means."""
    tasks = sorted({r["task"] for r in rows})
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.4 * len(tasks), 4.0), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        here = sorted((r for r in rows if r["task"] == task), key=lambda r: r["design"])
        for x, row in enumerate(here):
            seeds = {int(s) for s in row["seeds"].split()}
            scores = [run_scores(r, metric=metric)[1] for r in sweep if r.env_name == task
                      and r.seed in seeds and r.status == run_folders.COMPLETE
                      and (design or design_of(r)) == row["design"]]
            ax.plot([x] * len(scores), scores, "o", color="tab:orange", markersize=4, alpha=0.8)
            ax.plot([x - 0.3, x + 0.3], [np.mean(scores)] * 2, color="k", linewidth=2)
        most = max(here, key=lambda r: len(r["seeds"].split()))
        n = len(most["seeds"].split())
        ax.axhline(most["vs_baseline_auc"], color="tab:blue", label=f"ppo ({n} seeds)")
        ax.axhline(most["vs_pair_auc"], color="tab:green", linestyle="--", label=f"thesis pair ({n} seeds)")
        ax.set_xticks(range(len(here)), [_short(r["design"]) for r in here], rotation=45, ha="right", fontsize="small")
        ax.set_title(task, fontsize="small")
        ax.legend(loc="best", fontsize="x-small")
    axes[0][0].set_ylabel(f"AUC of {metric}\n(dots: seeds, bar: mean)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    args = parse_args(argv)
    sweep, reference = run_folders.load_runs(args.dirs), run_folders.load_runs(args.reference)
    corners = run_folders.load_runs(args.corners) if args.corners else []
    try:  # a design against references at another ratio, or pooled over two: not one setting
        groups.one_ratio([*sweep, *reference, *corners])
    except ValueError as e:
        raise SystemExit(f"screen_table: {e}") from None
    rows = screen(sweep, reference, corners=corners, baseline_variant=args.baseline_variant, metric=args.metric,
                  design=args.design)
    if not rows:
        raise SystemExit("screen_table: no design has complete runs on seeds the references have")
    args.out.mkdir(parents=True, exist_ok=True)
    tables.write_csv(rows, args.out / "screen.csv")
    text = markdown(rows, baseline=args.baseline_variant)
    (args.out / "screen.md").write_text(text)
    plot(rows, sweep, metric=args.metric, path=args.out / "screen.png", design=args.design)
    print(text, end="")


if __name__ == "__main__":
    main()
