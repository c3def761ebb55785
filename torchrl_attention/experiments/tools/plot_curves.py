"""Plot learning curves and tabulate results of one or more training sweeps.

Usage:
    python -m torchrl_attention.experiments plot_curves multirun/2026-01-01/12-00-00 [more sweep dirs ...]
        [--metric train/episode_return] [--out DIR] [--num-resamples 10000] [--seed 0]
        [--confidence 0.95] [--fraction 0.1] [--baseline ppo] [--include-partial]
        [--expect thesis9] [--columns 3]

Runs are found by walking the sweep dirs for ``.hydra/config.yaml`` and are
identified by their config (env.name, variant.name, seed, reward_norm), never
by directory names. Writes into ``--out`` (default: the first sweep dir):

- ``curves.png``: one panel per task (columns) and reward_norm value (rows),
  one colour per variant, mean over seeds with a band of one standard error;
  with ``--columns k``, instead one figure per reward_norm value,
  ``curves_rn_off.png`` / ``curves_rn_on.png``, its tasks in a grid k panels wide
  (``--columns 3``: Fig 6.1's 3 x 3 grid of the nine tasks);
- ``results.md`` / ``results.csv``: per reward_norm, task and variant, the
  final return and AUC (mean ± SE over seeds), seed count, and each variant
  minus the baseline with a bootstrap CI; the Markdown adds aggregate tables
  and notes listing every missing, partial, failed (``failed.json``, with its
  error) or excluded run;
- ``aggregate.csv``: IQM over tasks of min-max normalised final returns, and
  of AUCs (column ``score``: final, auc), with a stratified bootstrap CI, per
  reward_norm and variant;
- ``runs.csv``: every run found, its status and (if used) its scores;
- ``costs.csv``: wall time of the complete runs per task, variant and reward_norm
  (the last ``time/wall_s`` of each), also tabulated in ``results.md``.

With ``--expect PRESET`` (a file of ``torchrl_attention/conf/experiment/``), the runs the preset
sweeps are the expected ones: ``results.md`` opens with how many of them are
complete and lists every one that is not (never started, partial, failed),
so a sweep still running is never presented as whole.

Definitions are in the docstring of ``torchrl_attention/experiments/tables.py``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from torchrl_attention.conf import CONFIG_DIR  # noqa: E402
from torchrl_attention.experiments import groups, render, run_folders, scores, sweeps, tables  # noqa: E402

CONF = CONFIG_DIR

#: Fig 6.1's colours: base PPO blue, Attention-Augmented PPO (att GAE + att critic) orange.
COLOURS = {"ppo": "C0", "att_ppo": "C1", "att_critic": "C2"}


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dirs", nargs="+", type=Path, help="directories holding Hydra run dirs")
    parser.add_argument("--metric", default="train/episode_return", help="metrics.csv column to analyse")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: the first sweep dir)")
    parser.add_argument("--num-resamples", type=int, default=10_000, help="bootstrap resamples")
    parser.add_argument("--seed", type=int, default=0, help="seed of the bootstrap's numpy Generator")
    parser.add_argument("--confidence", type=float, default=0.95, help="coverage of the confidence intervals")
    parser.add_argument("--fraction", type=float, default=0.1, help="share of the frames averaged as final return")
    parser.add_argument("--baseline", default="ppo", help="variant the others are compared with")
    parser.add_argument("--by-ratio", action="store_true",
                        help="group by variant and frames_per_batch (labels ppo@1000): runs of one variant at "
                             "other ratios are refused otherwise")
    parser.add_argument("--by-cell", action="store_true",
                        help="group by the cell a run was started with (labels ppo_rn_reuse), not its variant: "
                             "two designs of one variant apart; with --by-ratio, labels ppo_rn_reuse@500")
    parser.add_argument("--include-partial", action="store_true", help="also use runs that have not logged all rows")
    parser.add_argument("--expect", default=None, metavar="PRESET",
                        help="experiment preset whose runs are expected (missing ones are listed)")
    parser.add_argument("--columns", type=int, default=None,
                        help="one figure per reward_norm value, tasks in a grid this many panels wide")
    args = parser.parse_args(argv)
    if args.columns is not None and args.columns < 1:
        parser.error(f"--columns must be >= 1, got {args.columns}")
    return args


def _colours(variants) -> dict:
    others = [v for v in variants if v not in COLOURS]
    return {**COLOURS, **{v: f"C{i + len(COLOURS)}" for i, v in enumerate(others)}}


def _panel(ax, curves, reward_norm, env_name, variants, colours, metric) -> None:
    for variant in variants:
        if (reward_norm, env_name, variant) not in curves:
            continue
        frames, mean, se, n = curves[(reward_norm, env_name, variant)]
        ax.plot(frames, mean, color=colours[variant], label=f"{variant} (n={int(n.max())})")
        ax.fill_between(frames, mean - se, mean + se, color=colours[variant], alpha=0.25, linewidth=0)
    ax.set_title(f"{env_name}, reward_norm {'on' if reward_norm else 'off'}")
    ax.set_xlabel("frames")
    ax.set_ylabel(metric)
    ax.legend(fontsize="small")


def _title(curves, metric) -> str:
    seed_counts = sorted({int(c[3].max()) for c in curves})
    if not seed_counts:
        return metric
    seeds = f"{seed_counts[0]}" if len(seed_counts) == 1 else f"{seed_counts[0]}-{seed_counts[-1]}"
    return f"{metric}\nmean over {seeds} seeds, shaded ±1 standard error, unsmoothed"


def plot(curves: dict, *, metric: str, path: Path) -> None:
    """One figure: a row per reward_norm value, a column per task."""
    reward_norms = sorted({g[0] for g in curves})
    envs = sorted({g[1] for g in curves})
    variants = sorted({g[2] for g in curves}, key=tables.variant_sort_key)
    colours = _colours(variants)
    fig, axes = plt.subplots(
        len(reward_norms), len(envs), figsize=(max(4.5 * len(envs), 6.0), 3.5 * len(reward_norms) + 0.5), squeeze=False
    )
    for i, reward_norm in enumerate(reward_norms):
        for j, env_name in enumerate(envs):
            _panel(axes[i, j], curves, reward_norm, env_name, variants, colours, metric)
    fig.suptitle(_title(curves.values(), metric), fontsize="medium")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_grids(curves: dict, *, metric: str, out: Path, columns: int, expected=None) -> list[Path]:
    """One figure per reward_norm value (``curves_rn_off.png``, ``curves_rn_on.png``), its tasks in a
    grid ``columns`` panels wide; the same colours and bands as :func:`plot`. With ``expected`` (the
    ``(env_name, variant, reward_norm, seed)`` runs of a preset) every expected task has its panel,
    one without a complete run says so, and the title counts the complete runs of the figure."""
    variants = sorted({g[2] for g in curves}, key=tables.variant_sort_key)
    colours = _colours(variants)
    reward_norms = {g[0] for g in curves} | ({k[2] for k in expected} if expected else set())
    paths = []
    for reward_norm in sorted(reward_norms):
        envs = {g[1] for g in curves if g[0] == reward_norm}
        if expected:
            envs |= {k[0] for k in expected if k[2] == reward_norm}
        envs = sorted(envs)
        rows = -(-len(envs) // columns)
        fig, axes = plt.subplots(rows, columns, figsize=(4.5 * columns, 3.5 * rows + 0.9), squeeze=False)
        for k, ax in enumerate(axes.flat):
            if k >= len(envs):
                ax.set_visible(False)
            elif any(g[:2] == (reward_norm, envs[k]) for g in curves):
                _panel(ax, curves, reward_norm, envs[k], variants, colours, metric)
            else:
                ax.set_title(f"{envs[k]}, reward_norm {'on' if reward_norm else 'off'}")
                ax.text(0.5, 0.5, "no complete run yet", ha="center", va="center", transform=ax.transAxes)
                ax.set_xticks([])
                ax.set_yticks([])
        mine = [c for g, c in curves.items() if g[0] == reward_norm]
        title = _title(mine, metric)
        if expected:
            wanted = sum(k[2] == reward_norm for k in expected)
            drawn = sum(int(c[3].max()) for c in mine)  # a group's runs all reach its last frame
            title += f"\n{drawn} of the {wanted} expected runs with reward_norm {'on' if reward_norm else 'off'} drawn"
        fig.suptitle(title, fontsize="medium")
        fig.tight_layout()
        path = out / f"curves_rn_{'on' if reward_norm else 'off'}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def main(argv=None) -> None:
    args = parse_args(argv)
    out = args.out if args.out is not None else args.sweep_dirs[0]
    out.mkdir(parents=True, exist_ok=True)

    # read every run and choose the usable ones
    try:
        runs = groups.labelled(run_folders.load_runs(args.sweep_dirs, progress=True), cell=args.by_cell,
                               ratio=args.by_ratio)
    except ValueError as e:
        raise SystemExit(f"plot_curves: {e}") from None
    used, notes = run_folders.select_runs(runs, metric=args.metric, include_partial=args.include_partial)
    header, expected = [], None
    if args.expect is None:
        notes += [
            f"not found (expected from the cross product of values seen): {e} / {v} / seed={s} / reward_norm={n}"
            for e, v, n, s in groups.missing_combinations(runs)
        ]
    else:
        expected = sweeps.preset_runs(args.expect, config_dir=CONF)
        header, missing = sweeps.expected_status(runs, expected, preset=args.expect)
        notes += missing
    failed = sum(run.status == run_folders.FAILED for run in runs)
    print(f"found {len(runs)} runs, using {len(used)} for {args.metric}"
          + (f"; {failed} failed (failed.json), listed below" if failed else ""))
    if not used:
        raise SystemExit(f"no usable run with a value of {args.metric} under {[str(d) for d in args.sweep_dirs]}")

    # statistics
    bootstrap = dict(num_resamples=args.num_resamples, confidence=args.confidence, seed=args.seed)
    table = tables.summarise_groups(used, metric=args.metric, baseline=args.baseline, fraction=args.fraction,
                                     **bootstrap)
    aggregate = []
    for score in scores.SCORES:  # the IQM of final return, then of AUC
        rows, aggregate_notes = tables.aggregate_scores(used, metric=args.metric, fraction=args.fraction,
                                                        score=score, **bootstrap)
        aggregate += rows
        notes += aggregate_notes
    used_paths = {run.path for run in used}
    per_run = []
    for run in runs:
        is_used = run.path in used_paths
        final, auc = scores.run_scores(run, metric=args.metric, fraction=args.fraction) if is_used else (None, None)
        per_run.append({"path": run.display_path, "env_name": run.env_name, "variant": run.variant, "seed": run.seed,
                        "reward_norm": run.reward_norm, "status": run.status, "rows": run.num_rows,
                        "expected_rows": run.expected_rows, "used": is_used, "final": final, "auc": auc,
                        "problems": "; ".join(run.problems)})

    # figure and files
    curves = tables.group_curves(used, metric=args.metric)
    if args.columns is None:
        plot(curves, metric=args.metric, path=out / "curves.png")
        figures = ["curves.png"]
    else:
        figures = [p.name for p in plot_grids(curves, metric=args.metric, out=out, columns=args.columns,
                                              expected=expected)]
    costs = sweeps.run_costs(runs)
    tables.write_csv(costs, out / "costs.csv")
    tables.write_csv(table, out / "results.csv")
    tables.write_csv(aggregate, out / "aggregate.csv")
    tables.write_csv(per_run, out / "runs.csv")
    (out / "results.md").write_text(render.results_markdown(
        table, aggregate, notes, metric=args.metric, fraction=args.fraction, confidence=args.confidence,
        num_resamples=args.num_resamples, baseline=args.baseline, header=header, costs=costs))
    for note in notes:
        print(note)
    for line in header:
        print(line)
    print(f"wrote {', '.join(figures)}, results.md, results.csv, aggregate.csv, runs.csv, costs.csv to {out}")


if __name__ == "__main__":
    main()
