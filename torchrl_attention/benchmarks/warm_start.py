"""Would warm-starting attention-GAE's solve from the previous iteration's advantages save GMRES products?

Runs one training of the app (``torchrl_attention.app``, what ``scripts/train.py`` runs) in this
process and, at each iteration, solves the estimator's system ``(I - gamma*lmbda*W'_TT) A = delta``
twice more beside the run's own (cold) solve, each from an initial guess: the previous iteration's advantages on the rows that were
already there (the memory is FIFO: this iteration's first N - B rows are the previous one's last
N - B), and on the B new rows either zero (``old+zero``) or the preconditioner applied to delta
(``old+P``, the trajectory GAE of the new rows).  GMRES then solves for the correction to the same
relative residual (the tolerance scaled by ``||delta|| / ||r0||``); the products counted include
the one that forms ``r0``.  The run itself is untouched: it uses its own cold solve.  Prints, per
iteration and summed, the products of each solve, ``||r0|| / ||delta||`` and the largest
difference from the cold solve's advantages (relative to their largest).

Example (any training overrides after ``--``)::

    python3 scripts/bench_warm_start.py -- env.name=InvertedDoublePendulum-v5 total_frames=50000
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import tempfile

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

import torchrl_attention.functional.gae as gae  # noqa: E402
from torchrl_attention import app  # noqa: E402
from torchrl_attention.functional.solvers import _backward_recurrence, _gmres  # noqa: E402

#: the initial guesses, each solved beside the run's own cold solve (see the module docstring)
GUESSES = ("old+zero", "old+P")


def warm_solves(W, delta, discount, tol, max_iter, previous, batch):
    """``{guess: (products, ||r0|| / ||delta||, x)}`` for each of :data:`GUESSES`.

    Args:
        W, delta, discount, tol, max_iter: the system attention-GAE's solve gets (its soft transitions,
            TD errors, ``gamma * lmbda``, tolerance and product cap).
        previous: the previous iteration's advantages, of the same length as ``delta``.
        batch: the rows new since then (the last ``batch`` of ``delta``'s).
    """
    n = delta.shape[0]

    def matvec(x):
        return discount * W.apply_transitions(x)

    along = discount * W.successor_weight

    def precondition(y):
        return _backward_recurrence(y, along)

    out = {}
    for guess in GUESSES:
        x0 = torch.zeros_like(delta)
        x0[: n - batch] = previous[batch:]
        if guess == "old+P":
            x0[n - batch:] = precondition(delta)[n - batch:]
        r0 = delta - (x0 - matvec(x0))
        ratio = float(torch.linalg.vector_norm(r0) / torch.linalg.vector_norm(delta))
        y, products, _ = _gmres(matvec, r0, tol=tol / max(ratio, 1e-30), max_iter=max_iter, precondition=precondition)
        out[guess] = (products + 1, ratio, x0 + y)
    return out


def main(argv: list[str] | None = None) -> None:
    """The benchmark, from the command line (``argv``: its arguments; None: ``sys.argv[1:]``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=2000, help="frames per iteration (the rows new each call)")
    parser.add_argument("overrides", nargs="*", help="train.py overrides (after --)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    cold_solve, previous, rows = gae._solve, [None], []

    def observed(W, delta, done, *, discount, recursion, solver, tol, max_iter):
        advantage, info = cold_solve(W, delta, done, discount=discount, recursion=recursion, solver=solver,
                                     tol=tol, max_iter=max_iter)
        prev = previous[0]
        if solver == "gmres" and prev is not None and prev.shape == delta.shape and delta.shape[0] > args.batch:
            warm = warm_solves(W, delta, discount, tol, max_iter, prev, args.batch)
            scale = float(advantage.abs().max())
            rows.append((info.iterations, {g: (p, r, float((x - advantage).abs().max()) / scale)
                                           for g, (p, r, x) in warm.items()}))
            print(f"iteration {len(rows)}: cold {info.iterations} products, "
                  + ", ".join(f"{g} {p}" for g, (p, _, _) in warm.items()), file=sys.stderr, flush=True)
        previous[0] = advantage.clone()
        return advantage, info

    argv_before, gae._solve = sys.argv, observed
    root = logging.getLogger()
    handlers_before, level_before = root.handlers[:], root.level  # Hydra's job logging replaces the root's
    try:
        with tempfile.TemporaryDirectory() as run_dir:
            sys.argv = ["train.py", "variant=att_ppo", "reward_norm=true", "eval_every=0",  # the app's command line
                        "checkpoint_every=0", "logger=none", "progress=none", f"frames_per_batch={args.batch}",
                        f"hydra.run.dir={run_dir}", *args.overrides]
            app.main()
    finally:  # the estimator's own solve, the command line and the root logger back, for whoever called this
        sys.argv, gae._solve = argv_before, cold_solve
        for handler in root.handlers:
            if handler not in handlers_before:  # e.g. a file handler in the run folder, deleted by now
                handler.close()
        root.handlers[:] = handlers_before
        root.setLevel(level_before)
    if not rows:
        raise SystemExit("no iteration had a full memory and a previous solve: run more frames")
    print("| solves | cold products | " + " | ".join(f"{g} products | {g} median r0/delta | {g} max diff" for g in GUESSES)
          + " |\n|---|---:|" + "---:|---:|---:|" * len(GUESSES))
    thirds = [rows[i * len(rows) // 3:(i + 1) * len(rows) // 3] for i in range(3)] + [rows]
    for part, label in zip(thirds, ("first third", "second third", "last third", "all")):
        if not part:
            continue
        cells = [f"{sum(c for c, _ in part)}"]
        for g in GUESSES:
            cells += [f"{sum(w[g][0] for _, w in part)}", f"{statistics.median(w[g][1] for _, w in part):.2f}",
                      f"{max(w[g][2] for _, w in part):.1e}"]
        print(f"| {label}, {len(part)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
