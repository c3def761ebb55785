"""Fig 6.4 of the thesis: the distribution of returns against that of attention returns in the rocks world.

Usage:
    python -m torchrl_attention.experiments toy_bias_variance [--out docs/figures] [--seed 0] [--fast]
        [--n 1000] [--betas 10 30 100 1000] [--step 0] [--gamma 0.99]

The transition ``(s_t, a_t, r_t, s_{t+1})`` is step ``--step`` of a
crossroad-policy trajectory drawn with ``--seed``. The return distribution is
``--n`` rollouts of the policy from ``s_{t+1}``; the attention-return
distribution is, ``--n`` times, 7 fresh trajectories from the start plus one
from ``s_t`` (taking ``a_t``) and the attention return of ``(s_t, a_t)`` over
those 8 (``attention_gae`` with lambda = 1 on the raw states), for each beta.
``--fast`` uses ``--n 60`` (for tests).

Writes ``toy_bias_variance.png`` (box plots, and mean +- std) and
``toy_bias_variance.json`` (means, stds, bias = attention mean - return mean,
and whether the attention return's 1-std interval lies inside the return's)
into ``--out``. The protocol is in ``torchrl_attention/bias_variance.py``.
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

from torchrl_attention.analysis.bias_variance import attention_return_samples, monte_carlo_returns, summarize  # noqa: E402
from torchrl_attention.analysis.rocks import RocksWorldEnv, crossroad_rollout  # noqa: E402


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="docs/figures", help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fast", action="store_true", help="60 samples per distribution (for tests)")
    p.add_argument("--n", type=int, default=1000, help="samples per distribution (thesis: 1000)")
    p.add_argument("--betas", type=float, nargs="+", default=[10.0, 30.0, 100.0, 1000.0])
    p.add_argument("--step", type=int, default=0, help="which step of the reference trajectory")
    p.add_argument("--gamma", type=float, default=0.99)
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    torch.set_num_threads(1)
    n = 60 if args.fast else args.n
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)

    # The transition
    reference = crossroad_rollout(RocksWorldEnv(), rng)
    if not 0 <= args.step < len(reference["reward"]):
        raise ValueError(f"--step must be in [0, {len(reference['reward'])}), got {args.step}")
    transition = {k: reference[k][args.step]
                  for k in ("observation", "action", "reward", "next_observation", "terminated")}

    # The two distributions
    returns = monte_carlo_returns(transition, n=n, gamma=args.gamma, generator=rng, progress=True)
    attention = attention_return_samples(transition, n=n, gamma=args.gamma, betas=args.betas, generator=rng,
                                         progress=True)
    summary = summarize(returns, attention)
    summary.update({"seed": args.seed, "n": n, "gamma": args.gamma, "step": args.step,
                    "transition": {k: np.asarray(v).tolist() for k, v in transition.items()}})

    # Figure: box plots and mean +- std
    labels = ["return"] + [f"attention\nbeta={b:g}" for b in attention]
    samples = [returns] + list(attention.values())
    fig, (ax_box, ax_err) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained", sharey=True)
    ax_box.boxplot(samples, tick_labels=labels)
    ax_box.set_ylabel("return of (s_t, a_t)")
    ax_box.set_title(f"{n} samples each", fontsize=9)
    means, stds = [s.mean() for s in samples], [s.std() for s in samples]
    for k, (m, sd) in enumerate(zip(means, stds)):
        ax_err.errorbar([k + 1], [m], yerr=[sd], fmt="o", capsize=6, color="tab:blue" if k == 0 else "tab:orange")
    ax_err.axhspan(means[0] - stds[0], means[0] + stds[0], color="tab:blue", alpha=0.12, label="return mean +- std")
    ax_err.set_xticks(range(1, len(samples) + 1), labels)
    ax_err.set_title("mean +- std", fontsize=9)
    ax_err.legend(fontsize=8)
    fig.suptitle(f"Monte Carlo returns vs attention returns, s_t = ({transition['observation'][0]:.2f}, "
                 f"{transition['observation'][1]:.2f})", fontsize=10)
    fig.savefig(out / "toy_bias_variance.png", dpi=150)
    plt.close(fig)

    (out / "toy_bias_variance.json").write_text(json.dumps(summary, indent=2))
    r = summary["return"]
    print(f"return: mean {r['mean']:.4f} std {r['std']:.4f} (n={n})")
    for b, s in summary["attention"].items():
        print(f"attention beta={float(b):g}: mean {s['mean']:.4f} std {s['std']:.4f} bias {s['bias']:+.4f} "
              f"std ratio {s['std_ratio']:.3f} 1-std interval inside the return's: {s['std_interval_inside_return']}")
    print(f"wrote {out / 'toy_bias_variance.png'}, {out / 'toy_bias_variance.json'}")
    return summary


if __name__ == "__main__":
    main()
