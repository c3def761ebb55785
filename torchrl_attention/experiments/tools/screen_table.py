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
  (:func:`~torchrl_attention.experiments.tables.compare_tasks`);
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

from torchrl_attention.experiments import render, run_folders, tables  # noqa: E402

CORNER_KEYS = ("beta_ret", "beta_critic")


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


def corner_of(run) -> tuple:
    """``((key, value), ...)`` of the temperatures a run's command line set, as floats: ``()`` for none."""
    overrides = run_folders.run_overrides(run.path)
    return tuple((k, float(overrides[k])) for k in CORNER_KEYS if k in overrides)


def design_of(run) -> str:
    """A run's design: its ``cell`` override without the ``att_ppo_rn_`` prefix, and its corner."""
    cell = run_folders.run_overrides(run.path).get("cell", run.variant)
    name = cell.removeprefix(f"{run.variant}_rn_").removeprefix(f"{run.variant}_raw_")
    corner = corner_of(run)
    return name + (" at " + ", ".join(f"{k} {v:g}" for k, v in corner) if corner else "")


def final_beta(runs, task: str, seeds: list[int]) -> float:
    """Mean over ``seeds`` of the last logged ``critic/beta`` of ``task``'s runs (NaN when not logged)."""
    values = []
    for r in runs:
        column = r.metrics.get("critic/beta")
        if r.env_name == task and r.seed in seeds and column is not None and np.isfinite(column).any():
            values.append(column[np.isfinite(column)][-1])
    return float(np.mean(values)) if values else float("nan")


def screen(sweep, reference, *, corners=(), baseline_variant: str = "ppo", metric: str,
           design: str | None = None) -> list[dict]:
    """One row per (design, task): the design against the baseline, the thesis's pair and its corner's run.

    Args:
        sweep: the screening's runs (one variant and reward setting).
        reference: runs holding the baseline variant and the sweep's variant at the thesis's temperatures.

    Keyword Args:
        corners: fixed-temperature runs of the sweep's variant (the temperature map).
        baseline_variant: the reference's variant the designs must beat.
        metric: the metrics.csv column scored.
        design: a name for every run of ``sweep`` (one design); default: :func:`design_of` each.

    Returns:
        dicts with ``design``, ``task``, ``seeds``, ``auc``, ``auc_se``, ``final_beta`` and, for each of
        ``vs_baseline``, ``vs_pair`` and (corner designs) ``vs_corner``: ``<side>_auc``,
        ``<side>_diff``, ``<side>_low``, ``<side>_high``, ``<side>_verdict``.
    """
    sweep = [r for r in sweep if r.status == run_folders.COMPLETE]
    (variant,), (reward_norm,) = {r.variant for r in sweep}, {r.reward_norm for r in sweep}
    same = lambda runs, v: [r for r in runs if r.variant == v and r.reward_norm == reward_norm]  # noqa: E731
    sides = {"vs_baseline": same(reference, baseline_variant), "vs_pair": same(reference, variant)}
    corner_runs = same(corners, variant)
    rows = []
    if design is not None and any(corner_of(r) for r in sweep):
        raise ValueError(f"design={design!r} names every run one design, but some runs start from a corner")
    name_of = design_of if design is None else (lambda run: design)
    for name in sorted({name_of(r) for r in sweep}):
        runs = [r for r in sweep if name_of(r) == name]
        corner = corner_of(runs[0])
        against = dict(sides)
        if corner:
            against["vs_corner"] = [r for r in corner_runs if corner_of(r) == corner]
        by_task = {}
        for side, ref in against.items():
            for c in tables.compare_tasks(runs, ref, metric=metric):
                by_task.setdefault(c["task"], {})[side] = c
        for task, found in sorted(by_task.items()):
            if "vs_baseline" not in found or "vs_pair" not in found:
                continue
            # every side on the same seeds: those the design shares with all its references
            seeds = sorted(set.intersection(*(set(map(int, c["seeds"].split())) for c in found.values())))
            if not seeds:
                continue
            keep = lambda runs_: [r for r in runs_ if r.seed in seeds]  # noqa: E731
            row = {"design": name, "task": task, "seeds": " ".join(map(str, seeds)), "auc": None, "auc_se": None}
            row.update({f"{side}_{k}": None for side in ("vs_baseline", "vs_pair", "vs_corner")
                        for k in ("auc", "diff", "low", "high", "verdict")})
            for side in found:
                (c,) = [c for c in tables.compare_tasks(keep(runs), keep(against[side]), metric=metric)
                        if c["task"] == task]
                row.update({"auc": c["auc"], "auc_se": c["auc_se"], f"{side}_auc": c["ref_auc"],
                            f"{side}_diff": c["auc_diff"], f"{side}_low": c["auc_diff_low"],
                            f"{side}_high": c["auc_diff_high"], f"{side}_verdict": c["verdict"]})
            row["final_beta"] = final_beta(runs, task, seeds)
            rows.append(row)
    return rows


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
            scores = [tables.run_scores(r, metric=metric)[1] for r in sweep if r.env_name == task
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
    sweep = run_folders.load_runs(args.dirs)
    rows = screen(sweep, run_folders.load_runs(args.reference), corners=run_folders.load_runs(args.corners)
                  if args.corners else [], baseline_variant=args.baseline_variant, metric=args.metric,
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
