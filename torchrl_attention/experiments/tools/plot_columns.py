"""Plot metrics.csv columns of individual runs, one panel per column, one line per run (a diagnosis figure).

Usage:
    python -m torchrl_attention.experiments plot_columns docs/results/ip_spread/runs --columns train/episode_return train/entropy \
        train/spread_signal --out docs/results/ip_spread/columns.png [--smooth 3]

Each run is drawn in its variant's colour (solid for its first seed, then dashed and dotted), its label
``variant seed``; the title says how many runs of each variant. ``--by cell`` groups, colours and labels
the runs by the ``cell`` they were started with instead (their variant if none), to tell designs of one
variant apart. Runs of several update-to-data ratios are told apart too: where the runs drawn mix
``frames_per_batch`` values, each group's name gains ``@<frames per batch>``. ``--smooth k`` draws the running mean over
``k`` rows (empty cells skipped). Prints, per run and column, the mean over the rows after ``--after``
frames (default 0: all rows).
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

from torchrl_attention.experiments import run_folders, tables  # noqa: E402
from torchrl_attention.experiments.groups import group_by  # noqa: E402
from torchrl_attention.experiments.formats import number  # noqa: E402

COLOURS = {"ppo": "tab:blue", "att_critic": "tab:green", "att_ppo": "tab:orange"}
OTHER_COLOURS = ("tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
STYLES = ("-", "--", ":", "-.")


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="directories holding run dirs")
    parser.add_argument("--columns", nargs="+", required=True, help="metrics.csv columns, one panel each")
    parser.add_argument("--smooth", type=int, default=1, help="running mean over this many rows")
    parser.add_argument("--after", type=float, default=0.0, help="the printed means use rows after these frames")
    parser.add_argument("--out", type=Path, required=True, help="the PNG file")
    parser.add_argument("--by", choices=("variant", "cell"), default="variant",
                        help="group runs by their variant or by the cell they were started with")
    return parser.parse_args(argv)


def group_of(run, by: str = "variant", *, ratio: bool = False) -> str:
    """A run's group: its variant, or (``by="cell"``) the cell it was started with
    (:func:`~torchrl_attention.experiments.run_folders.cell_of`: its variant if it has none).

    Args:
        run (Run): the run.
        by (str): ``"variant"`` or ``"cell"``.

    Keyword Args:
        ratio (bool): add ``@<frames per batch>`` to the name.

    Returns:
        str: the group's name.

    Examples:
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> run = Run(Path("/nowhere"), "A-v5", "att_ppo", 0, True, 100_000, 500)
        >>> group_of(run), group_of(run, "cell"), group_of(run, ratio=True)
        ('att_ppo', 'att_ppo', 'att_ppo@500')
    """
    name = run_folders.cell_of(run) if by == "cell" else run.variant
    return f"{name}@{run.frames_per_batch}" if ratio else name


def smooth(values: np.ndarray, k: int) -> np.ndarray:
    """Running mean over the last ``k`` finite values (NaN rows stay NaN).

    Args:
        values (np.ndarray): 1-D, a column over rows.
        k (int): the window, >= 1.

    Returns:
        np.ndarray: the running means, float64, the shape of ``values``.

    Examples:
        >>> smooth(np.array([1.0, np.nan, 3.0, 5.0]), 2).tolist()
        [1.0, nan, 2.0, 4.0]
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    out = np.full(values.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(values))
    for n, i in enumerate(finite):
        out[i] = values[finite[max(0, n - k + 1):n + 1]].mean()
    return out


def column_means(runs, columns, *, after: float, by: str = "variant", ratio: bool = False) -> list[dict]:
    """Per run: ``variant`` (its group, :func:`group_of`), ``seed`` and each column's mean over its finite
    rows after ``after`` frames.

    Args:
        runs (sequence of Run): the runs.
        columns (sequence of str): metrics.csv columns.

    Keyword Args:
        after (float): only rows with more frames count.
        by (str), ratio (bool): as :func:`group_of`'s.

    Returns:
        list of dict: one per run (``NaN`` for a column it lacks or never logged after ``after``).

    Examples:
        >>> from torchrl_attention.experiments.run_folders import Run
        >>> run = Run(Path("/nowhere"), "A-v5", "ppo", 0, True, metrics={
        ...     "frames": np.array([10.0, 20.0, 30.0]), "m": np.array([1.0, np.nan, 3.0])})
        >>> column_means([run], ["m", "x"], after=5.0)
        [{'variant': 'ppo', 'seed': 0, 'm': 2.0, 'x': nan}]
    """
    rows = []
    for run in runs:
        keep = run.metrics["frames"] > after
        row = {"variant": group_of(run, by, ratio=ratio), "seed": run.seed}
        for c in columns:
            values = run.metrics.get(c, np.full(keep.shape, np.nan))[keep]
            row[c] = float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")
        rows.append(row)
    return rows


def main(argv=None) -> None:
    args = parse_args(argv)
    runs = [r for r in run_folders.load_runs(args.dirs) if r.status == run_folders.COMPLETE]
    if not runs:
        raise SystemExit("plot_columns: no complete run")
    missing = [c for c in args.columns if not any(c in r.metrics for r in runs)]
    if missing:
        raise SystemExit(f"plot_columns: no run has the column(s) {missing}")
    ratio = len({r.frames_per_batch for r in runs}) > 1  # runs of several ratios: tell them apart by name
    runs.sort(key=lambda r: (tables.variant_sort_key(r.variant), group_of(r, args.by), r.frames_per_batch or 0,
                             r.seed))
    groups = group_by(runs, key=lambda r: group_of(r, args.by, ratio=ratio))  # in the order first seen, runs in order
    colours = {}
    for group, members in groups.items():  # a group's colour: its own, its variant's, or the first free
        taken = set(colours.values())
        colours[group] = COLOURS.get(group) or next(
            (c for c in (COLOURS.get(members[0].variant), *OTHER_COLOURS) if c and c not in taken), "tab:gray")
    fig, axes = plt.subplots(1, len(args.columns), figsize=(4.4 * len(args.columns), 3.4), squeeze=False)
    for run in runs:
        group = group_of(run, args.by, ratio=ratio)
        style = STYLES[groups[group].index(run) % len(STYLES)]  # solid for its first run, then dashed, dotted
        for ax, c in zip(axes[0], args.columns):
            if c in run.metrics:
                ax.plot(run.metrics["frames"], smooth(run.metrics[c], args.smooth), style,
                        color=colours[group], label=f"{group} {run.seed}", linewidth=1.2)
    for ax, c in zip(axes[0], args.columns):
        ax.set_title(c + (f" (mean of {args.smooth} rows)" if args.smooth > 1 else ""), fontsize="small")
        ax.set_xlabel("frames")
    axes[0][0].legend(loc="best", fontsize="x-small")
    fig.suptitle(", ".join(f"{g}: {len(m)} run{'s' if len(m) > 1 else ''}" for g, m in groups.items()), fontsize="small")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(f"| {args.by} | seed | {' | '.join(args.columns)} |")
    print("|---|---|" + "---:|" * len(args.columns))
    for row in column_means(runs, args.columns, after=args.after, by=args.by, ratio=ratio):
        print(f"| {row['variant']} | {row['seed']} | " + " | ".join(number(row[c], digits=4, whole_from=math.inf) for c in args.columns) + " |")


if __name__ == "__main__":
    main()
