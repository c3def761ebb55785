"""Theorem 1 of the thesis, checked: the implicit MDP's measured bias against the bias bound.

Usage:
    python -m torchrl_attention.experiments bound_check [--out docs/figures] [--seed 0] [--fast] [--instances 300]

On random deterministic instances (one trajectory per start, so V is each
trajectory's discounted reward-to-go, known exactly) of length scales from
0.03 to 3 (against the kernel's width 1), it computes the implicit-MDP value
V~ (``attention_gae`` with lambda = 1, weights ``softmax(beta * e^{-d^2})``)
for betas from 1 to 1e6 and compares ``max |V - V~|`` with Theorem 1's bound,
using L, D (the diameter) and n of each instance's own states. Both the
thesis's formula and the bound its proof establishes (``corrected``, see
``torchrl_attention/analysis/bounds.py``) are checked. ``--fast``: 40 instances, 7
betas.

Writes ``bound_check.png`` (left: one instance, measured bias and both bounds
against beta; middle: the largest and median ratio measured / bound over all
instances; right: the largest and mean measured bias) and
``bound_check.json`` into ``--out``.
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
from tqdm.auto import tqdm  # noqa: E402

from torchrl_attention.analysis.bounds import bound_sweep, sweep_ratios, sweep_summary  # noqa: E402


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="docs/figures", help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fast", action="store_true", help="40 instances, 7 betas (for tests)")
    p.add_argument("--instances", type=int, default=300)
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n_instances = 40 if args.fast else args.instances
    betas = np.logspace(0, 6, 7 if args.fast else 25).tolist()

    # Measure
    rows = bound_sweep(torch.Generator().manual_seed(args.seed), n_instances=n_instances, betas=betas,
                       progress=lambda r: tqdm(r, desc="instances"))
    summary = {"seed": args.seed, "instances": n_instances, **sweep_summary(rows, betas=betas)}
    bias, ratio, ratio_c = sweep_ratios(rows)

    # Figure
    fig, (ax_one, ax_all, ax_bias) = plt.subplots(1, 3, figsize=(15, 4.2), layout="constrained")
    one = summary["example_instance"]
    ax_one.loglog(betas, np.maximum(one["bias"], 1e-16), "o-", color="k", ms=3, label="measured max |V - V~|")
    ax_one.loglog(betas, one["bound"], "--", color="tab:red", label="Theorem 1 (thesis formula)")
    ax_one.loglog(betas, one["bound_corrected"], "-", color="tab:green", label="Theorem 1 (corrected)")
    ax_one.set_xlabel("beta")
    ax_one.set_ylabel("bias")
    ax_one.set_title(f"one instance: n={one['n']}, L={one['lipschitz']:.2f}, D={one['radius']:.2f}, "
                     f"gamma={one['gamma']}", fontsize=9)
    ax_one.legend(fontsize=8)
    floor = 1e-6
    ax_all.loglog(betas, np.maximum(ratio.max(0), floor), "--", color="tab:red", label="max, thesis formula")
    ax_all.loglog(betas, np.maximum(np.median(ratio, 0), floor), ":", color="tab:red", label="median, thesis formula")
    ax_all.loglog(betas, np.maximum(ratio_c.max(0), floor), "-", color="tab:green", label="max, corrected")
    ax_all.loglog(betas, np.maximum(np.median(ratio_c, 0), floor), ":", color="tab:green", label="median, corrected")
    ax_all.axhline(1.0, color="k", lw=0.8)
    ax_all.set_ylim(floor / 2, 10)
    ax_all.set_xlabel("beta")
    ax_all.set_ylabel(f"measured bias / bound (floored at {floor:g})")
    ax_all.set_title(f"{n_instances} instances: bound exceeded in {summary['violations_thesis']} (thesis) and "
                     f"{summary['violations_corrected']} (corrected) of {bias.size} pairs", fontsize=9)
    ax_all.legend(fontsize=8, loc="lower left")
    ax_bias.loglog(betas, np.maximum(bias.max(0), 1e-16), "o-", color="k", ms=3, label="largest over instances")
    ax_bias.loglog(betas, np.maximum(bias.mean(0), 1e-16), "s-", color="0.5", ms=3, label="mean over instances")
    ax_bias.set_xlabel("beta")
    ax_bias.set_ylabel("measured max |V - V~|")
    ax_bias.set_title("the measured bias shrinks as beta grows", fontsize=9)
    ax_bias.legend(fontsize=8)
    fig.savefig(out / "bound_check.png", dpi=150)
    plt.close(fig)

    (out / "bound_check.json").write_text(json.dumps(summary, indent=2))
    print(f"{n_instances} instances x {len(betas)} betas")
    print(f"thesis formula violated in {summary['violations_thesis']} of {bias.size} (instance, beta) pairs, "
          f"on {summary['instances_violating_thesis']} instances (largest diameter among them "
          f"{summary['largest_diameter_violating_thesis']:.3f}); corrected bound violated in "
          f"{summary['violations_corrected']}")
    for b, mb, mr, mrc in zip(betas, bias.max(0), ratio.max(0), ratio_c.max(0)):
        print(f"beta {b:9.3g}: largest bias {mb:.3e}, largest bias/bound {mr:.3f} (thesis) {mrc:.3f} (corrected)")
    print(f"wrote {out / 'bound_check.png'}, {out / 'bound_check.json'}")
    return summary


if __name__ == "__main__":
    main()
