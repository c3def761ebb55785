"""Benchmark attention_gae against its floor: one pass comparing every (next state, key) pair.

    python scripts/bench_estimator.py            # 6000 + 2000 transitions, d = 16 and 64; then 100k sparse
    python scripts/bench_estimator.py --quick    # smaller sizes, for a smoke run
    python scripts/bench_estimator.py --late SNAPSHOT.npz    # the estimator on a trained run's memory
    python scripts/bench_estimator.py --snapshot RUN_DIR SNAPSHOT.npz  # make one from a run's last checkpoint
    python scripts/bench_estimator.py --coarse SNAPSHOT.npz [...]  # GMRES with a coarse correction added

Coarse correction (``--coarse``, a candidate preconditioner, not the library's): on a snapshot's own
system ``(I - M) x = delta`` (M = gamma * lmbda * W'_TT), GMRES with the library's preconditioner
P1 (the backward recurrence of each row's weight on its successor) against P1 combined with a
correction on k aggregates of the states (k-means of their embeddings, indicator columns Z):
``P(y) = P1(y - (I - M) Z c) + Z c`` with ``c = E^-1 Z^T y``, ``E = Z^T (I - M) Z``, so that
``I - (I - M) P = (I - (I - M) P1)(I - (I - M) Z E^-1 Z^T)``.  Its setup, ``M Z``, is one product
of W' with k columns; each application then costs O(N k) beside P1.  Reported: GMRES products,
the solve's seconds (setup included, best of ``--repeats``), and the answer's distance from P1's.

Late training: a snapshot holds a trained att_ppo run's memory (as its last checkpoint stored
it), its encoder, and the next batch its restored agent collects (rewards scaled, segment ends
marked: what the estimator sees in training). ``--late`` times the whole ``AttentionGAE`` call on
it (encoder over memory + batch, the critic's values, attention-GAE's solve) against one
``torch.cdist`` of the same shapes (all next embeddings against all keys).

Data: trajectories of 200 steps, each a random walk in R^d (step 0.15 per coordinate, start
N(0, 1)), the last step of every trajectory done (a quarter terminated).  This is the geometry an
encoder of a continuous-control state produces: consecutive states close, trajectories overlapping.

Floors: dense -- one ``torch.cdist`` of all next embeddings against all keys; sparse at 100k --
``torch.cdist`` + ``torch.topk`` chunk by chunk (the least any top-k attention must do).
Peak memory is the process's peak resident set size growth during the call (``ru_maxrss``), so
only the first (largest) figure of a process is exact; each case runs in a fresh subprocess.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from unittest import mock

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

import torchrl_attention.functional.gae as gae  # noqa: E402
from torchrl_attention.functional import attention_gae  # noqa: E402
from torchrl_attention.functional.solvers import _backward_recurrence, _gmres  # noqa: E402
from torchrl_attention.training.malloc import keep_freed_memory  # noqa: E402
from torchrl_attention.training.snapshots import load_snapshot, make_snapshot  # noqa: E402

#: how a case runs in a fresh process: this module's own command line (``--case``)
CASE_COMMAND = ("-m", "torchrl_attention.benchmarks.estimator", "--case")
#: The folder holding this package: the cases' working directory, where ``-m`` finds this same package first.
ROOT = Path(__file__).resolve().parents[2]


def make_data(n, d, seed=0, length=200):
    """Random walks in R^d as attention_gae's inputs (see the module docstring).

    Args:
        n: transitions; ``d``: the embedding's width; ``seed``: the generator's seed; ``length``: steps per
            trajectory (the last of each done, a quarter of those terminated; the last transition done).

    Returns:
        ``(embedding, next_embedding, reward, value, next_value, done, terminated)``, the arguments of
        :func:`~torchrl_attention.functional.attention_gae` before its keywords.

    Examples:
        >>> emb, next_emb, reward, value, next_value, done, terminated = make_data(500, 3)
        >>> emb.shape, bool((emb[1:200] == next_emb[:199]).all())  # consecutive states follow each other
        (torch.Size([500, 3]), True)
        >>> done.nonzero().flatten().tolist(), terminated.nonzero().flatten().tolist()
        ([199, 399, 499], [199])
    """
    g = torch.Generator().manual_seed(seed)
    n_traj = -(-n // length)
    steps = torch.randn(n_traj, length + 1, d, generator=g) * 0.15
    steps[:, 0] = torch.randn(n_traj, d, generator=g)
    walk = steps.cumsum(1)
    emb = walk[:, :-1].reshape(-1, d)[:n].contiguous()
    next_emb = walk[:, 1:].reshape(-1, d)[:n].contiguous()
    done = torch.zeros(n_traj, length, dtype=torch.bool)
    done[:, -1] = True
    terminated = torch.zeros_like(done)
    terminated[::4, -1] = True
    done, terminated = done.reshape(-1)[:n].clone(), terminated.reshape(-1)[:n].clone()
    done[-1] = True
    reward = torch.randn(n, generator=g)
    value = torch.randn(n, generator=g)
    next_value = torch.randn(n, generator=g)
    return emb, next_emb, reward, value, next_value, done, terminated


def timed(fn, repeats):
    """``(best seconds, last output)`` of ``fn()`` over ``repeats`` calls, after one untimed call."""
    fn()  # warm-up
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def run_case(case):
    """One case of the random-walk table, in this process: ``case`` holds ``n``, ``d``, ``mode``
    (``"floor_dense"``, ``"floor_sparse"``, or anything else: attention_gae), ``repeats`` and an optional
    ``topk``. Returns its best seconds, its peak memory growth (MB) and, for attention_gae, its solve."""
    n, d, mode, topk, repeats = case["n"], case["d"], case["mode"], case.get("topk"), case["repeats"]
    data = make_data(n, d)
    emb, next_emb, *_, done, terminated = data
    keys = torch.cat([emb, next_emb[done & ~terminated]])
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    if mode == "floor_dense":
        t, _ = timed(lambda: torch.cdist(next_emb, keys), repeats)
        info = {}
    elif mode == "floor_sparse":
        rows = max(1, (1 << 22) // keys.shape[0])

        def floor():
            for s in range(0, n, rows):
                torch.topk(torch.cdist(next_emb[s : s + rows], keys), topk, dim=-1, largest=False, sorted=False)

        t, _ = timed(floor, repeats)
        info = {}
    else:
        t, (_, _, solve) = timed(
            lambda: attention_gae(*data, gamma=0.99, lmbda=0.95, beta_ret=100.0, topk=topk, return_info=True),
            repeats,
        )
        dropped = solve.dropped_mass[~terminated]
        info = {
            "solver": solve.solver,
            "iterations": solve.iterations,
            "residual": solve.residual,
            "dropped_mass_mean": float(dropped.mean()),
            "dropped_mass_max": float(dropped.max()),
        }
    peak_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024.0
    return {"seconds": t, "peak_mb": peak_mb, **info}


def run_late(path, repeats):
    """Seconds of the whole estimator call on a snapshot, its floor, its solve, and its error
    against the same call in float64 (whose agreement with tests/reference.py the test suite checks)."""
    estimator, batch = load_snapshot(path)
    with torch.no_grad():
        t, out = timed(lambda: estimator(batch.clone()), repeats)
        solve = estimator.last_solve
        estimator64, batch64 = load_snapshot(path, torch.float64)
        want = estimator64(batch64.clone())
        errors = {key: float((out[key].double() - want[key]).abs().max() / want[key].abs().max())
                  for key in ("advantage", "value_target")}
        stored, flat = estimator.memory.read(), batch.reshape(-1)
        obs = torch.cat([stored["observation"], flat["observation"]])
        next_obs = torch.cat([stored["next", "observation"], flat["next", "observation"]])
        done = torch.cat([stored["next", "done"], flat["next", "done"]]).reshape(-1)
        dangling = done & ~torch.cat([stored["next", "terminated"], flat["next", "terminated"]]).reshape(-1)
        emb, next_emb = estimator.encoder(obs), estimator.encoder(next_obs)
        keys = torch.cat([emb, next_emb[dangling]])  # the shapes attention-GAE compares
        floor, _ = timed(lambda: torch.cdist(next_emb, keys), repeats)
    return {"seconds": t, "floor": floor, "iterations": solve.iterations, "residual": solve.residual,
            "nnz_share": solve.nnz / (obs.shape[0] * keys.shape[0]), "n": obs.shape[0], "n_keys": keys.shape[0],
            "d": emb.shape[1], "error_advantage": errors["advantage"], "error_value_target": errors["value_target"]}


def kmeans_labels(x, k, iters=10):
    """Labels of ``k`` clusters of the rows of ``x`` (Lloyd's iterations from k rows drawn with seed 0).

    Examples:
        >>> x = torch.cat([torch.zeros(3, 2), torch.full((2, 2), 10.0)])
        >>> labels = kmeans_labels(x, 2)
        >>> bool((labels[:3] == labels[0]).all() and (labels[3:] == labels[3]).all() and labels[0] != labels[3])
        True
    """
    g = torch.Generator().manual_seed(0)
    centres = x[torch.randperm(x.shape[0], generator=g)[:k]].clone()
    for _ in range(iters):
        labels = torch.cdist(x, centres).argmin(1)
        counts = torch.bincount(labels, minlength=k).clamp_min(1).unsqueeze(1).to(x.dtype)
        centres = torch.zeros_like(centres).index_add_(0, labels, x) / counts
    return torch.cdist(x, centres).argmin(1)


def snapshot_system(path):
    """The system attention-GAE solves on a snapshot: W', delta, the discount, the states' embeddings."""
    seen = {}
    solve, build = gae._solve, gae.build_soft_transitions

    def record_solve(W, delta, done, **kw):
        seen.update(W=W, delta=delta.clone(), discount=kw["discount"], tol=kw["tol"], max_iter=kw["max_iter"])
        return solve(W, delta, done, **kw)

    def record_build(next_embedding, keys, n, *args, **kw):
        seen.update(embedding=keys[:n].clone())
        return build(next_embedding, keys, n, *args, **kw)

    estimator, batch = load_snapshot(path)
    with torch.no_grad(), mock.patch.object(gae, "_solve", record_solve), \
            mock.patch.object(gae, "build_soft_transitions", record_build):
        estimator(batch.clone())
    return seen


def run_coarse(path, ks, repeats):
    """GMRES products and solve seconds with P1 alone and with a k-aggregate coarse correction."""
    seen = snapshot_system(path)
    W, delta, discount, tol, max_iter = (seen[key] for key in ("W", "delta", "discount", "tol", "max_iter"))
    if W.successor_weight is None:
        raise SystemExit(f"bench_estimator: {path}: no successor weights (a top-k W'); --coarse needs them")
    along = discount * W.successor_weight

    def matvec(x):
        return discount * W.apply_transitions(x)

    def fine(y):
        return _backward_recurrence(y, along)

    def solve_fine():
        return _gmres(matvec, delta, tol=tol, max_iter=max_iter, precondition=fine)

    seconds, (x_fine, products, residual) = timed(solve_fine, repeats)
    rows = [dict(k=None, products=products, seconds=seconds, residual=residual, distance=0.0)]
    for k in ks:
        z = torch.nn.functional.one_hot(kmeans_labels(seen["embedding"], k), k).to(delta.dtype)
        z = z[:, z.sum(0) > 0]

        def solve_coarse():
            if W.sparse:  # the dangling keys' columns meet zero rows, as in apply_transitions
                az = z - discount * (W.matrix @ torch.cat([z, z.new_zeros(W.n_keys - W.n, z.shape[1])]))
            else:
                az = z - discount * (W.matrix[:, : W.n] @ z)
            inverse = torch.linalg.inv((z.T @ az).double()).to(delta.dtype)

            def precondition(y):
                c = inverse @ (z.T @ y)
                return fine(y - az @ c) + z @ c

            return _gmres(matvec, delta, tol=tol, max_iter=max_iter, precondition=precondition)

        seconds, (x, products, residual) = timed(solve_coarse, repeats)
        rows.append(dict(k=z.shape[1], products=products, seconds=seconds, residual=residual,
                         distance=float((x - x_fine).abs().max() / x_fine.abs().max())))
    return rows


def in_subprocess(case):
    """:func:`run_case` in a fresh process (its peak memory its own)."""
    out = subprocess.run(
        [sys.executable, *CASE_COMMAND, json.dumps(case)], check=True, capture_output=True, text=True, cwd=ROOT
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    """The benchmark, from the command line (``argv``: its arguments; None: ``sys.argv[1:]``)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="smaller sizes (smoke run)")
    parser.add_argument("--topk", type=int, default=64)
    parser.add_argument("--late", metavar="SNAPSHOT", help="benchmark the estimator on a late-training snapshot")
    parser.add_argument("--snapshot", nargs=2, metavar=("RUN_DIR", "OUT"), help="write a snapshot of a run")
    parser.add_argument("--coarse", nargs="+", metavar="SNAPSHOT", help="GMRES with a coarse correction, on snapshots")
    parser.add_argument("--k", type=int, nargs="+", default=[8, 16, 32, 64], help="--coarse's aggregate counts")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--case", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    keep_freed_memory()  # as the training app does
    if args.case:
        print(json.dumps(run_case(json.loads(args.case))))
        return
    if args.snapshot:
        try:
            make_snapshot(*args.snapshot)
        except ValueError as err:
            raise SystemExit(f"bench_estimator: {err}")
        print(f"wrote {args.snapshot[1]}")
        return
    if args.coarse:
        print(f"attention-GAE's solve with a coarse correction, best of {args.repeats} (setup included)")
        print("| snapshot | preconditioner | GMRES products | solve s | / P1 alone | residual | distance from P1's answer |\n"
              "|---|---|---:|---:|---:|---:|---:|")
        for path in args.coarse:
            rows = run_coarse(path, args.k, args.repeats)
            for r in rows:
                label = "P1 (the library's)" if r["k"] is None else f"P1 + coarse, k = {r['k']}"
                print(f"| {os.path.basename(path)} | {label} | {r['products']} | {r['seconds']:.3f} | "
                      f"{r['seconds'] / rows[0]['seconds']:.2f}x | {r['residual']:.1e} | {r['distance']:.1e} |")
        print("(distance: max |x - x_P1| / max |x_P1|; both solves stop at the estimator's own tolerance, 1e-6 in float32)")
        return
    if args.late:
        r = run_late(args.late, args.repeats)
        print(f"late-training estimator ({args.late}): N={r['n']} keys={r['n_keys']} d={r['d']}, best of {args.repeats}")
        print(f"| case | seconds | floor: cdist s | ratio | GMRES products | residual | W' nonzero share "
              f"| advantage error | value target error |\n"
              f"|---|---:|---:|---:|---:|---:|---:|---:|---:|\n"
              f"| late training | {r['seconds']:.3f} | {r['floor']:.3f} | {r['seconds'] / r['floor']:.2f}x | "
              f"{r['iterations']} | {r['residual']:.1e} | {r['nnz_share']:.2f} | {r['error_advantage']:.1e} | "
              f"{r['error_value_target']:.1e} |")
        print("(errors: max |float32 - float64| / max |float64| over the batch's transitions)")
        return
    dense_n, large_n, repeats = (2000, 20_000, 1) if args.quick else (8000, 100_000, 3)
    print(f"attention_gae benchmark, one thread, gamma=0.99 lmbda=0.95 beta_ret=100, topk={args.topk}")
    print(f"{'N':>7} {'d':>3} {'path':<22} {'seconds':>8} {'floor s':>8} {'ratio':>6} {'peak MB':>8}  notes")
    for d in (16, 64):
        floor = in_subprocess(dict(n=dense_n, d=d, mode="floor_dense", repeats=repeats))
        for label, topk in (("exact (default)", None), (f"sparse top-{args.topk}", args.topk)):
            r = in_subprocess(dict(n=dense_n, d=d, mode="gae", topk=topk, repeats=repeats))
            notes = f"{r['solver']} {r['iterations']} it, residual {r['residual']:.1e}"
            if topk:
                notes += f", dropped mass mean {r['dropped_mass_mean']:.3f} max {r['dropped_mass_max']:.3f}"
            print(f"{dense_n:>7} {d:>3} {label:<22} {r['seconds']:>8.3f} {floor['seconds']:>8.3f} "
                  f"{r['seconds'] / floor['seconds']:>6.2f} {r['peak_mb']:>8.0f}  {notes}")
        print(f"{dense_n:>7} {d:>3} {'floor: cdist':<22} {floor['seconds']:>8.3f} {'':>8} {'':>6} {floor['peak_mb']:>8.0f}")
    for d in (16, 64):
        floor = in_subprocess(dict(n=large_n, d=d, mode="floor_sparse", topk=args.topk, repeats=1))
        r = in_subprocess(dict(n=large_n, d=d, mode="gae", topk=args.topk, repeats=1))
        notes = (f"{r['solver']} {r['iterations']} it, dropped mass mean {r['dropped_mass_mean']:.3f} "
                 f"max {r['dropped_mass_max']:.3f}")
        print(f"{large_n:>7} {d:>3} {f'sparse top-{args.topk}':<22} {r['seconds']:>8.3f} {floor['seconds']:>8.3f} "
              f"{r['seconds'] / floor['seconds']:>6.2f} {r['peak_mb']:>8.0f}  {notes}")
        print(f"{large_n:>7} {d:>3} {'floor: cdist+topk':<22} {floor['seconds']:>8.3f} {'':>8} {'':>6} "
              f"{floor['peak_mb']:>8.0f}")
    print(f"(a dense {large_n}x{large_n} float32 matrix would need {large_n * large_n * 4 / 2**30:.0f} GiB)")


if __name__ == "__main__":
    main()
