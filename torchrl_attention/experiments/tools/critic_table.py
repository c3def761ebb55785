"""Which critic predicts better, held out: the attention critic against the MLP in runs with a shadow critic.

Usage:
    python -m torchrl_attention.experiments critic_table multirun/critic_shadow --out docs/results/critic_shadow \
        [--frames 20000 60000] [--verdicts 500=docs/results/ratio_screen/verdict_500/results.csv ...]

For runs trained with ``shadow_critic=true`` (``experiment=critic_shadow``), per reward setting, task and
variant at its update-to-data ratio (``ppo@500``: 500 frames per iteration): both critics' held-out explained
variance over the iterations in the frame window, against the Monte Carlo returns of the episodes that
terminate in the batch and against the run's value targets, and the gap (attention minus MLP) with its 95%
bootstrap interval over seeds (:mod:`torchrl_attention.experiments.critics`). Writes ``critic_gaps.csv``,
``critic_gaps.md`` and ``critic_gaps.png`` (the gap against the Monte Carlo returns over each whole run,
mean over seeds, one panel per task) into ``--out``; with ``--verdicts``, the table's last column is
att_ppo's verdict against ppo at each ratio, from the verdict runs' ``results.csv`` (refused where the
``runs.csv`` beside it lists runs made at another ratio; a note where it cannot be checked). The last section and
``attention_worse.csv`` say where the attention critic predicts worse than the MLP on targets that do
not favour it, by more than ``--worse-by`` (:func:`~torchrl_attention.experiments.critics.attention_worse`).
Complete runs only; a run without the shadow's columns is refused by name.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from torchrl_attention.experiments import critics, groups, run_folders, tables  # noqa: E402
from torchrl_attention.experiments.formats import on_off  # noqa: E402
from torchrl_attention.experiments.render.critics import (  # noqa: E402
    attention_worse_markdown,
    critic_gaps_markdown,
    verdict_text,
)
from torchrl_attention.experiments.verdict_tables import check_ratio, read_verdict_rows  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="directories holding the run dirs")
    parser.add_argument("--frames", nargs=2, type=float, default=list(critics.DEFAULT_FRAMES),
                        metavar=("LOW", "HIGH"), help="the frames of the iterations compared (both included)")
    parser.add_argument("--verdicts", nargs="+", default=[], metavar="FRAMES_PER_BATCH=RESULTS_CSV",
                        help="a verdict table's results.csv per ratio (500=docs/results/ratio_screen/verdict_500/"
                             "results.csv): att_ppo against ppo there, in a last column")
    parser.add_argument("--worse-by", type=float, default=0.01,
                        help="how far below 0 a gap must be for the attention critic to predict worse (default 0.01)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    if not args.worse_by >= 0:
        parser.error(f"--worse-by must be >= 0, got {args.worse_by}")
    return args


def read_verdicts(specs) -> dict | None:
    """``["500=results.csv", ...]`` to ``{(reward_norm, env_name, 500): text}`` for att_ppo's rows against ppo.

    Args:
        specs (list of str): ``FRAMES_PER_BATCH=PATH`` each; empty: no verdicts (None).

    Returns:
        dict or None: the cells of :func:`~torchrl_attention.experiments.render.critics.verdict_text`.
    """
    if not specs:
        return None
    verdicts = {}
    for spec in specs:
        ratio, sep, path = spec.partition("=")
        if not sep or not ratio.isdigit():
            raise SystemExit(f"critic_table: --verdicts takes FRAMES_PER_BATCH=RESULTS_CSV, got {spec!r}")
        try:
            rows = read_verdict_rows(path)
        except ValueError as error:
            raise SystemExit(f"critic_table: {error}") from None
        try:
            note = check_ratio(path, int(ratio))
        except ValueError as error:
            raise SystemExit(f"critic_table: --verdicts {spec}: {error}") from None
        if note:
            print(f"critic_table: {note}", file=sys.stderr)
        verdicts.update({(rn, env, int(ratio)): verdict_text(row) for (rn, env), row in rows.items()})
    return verdicts


def break_gaps(grid, values):
    """``grid`` and ``values`` with a NaN put in wherever the grid skips iterations, so that a line drawn
    through them stops there instead of bridging the stretch where no episode terminated.

    Examples:
        >>> grid, values = break_gaps(np.array([1.0, 2.0, 3.0, 7.0, 8.0]), np.array([0.1, 0.2, 0.3, 0.7, 0.8]))
        >>> grid.tolist()[:5], values.tolist()[3:]
        ([1.0, 2.0, 3.0, nan, 7.0], [nan, 0.7, 0.8])
    """
    grid, values = np.asarray(grid, dtype=float), np.asarray(values, dtype=float)
    if grid.size < 3:
        return grid, values
    steps = np.diff(grid)
    breaks = np.flatnonzero(steps > 1.5 * np.median(steps)) + 1
    return np.insert(grid, breaks, np.nan), np.insert(values, breaks, np.nan)


def plot(runs, path: Path, *, frames, columns: int = 3) -> None:
    """The gap against the Monte Carlo returns over each whole run, one panel per (reward setting, task)."""
    curves = critics.gap_curves(runs, suffix="_mc")
    panels = sorted({(rn, env) for rn, env, _ in curves}, key=lambda p: (not p[0], p[1]))
    rows = -(-len(panels) // columns)
    width = min(columns, len(panels))
    fig, axes = plt.subplots(rows, width, figsize=(max(4.6 * width, 7.5), 3.3 * rows + 0.6), squeeze=False)
    for ax, (rn, env) in zip(axes.flat, panels):
        drawn = 0
        for (k_rn, k_env, variant), (grid, gap, n) in curves.items():
            if (k_rn, k_env) == (rn, env) and grid.size:  # no points where no episode terminates
                ax.plot(*break_gaps(grid, gap), label=f"{variant} run (n={int(n.max())})", lw=1.2, marker=".", ms=2.5)
                drawn += 1
        if not drawn:
            ax.text(0.5, 0.5, "no episode terminates:\nno Monte Carlo returns", ha="center", va="center",
                    transform=ax.transAxes, fontsize=9)
        ax.axhline(0.0, color="black", lw=0.6)
        ax.axvspan(*frames, color="grey", alpha=0.12, lw=0)
        ax.set_ylim(max(ax.get_ylim()[0], -1.0), min(ax.get_ylim()[1], 1.0))
        ax.set_title(f"{env}, reward_norm {on_off(rn)}", fontsize=10)
        ax.set_xlabel("frames")
        ax.set_ylabel("attention − MLP explained variance")
        if drawn:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle("Held-out explained variance, Monte Carlo returns: attention critic minus MLP\n"
                 "mean over seeds (n per line), clipped to [-1, 1]; shaded: the table's window", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    args = parse_args(argv)
    frames = tuple(args.frames)
    runs = [r for r in run_folders.load_runs(args.dirs) if r.status == run_folders.COMPLETE]
    if not runs:
        raise SystemExit(f"critic_table: no complete runs under {', '.join(map(str, args.dirs))}")
    runs = groups.by_ratio(runs)  # each update-to-data ratio its own group: ppo@2000, ppo@500
    try:
        rows = [row for suffix in critics.TARGETS for row in critics.critic_gaps(runs, frames=frames, suffix=suffix)]
    except ValueError as error:
        raise SystemExit(f"critic_table: {error}") from None
    worse = critics.attention_worse(rows, margin=args.worse_by)
    args.out.mkdir(parents=True, exist_ok=True)
    tables.write_csv(rows, args.out / "critic_gaps.csv")
    tables.write_csv([{**f, "gaps": " ".join(f"{v}={g!r}" for v, g in f["gaps"].items())} for f in worse],
                     args.out / "attention_worse.csv")
    text = (f"# The two critics, held out ({len(runs)} runs)\n\n"
            + critic_gaps_markdown(rows, frames=frames, verdicts=read_verdicts(args.verdicts)) + "\n"
            + attention_worse_markdown(worse, margin=args.worse_by))
    (args.out / "critic_gaps.md").write_text(text)
    plot(runs, args.out / "critic_gaps.png", frames=frames)
    print(text, end="")


if __name__ == "__main__":
    main()
