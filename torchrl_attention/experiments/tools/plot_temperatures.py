"""Draw a temperature map (default: ``experiment=temperatures``'): AUC over beta_ret x beta_critic.

Usage:
    python -m torchrl_attention.experiments plot_temperatures multirun/temperatures [more sweep dirs ...]
        --baseline-runs multirun/thesis9 [--out DIR] [--metric train/episode_return] [--fraction 0.1]
        [--env-name InvertedDoublePendulum-v5] [--variant att_ppo] [--reward-norm true]
        [--beta-ret 10 30 100 300 1000] [--beta-critic 3 10 30] [--seeds 0 1 2]

Runs are found by walking the sweep dirs for ``.hydra/config.yaml`` and placed by their config
(``--variant`` on ``--env-name`` with ``--reward-norm``, by default ``experiment=temperatures``'
``att_ppo`` on ``InvertedDoublePendulum-v5`` with reward_norm on; ``ret_temperature.beta`` and
``critic_temperature.beta``, or the top-level ``beta_ret`` and ``beta_critic`` in runs made before;
``seed``), never by directory names; only complete runs are used. The
baseline is the complete ``ppo`` runs on the same task and reward setting found under
``--baseline-runs``. Writes into ``--out`` (default: the first sweep dir):

- ``temperatures.png``: a heat map of the mean AUC, rows beta_critic, columns beta_ret, each
  cell annotated "mean ± SE (n=k)", hatched and labelled "missing" where no run is complete;
  the title counts the complete runs and gives the ppo baseline's AUC (mean ± SE, seeds). Where
  the baseline lies within the map's range the colours diverge from it (white at the baseline,
  red below, blue above) and a black line marks it on the colour bar; otherwise one sequential
  scale (viridis) spans the cells;
- ``temperatures.md``: a header "k of 45 runs complete" (the default grid's 45), the AUC and final-return grids, the
  baseline, each cell's AUC minus the baseline's with a 95% bootstrap interval and its verdict
  (helps, hurts, cannot be told apart), and notes listing every missing (cell, seed) pair and
  every run left out;
- ``temperatures.csv``: one row per cell, with its difference to the baseline (and one row for
  the baseline).

Definitions are in the docstring of ``torchrl_attention/experiments/grid_map.py``.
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
from matplotlib.colors import Normalize, TwoSlopeNorm  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from torchrl_attention.experiments import grid_map, groups, render, run_folders, tables  # noqa: E402
from torchrl_attention.experiments.formats import axis, on_off  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dirs", nargs="+", type=Path, help="directories holding the temperatures runs")
    parser.add_argument("--baseline-runs", type=Path, required=True,
                        help="a directory holding ppo runs on the task with the same reward setting")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: the first sweep dir)")
    parser.add_argument("--metric", default="train/episode_return", help="metrics.csv column to analyse")
    parser.add_argument("--fraction", type=float, default=0.1, help="share of the frames averaged as final return")
    preset = grid_map.TEMPERATURES
    parser.add_argument("--env-name", default=preset["env_name"], help="the task the map is of")
    parser.add_argument("--variant", default=preset["variant"], help="the variant the map is of")
    parser.add_argument("--reward-norm", choices=("true", "false"), default=str(preset["reward_norm"]).lower())
    parser.add_argument("--beta-ret", nargs="+", type=float, default=list(grid_map.BETA_RET), help="the map's columns")
    parser.add_argument("--beta-critic", nargs="+", type=float, default=list(grid_map.BETA_CRITIC),
                        help="the map's rows")
    parser.add_argument("--seeds", nargs="+", type=int, default=list(grid_map.SEEDS), help="every cell's seeds")
    return parser.parse_args(argv)


def colour_scale(mean: np.ndarray, baseline_auc) -> tuple:
    """The heat map's colour map and norm: diverging around the baseline where the cells' range holds it.

    Args:
        mean (np.ndarray): the cells' mean AUC (``NaN``: a cell without runs).
        baseline_auc (float or None): the baseline's mean AUC.

    Returns:
        (cmap, norm, diverging): ``RdBu`` with a ``TwoSlopeNorm`` centred on ``baseline_auc`` (so it
        maps to 0.5, white) when ``min(mean) < baseline_auc < max(mean)``; else ``viridis`` with a
        linear norm over the finite cells. Missing cells (``NaN``) are drawn white either way.

    Examples:
        >>> cmap, norm, diverging = colour_scale(np.array([[1.0, 3.0, np.nan]]), 2.0)
        >>> cmap.name, float(norm(2.0)), diverging
        ('RdBu', 0.5, True)
        >>> colour_scale(np.array([[1.0, 3.0]]), 5.0)[0].name
        'viridis'
    """
    finite = np.isfinite(mean)
    low, high = (float(np.min(mean[finite])), float(np.max(mean[finite]))) if finite.any() else (0.0, 1.0)
    if baseline_auc is not None and low < baseline_auc < high:
        return plt.get_cmap("RdBu").with_extremes(bad="white"), TwoSlopeNorm(baseline_auc, low, high), True
    return (plt.get_cmap("viridis").with_extremes(bad="white"),
            Normalize(low, high if high > low else low + 1), False)


def plot(grid, caption: str, *, baseline_auc, metric: str, path: Path) -> None:
    mean, se, n = grid.matrix("auc_mean"), grid.matrix("auc_se"), grid.matrix("n_seeds")
    fig, ax = plt.subplots(figsize=(1.8 * len(grid.beta_ret) + 2.5, 1.1 * len(grid.beta_critic) + 2.2))
    cmap, norm, diverging = colour_scale(mean, baseline_auc)
    image = ax.imshow(np.ma.masked_invalid(mean), cmap=cmap, norm=norm, aspect="auto", origin="lower")
    for i in range(len(grid.beta_critic)):
        for j in range(len(grid.beta_ret)):
            if n[i, j] == 0:
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="//", edgecolor="0.6",
                                       linewidth=0))
            shade = float(norm(mean[i, j])) if n[i, j] > 0 else 0.5
            light = abs(shade - 0.5) < 0.3 if diverging else shade > 0.6  # where black text reads better
            ax.text(j, i, render.cell_label(mean[i, j], se[i, j], int(n[i, j])), ha="center", va="center",
                    fontsize="small", color="black" if n[i, j] == 0 or light else "white")
    ax.set_xticks(range(len(grid.beta_ret)), [axis(b) for b in grid.beta_ret])
    ax.set_yticks(range(len(grid.beta_critic)), [axis(b) for b in grid.beta_critic])
    ax.set_xlabel("beta_ret (attention-GAE)")
    ax.set_ylabel("beta_critic (attention critic)")
    bar = fig.colorbar(image, ax=ax, label=f"AUC of {metric}")
    if diverging:
        bar.ax.axhline(baseline_auc, color="black", linewidth=2)
    rn = on_off(grid.reward_norm)
    ax.set_title(f"{grid.variant}, {grid.env_name}, reward_norm {rn}: AUC (mean ± SE over seeds)\n"
                 f"{grid.complete} of {grid.expected} runs complete; {caption}"
                 + ("\nwhite (black line on the colour bar): the baseline's AUC; blue above it, red below"
                    if diverging else ""), fontsize="medium")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> None:
    args = parse_args(argv)
    out = args.out if args.out is not None else args.sweep_dirs[0]
    out.mkdir(parents=True, exist_ok=True)

    # the grid's runs and the baseline's
    runs = run_folders.load_runs(args.sweep_dirs, progress=True)
    grid = grid_map.temperature_grid(runs, metric=args.metric, fraction=args.fraction, beta_ret=args.beta_ret,
                                     beta_critic=args.beta_critic, seeds=args.seeds, env_name=args.env_name,
                                     variant=args.variant, reward_norm=args.reward_norm == "true")
    baseline_runs = run_folders.load_runs([args.baseline_runs], progress=True)
    try:  # the map's cells and its baseline at one update-to-data ratio
        groups.one_ratio([*runs, *baseline_runs])
    except ValueError as e:
        raise SystemExit(f"plot_temperatures: {e}") from None
    baseline, baseline_notes = grid_map.baseline_scores(baseline_runs, metric=args.metric,
                                                         fraction=args.fraction, env_name=grid.env_name,
                                                         reward_norm=grid.reward_norm)
    source = str(args.baseline_runs)  # as given on the command line
    caption = render.baseline_caption(baseline, source=source)
    print(f"found {len(runs)} runs, {grid.complete} of {grid.expected} runs of the grid complete; {caption}")

    # figure and files
    plot(grid, caption, baseline_auc=baseline["auc_mean"] if baseline else None, metric=args.metric,
         path=out / "temperatures.png")
    differences = grid_map.cell_differences(grid, baseline)
    rows = [{"variant": grid.variant, **row, **diff} for row, diff in zip(grid.rows, differences)]
    if baseline is not None:
        rows.append({**dict.fromkeys(rows[0]), **{k: v for k, v in baseline.items() if k in rows[0]},
                     "missing_seeds": None})
    tables.write_csv(rows, out / "temperatures.csv")
    (out / "temperatures.md").write_text(render.grid_markdown(
        grid, baseline, baseline_notes, metric=args.metric, fraction=args.fraction, source=source,
        differences=differences))
    for note in grid.notes + baseline_notes:
        print(note)
    print(f"wrote temperatures.png, temperatures.md, temperatures.csv to {out}")


if __name__ == "__main__":
    main()
