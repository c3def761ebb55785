"""Fig 6.2 and 6.3 of the thesis: trajectories of the crossroad policy and their attention-return trees.

Usage:
    python -m torchrl_attention.experiments toy_stitching [--out docs/figures] [--seed 12] [--focus 1]
        [--betas 10 30 1000] [--n-trajectories 8] [--gamma 0.99]

Writes into ``--out``:

- ``toy_trajectories.png`` (Fig 6.2): the rocks world and the trajectories,
  one colour each (the focus trajectory in orange);
- ``toy_stitching_trees.png`` (Fig 6.3): for each beta, the soft transitions
  followed from the focus trajectory's first step, each step drawn with a
  line width proportional to the probability of reaching it;
- ``toy_stitching.json``: the numbers behind them.

It prints each trajectory's corridor path and, per beta, the probability that
the tree stays on the focus trajectory, the share of its visits on other
trajectories, and the corridor paths it takes with their exact probabilities,
marking those no trajectory took. The analysis is in
``torchrl_attention/analysis/stitching.py``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from torchrl_attention.analysis.rocks import ROCKS, SIZE, RocksWorldEnv, crossroad_rollout  # noqa: E402
from torchrl_attention.analysis.stitching import stitching_trees  # noqa: E402

FOCUS_COLOR = "tab:orange"
OTHER_COLORS = ["tab:blue", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:gray",
                "tab:olive", "tab:cyan"]


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="docs/figures", help="output directory")
    p.add_argument("--seed", type=int, default=12, help="seeds the starts and every crossroad decision")
    p.add_argument("--focus", type=int, default=1, help="trajectory whose first step roots the trees")
    p.add_argument("--betas", type=float, nargs="+", default=[10.0, 30.0, 1000.0])
    p.add_argument("--n-trajectories", type=int, default=8)
    p.add_argument("--gamma", type=float, default=0.99, help="discount of the printed attention returns")
    return p.parse_args(argv)


def colors(n, focus):
    others = iter(OTHER_COLORS * (n // len(OTHER_COLORS) + 1))
    return [FOCUS_COLOR if k == focus else next(others) for k in range(n)]


def draw_map(ax):
    for x0, x1, y0, y1 in ROCKS:
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.55", zorder=0))
    ax.add_patch(Rectangle((0, 0), 1, 1, fill=False, ls="--", ec="k", lw=0.8))
    ax.add_patch(Rectangle((9, 9), 1, 1, fill=False, ls="--", ec="k", lw=0.8))
    ax.text(0.5, -0.35, "start", ha="center", va="top", fontsize=8)
    ax.text(9.5, 10.15, "goal", ha="center", va="bottom", fontsize=8)
    ax.set_xlim(-0.2, SIZE + 0.2)
    ax.set_ylim(-0.8, SIZE + 0.6)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def main(argv=None):
    args = parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # Collect the trajectories
    rng = np.random.default_rng(args.seed)
    env = RocksWorldEnv()
    trajectories = [crossroad_rollout(env, rng) for _ in range(args.n_trajectories)]
    result = stitching_trees(trajectories, focus=args.focus, betas=args.betas, gamma=args.gamma)
    data_paths = result["data_paths"]
    cols = colors(len(trajectories), args.focus)

    # Fig 6.2: the trajectories
    fig, ax = plt.subplots(figsize=(4.2, 4.6), layout="constrained")
    draw_map(ax)
    for k, (traj, c) in enumerate(zip(trajectories, cols)):
        xy = np.vstack([traj["observation"], traj["next_observation"][-1:]])
        ax.plot(xy[:, 0], xy[:, 1], "-o", color=c, ms=1.8, lw=1.6 if k == args.focus else 1.0,
                label=f"{k}: {data_paths[k]}", zorder=3 if k == args.focus else 2)
    ax.legend(fontsize=6, loc="center", ncol=2, frameon=True)
    ax.set_title(f"{len(trajectories)} trajectories of the crossroad policy (seed {args.seed})", fontsize=8)
    fig.savefig(out / "toy_trajectories.png", dpi=150)
    plt.close(fig)

    # Fig 6.3: one tree per beta
    batch = result["batch"]
    state, next_state = batch["state"].numpy(), batch["next_state"].numpy()
    traj_id = batch["trajectory"].numpy()
    fig, axes = plt.subplots(1, len(args.betas), figsize=(4.0 * len(args.betas), 4.7), squeeze=False,
                             layout="constrained")
    for ax, beta in zip(axes[0], result["trees"]):
        tree = result["trees"][beta]
        draw_map(ax)
        for traj in trajectories:
            xy = np.vstack([traj["observation"], traj["next_observation"][-1:]])
            ax.plot(xy[:, 0], xy[:, 1], "-", color="0.85", lw=0.6, zorder=1)
        reach = tree["reach"].numpy()
        for i in np.argsort(reach):
            if reach[i] < 1e-3:
                continue
            ax.plot([state[i, 0], next_state[i, 0]], [state[i, 1], next_state[i, 1]], "-",
                    color=cols[traj_id[i]], lw=6.0 * min(reach[i], 1.0), solid_capstyle="round", zorder=2)
        ax.plot(*state[result["start"]], "k*", ms=8, zorder=4)
        unseen = ", ".join(f"{k} {v:.1e}" for k, v in tree["unseen"].items()) or "none"
        ax.set_title(f"beta = {beta:g}: stays on own trajectory {tree['stay_probability']:.3f}\n"
                     f"new paths: {unseen}", fontsize=8)
    fig.suptitle("attention-return trees from the star (line width = probability of reaching the step)", fontsize=9)
    fig.savefig(out / "toy_stitching_trees.png", dpi=150)
    plt.close(fig)

    # Numbers
    print(f"trajectories (seed {args.seed}): " + ", ".join(f"{k}:{p}" for k, p in enumerate(data_paths)))
    print(f"tree root: first step of trajectory {args.focus} ({data_paths[args.focus]})")
    summary = {"seed": args.seed, "focus": args.focus, "data_paths": data_paths, "trees": {}}
    for beta, tree in result["trees"].items():
        print(f"beta = {beta:g}: P(stays on trajectory {args.focus}) = {tree['stay_probability']:.4f}, "
              f"visits on other trajectories {tree['occupancy_on_others']:.3f}, "
              f"attention return {tree['attention_return']:.3f} "
              f"(trajectory's own return {tree['monte_carlo_return']:.3f})")
        for path, prob in tree["paths"].items():
            tag = "" if path.startswith("(") else ("  (in the data)" if path in data_paths else "  NOT IN THE DATA")
            print(f"    {path:12s} {prob:.3e}{tag}")
        summary["trees"][str(beta)] = {k: tree[k] for k in ("stay_probability", "occupancy_on_others", "paths",
                                                             "unseen", "unseen_mass", "attention_return",
                                                             "monte_carlo_return")}
    (out / "toy_stitching.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {out / 'toy_trajectories.png'}, {out / 'toy_stitching_trees.png'}, {out / 'toy_stitching.json'}")
    return summary


if __name__ == "__main__":
    main()
