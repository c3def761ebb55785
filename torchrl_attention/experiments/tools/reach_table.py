"""How soon a variant's mean curve reaches the reference's final return, task by task.

Usage:
    python -m torchrl_attention.experiments reach_table docs/results/thesis9/runs --variant att_ppo \
        --reference-variant ppo --out docs/results/thesis9/reach [--share 0.5] [--fraction 0.1] \
        [--metric train/episode_return] [--by-ratio] [--by-cell]

For every reward setting and task with complete runs of both variants: the reference's final return
(the mean over its runs of the last ``--fraction`` of the frames, as ``results.csv``'s ``final_mean``),
the frames at which each side's mean curve over its runs first reaches it (unsmoothed), the variant's
over the reference's (the share: 0.5 is twice as data-efficient), and how many of the variant's runs
reach it on their own curve within ``--share`` of the reference's frames. A line per reward setting
counts the tasks where the variant's mean curve does (``--share 0.5``: "ppo's final return in half
the frames or fewer"). Writes ``reach.md`` and ``reach.csv`` into
``--out``. ``--by-ratio`` names the variants with their ratio (``att_ppo@500``), ``--by-cell`` with
the cell a run was started with (``att_ppo_rn_reuse``).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from torchrl_attention.experiments import comparisons, groups, render, run_folders, tables  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="directories holding the run dirs (both variants)")
    parser.add_argument("--variant", default="att_ppo")
    parser.add_argument("--reference-variant", default="ppo")
    parser.add_argument("--metric", default="train/episode_return", help="metrics.csv column")
    parser.add_argument("--fraction", type=float, default=0.1, help="share of the frames averaged as final return")
    parser.add_argument("--share", type=float, default=0.5,
                        help="the share of the frames the reference's mean curve needs to reach its final return")
    parser.add_argument("--by-ratio", action="store_true", help="name variants with their ratio (ppo@500)")
    parser.add_argument("--by-cell", action="store_true",
                        help="group by the cell a run was started with (att_ppo_rn_reuse), not its variant")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    if not 0.0 < args.share <= 1.0:
        parser.error(f"--share must lie in (0, 1], got {args.share}")
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    try:
        runs = groups.labelled(run_folders.load_runs(args.dirs), cell=args.by_cell, ratio=args.by_ratio)
    except ValueError as e:
        raise SystemExit(f"reach_table: {e}") from None
    rows, sections = [], []
    for reward_norm in sorted({r.reward_norm for r in runs if r.reward_norm is not None}, reverse=True):
        mine = [r for r in runs if r.reward_norm == reward_norm]
        found = comparisons.reach([r for r in mine if r.variant == args.variant],
                                  [r for r in mine if r.variant == args.reference_variant],
                                  metric=args.metric, fraction=args.fraction, share=args.share)
        if not found:
            continue
        rows += [{"reward_norm": reward_norm, **row} for row in found]
        sections.append(f"## reward_norm {'on' if reward_norm else 'off'}\n\n" + render.reach_markdown(
            found, variant=args.variant, reference=args.reference_variant, share=args.share))
    if not rows:
        raise SystemExit(f"reach_table: no task has complete runs of both {args.variant} and "
                         f"{args.reference_variant}")
    args.out.mkdir(parents=True, exist_ok=True)
    tables.write_csv(rows, args.out / "reach.csv")
    text = (f"# When {args.variant}'s mean curve reaches {args.reference_variant}'s final return\n\n"
            f"`{args.metric}`; final return: the mean over the last {args.fraction:g} of the frames; a mean curve "
            f"over the runs of each side, unsmoothed, reaches a level at its first iteration at or above it; "
            f"share: {args.variant}'s frames over {args.reference_variant}'s.\n\n" + "\n".join(sections))
    (args.out / "reach.md").write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
