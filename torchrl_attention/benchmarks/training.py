"""Training speed: frames per second of ppo, att_critic and att_ppo (and SB3 PPO) on one task.

    python scripts/bench_training.py                                  # InvertedPendulum-v5, 20k frames
    python scripts/bench_training.py --env Hopper-v5 --frames 20000 --repeats 3
    python scripts/bench_training.py --whole-run                      # IDP, reward_norm, 100k: ppo vs att_ppo
    python scripts/bench_training.py --device cuda --no-sb3           # on a GPU: networks, memory, estimator there
    python scripts/bench_training.py --variants att_ppo --compile     # att_ppo eager and with compile=true
    python scripts/bench_training.py --whole-run --no-exact --also 'ppo reuse.batches=2' --also 'att_ppo residual_critic=true'

``--whole-run`` times what a user pays, under two protocols (``--protocols``): one
run alone on the machine (``alone``), and one run per core with the other core
busy with a run of the same kind (``busy``, a sweep with one job per core: the
timed run pinned to the first core, its companion to the second). It times ppo, att_ppo with the exact critic
(``memory_sample=null``) and att_ppo with the critic's sampled softmax
(``--memory-sample``, default 1500, the app's default), interleaved, on
InvertedDoublePendulum-v5 (or ``--env``) with reward normalisation for 100,000
frames (the thesis budget; the policy converges, the memory's states cluster,
and late iterations cost the most). It prints each phase's mean seconds per
iteration over iterations 1-10, 20-30 and 40-50, each phase's share of the
run, and the whole-run ratio of each run's summed iteration time to ppo's.

Each run is a fresh process of the training app (its ``main``, called as ``scripts/train.py`` calls
it; one torch thread, no evaluation, no checkpoint, no logger backend); its
frames/s is the run's frames over the summed iteration times that ``metrics.csv`` records
(collect, estimate, optimise), so start-up is left out. When ``stable_baselines3`` is
importable (it is not a dependency), Stable-Baselines3's PPO runs as a
reference with the same hyperparameters (one env, n_steps = frames per batch,
minibatch 64, 10 epochs, Adam 3e-4, clip 0.2, 64x64 tanh, gamma / lambda as
ours), timed over ``model.learn``. Runs are interleaved over ``--repeats``
rounds and the median is reported, so a machine busy with something else
slows every row alike.

``--compile`` adds, next to each attention run, its twin with ``compile=true`` (the critic's
minibatch step through ``torch.compile``). A compiled run pays for compiling in the iterations whose
step shapes are new (iteration 2, the first with a memory, with the default ``memory_sample``): its
frames/s counts that, its phases (once the memory is full) do not; the table's last column is
iteration 2's optimise seconds, where the compile shows.
"""
from __future__ import annotations

import argparse
import csv
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from torchrl_attention.training.variants import VARIANTS

#: The training app in a fresh process: its ``main``, called as ``scripts/train.py`` and ``torchrl-attention-train``
#: call it (the app's module under its own name, its configs found in the package).
APP = ("-c", "from torchrl_attention.app import main; main()")
#: The folder holding this package: the runs' working directory, where ``-c`` finds this same package first.
ROOT = Path(__file__).resolve().parents[2]
PHASES = ("collect", "estimate", "optimise")

SB3_CODE = """
import os, sys, time
os.environ["OMP_NUM_THREADS"] = "1"
import torch
torch.set_num_threads(1)
from stable_baselines3 import PPO
env, frames, fpb, gamma, lmbda = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])
model = PPO("MlpPolicy", env, n_steps=fpb, batch_size=64, n_epochs=10, learning_rate=3e-4,
            gamma=gamma, gae_lambda=lmbda, clip_range=0.2, ent_coef=0.0, vf_coef=0.5,
            max_grad_norm=0.5, seed=0, device="cpu", verbose=0)
start = time.perf_counter()
model.learn(frames)
print("FPS", frames / (time.perf_counter() - start))
"""


def _pinned(core: int | None):
    """A ``preexec_fn`` that pins the child process to ``core`` (None: no pinning)."""
    if core is None or not hasattr(os, "sched_setaffinity"):
        return None
    return lambda: os.sched_setaffinity(0, {core})


def run_rows(variant: str, args: argparse.Namespace, *extra: str, busy: bool = False) -> list[dict[str, str]]:
    """The ``metrics.csv`` rows of one run of the training app (no eval, checkpoint or logger).

    ``busy``: the run is pinned to the first core and, for all of its time, a second run of the
    same kind (same variant and options, seed 1) works on the second core, as in a sweep with one
    job per core; the second run is stopped when the timed one ends."""
    with tempfile.TemporaryDirectory() as tmp, tempfile.TemporaryDirectory() as other:
        def command(run_dir, seed):
            return [
                sys.executable, *APP,
                f"variant={variant}", f"env.name={args.env}", f"total_frames={args.frames}",
                f"frames_per_batch={args.frames_per_batch}", f"num_envs={args.num_envs}",
                "eval_every=0", "checkpoint_every=0", "logger=none", "progress=none", f"device={args.device}",
                f"seed={seed}", f"hydra.run.dir={run_dir}", *extra,
            ]
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        two_cores = busy and (os.cpu_count() or 1) >= 2
        companion = None
        if busy:
            companion = subprocess.Popen(command(other, 1), cwd=ROOT, stdout=subprocess.DEVNULL,
                                         stderr=subprocess.DEVNULL, env=env,
                                         preexec_fn=_pinned(1 if two_cores else None))
        try:
            subprocess.run(command(tmp, 0), check=True, cwd=ROOT, stdout=subprocess.DEVNULL, env=env,
                           preexec_fn=_pinned(0 if two_cores else None))
        finally:
            if companion is not None:
                companion.kill()
                companion.wait()
        with open(Path(tmp) / "metrics.csv") as f:
            return list(csv.DictReader(f))


def run_ours(variant: str, args: argparse.Namespace, *extra: str) -> tuple[float, dict[str, float], float | None]:
    """Frames/s of one run of the training app, its seconds per phase (:func:`summarise`) and its
    second iteration's optimise seconds (``None`` for a one-iteration run)."""
    rows = run_rows(variant, args, *extra)
    second = float(rows[1]["time/optimise_s"]) if len(rows) > 1 else None
    return (*summarise(rows), second)


def with_compiled(runs: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    """``runs`` (name: variant and overrides), each attention run followed by its ``compile=true`` twin.

    Examples:
        >>> with_compiled({"ppo": ("ppo",), "att": ("att_ppo", "seed=1")})
        {'ppo': ('ppo',), 'att': ('att_ppo', 'seed=1'), 'att compile=true': ('att_ppo', 'seed=1', 'compile=true')}
    """
    out = {}
    for name, (variant, *extra) in runs.items():
        out[name] = (variant, *extra)
        if variant != "ppo":
            out[f"{name} compile=true"] = (variant, *extra, "compile=true")
    return out


#: ``--whole-run``'s stages: 1-based iteration ranges, inclusive.
STAGES = ((1, 10), (20, 30), (40, 50))


def stage_phases(rows: list[dict[str, str]], stages=STAGES) -> dict[tuple[int, int], dict[str, float]]:
    """Each phase's mean seconds per iteration over each stage's iterations (those the run has).

    Args:
        rows: a run's ``metrics.csv`` rows (``iteration`` and ``time/<phase>_s`` read).
        stages: 1-based iteration ranges, inclusive; a stage the run did not reach is left out.

    Returns:
        ``{(first, last): {phase: seconds}}``.

    Examples:
        >>> rows = [{"iteration": str(i), "time/collect_s": "1", "time/estimate_s": str(i), "time/optimise_s": "2"}
        ...         for i in (1, 2, 3)]
        >>> stages = stage_phases(rows, stages=((1, 2), (3, 10), (20, 30)))
        >>> list(stages)  # the run has no iteration 20
        [(1, 2), (3, 10)]
        >>> stages[(1, 2)]
        {'collect': 1.0, 'estimate': 1.5, 'optimise': 2.0}
    """
    out = {}
    for first, last in stages:
        chosen = [r for r in rows if first <= int(r["iteration"]) <= last]
        if chosen:
            out[(first, last)] = {p: statistics.mean(float(r[f"time/{p}_s"]) for r in chosen) for p in PHASES}
    return out


#: ``--whole-run``'s protocols: one run alone on the machine, and one run per core with the other
#: core busy with a run of the same kind (a sweep with one job per core).
PROTOCOLS = ("alone", "busy")


def whole_run(args: argparse.Namespace) -> None:
    """ppo, exact att_ppo and att_ppo at each ``--memory-sample``, interleaved over ``--repeats``
    rounds, under each of ``--protocols``: phases per stage, each phase's share of the run, whole-run
    seconds (median and range) and their ratios to ppo's under the same protocol."""
    runs = {"ppo": ("ppo",)}
    if not args.no_exact:
        runs["att_ppo memory_sample=null"] = ("att_ppo", "memory_sample=null")
    runs.update({f"att_ppo memory_sample={k}": ("att_ppo", f"memory_sample={k}") for k in args.memory_sample})
    runs.update({spec: tuple(spec.split()) for spec in args.also})  # a design: its variant and its overrides
    if args.compile:
        runs = with_compiled(runs)
    start = time.perf_counter()
    for protocol in args.protocols:
        seconds: dict[str, list[float]] = {name: [] for name in runs}
        totals: dict[str, list[dict[str, float]]] = {name: [] for name in runs}
        stages: dict[str, list[dict]] = {name: [] for name in runs}
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        for round_ in range(args.repeats):
            for name, (variant, *extra) in runs.items():
                rows = run_rows(variant, args, "reward_norm=true", *args.override, *extra, busy=protocol == "busy")
                totals[name].append({p: sum(float(r[f"time/{p}_s"]) for r in rows) for p in PHASES})
                seconds[name].append(sum(totals[name][-1].values()))
                stages[name].append(stage_phases(rows))
                print(f"{protocol} round {round_ + 1}/{args.repeats} {name}: {seconds[name][-1]:.0f} s "
                      f"({time.perf_counter() - start:.0f} s elapsed)", file=sys.stderr, flush=True)
        what = ("one run alone" if protocol == "alone" else
                "one run per core, the other core busy with a run of the same kind")
        print(f"\n## {protocol}: {what}\n\n{args.env}, reward_norm=true, {args.frames} frames, "
              f"{args.frames_per_batch} per batch, 1 thread, {args.repeats} interleaved rounds "
              f"(1-minute load average {load:.2f} when the protocol began); seconds per iteration, medians")
        print("| run | iterations | collect s | estimate s | optimise s |\n|---|---|---:|---:|---:|")
        for name in runs:
            for stage in stages[name][0]:
                cells = " | ".join(f"{statistics.median(s[stage][p] for s in stages[name]):.2f}" for p in PHASES)
                print(f"| {name} | {stage[0]}-{stage[1]} | {cells} |")
        ppo = statistics.median(seconds["ppo"])
        print("\n| run | whole run s, median [range] | / ppo | / ppo of the same round, median [range] "
              "| collect share | estimate share | optimise share |\n|---|---:|---:|---:|---:|---:|---:|")
        for name in runs:
            total = statistics.median(seconds[name])
            shares = " | ".join(f"{100 * statistics.median(t[p] / sum(t.values()) for t in totals[name]):.0f}%"
                                for p in PHASES)
            spread = f"[{min(seconds[name]):.0f}, {max(seconds[name]):.0f}]"
            paired = [s / p for s, p in zip(seconds[name], seconds["ppo"])]
            per_round = f"{statistics.median(paired):.2f}x [{min(paired):.2f}, {max(paired):.2f}]"
            print(f"| {name} | {total:.0f} {spread} | {total / ppo:.2f}x | {per_round} | {shares} |")
        print("(whole run: the summed iteration seconds of collect, estimate and optimise; a round runs each "
              "variant once, one after another, so its ratio compares runs that met the same machine)")


def summarise(rows: list[dict[str, str]]) -> tuple[float, dict[str, float]]:
    """Frames/s over the summed phase times of a run's ``metrics.csv`` rows, and each phase's
    mean seconds per iteration over the iterations that ran on the memory at its final size
    (every iteration for ppo; the last one if the memory was still growing).

    Examples:
        >>> row = lambda frames, size, estimate: {"frames": str(frames), "memory/size": size, "time/collect_s": "1",
        ...                                       "time/estimate_s": str(estimate), "time/optimise_s": "1"}
        >>> summarise([row(2000, "2000", 0), row(4000, "4000", 2), row(6000, "4000", 4)])
        (500.0, {'collect': 1.0, 'estimate': 4.0, 'optimise': 1.0})

        6,000 frames in 12 seconds; the third iteration alone ran on the final-size memory.
    """
    seconds = sum(float(r[f"time/{phase}_s"]) for r in rows for phase in PHASES)
    # memory/size is logged after the store: an iteration ran on the final-size memory if the one before ended so
    size = rows[-1]["memory/size"]
    full = rows if size == "" else [r for prev, r in zip(rows, rows[1:]) if prev["memory/size"] == size]
    phases = {phase: statistics.mean(float(r[f"time/{phase}_s"]) for r in full or rows[-1:]) for phase in PHASES}
    return int(rows[-1]["frames"]) / seconds, phases


def run_sb3(args: argparse.Namespace) -> float:
    """Frames/s of Stable-Baselines3 PPO with the same hyperparameters."""
    out = subprocess.run(
        [sys.executable, "-c", SB3_CODE, args.env, str(args.frames), str(args.frames_per_batch),
         "0.99", "0.95"],
        check=True, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    return float(out.stdout.strip().split()[-1])


def main(argv: list[str] | None = None) -> None:
    """The benchmark, from the command line (``argv``: its arguments; None: ``sys.argv[1:]``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", help="gymnasium id (default InvertedPendulum-v5; InvertedDoublePendulum-v5 "
                                      "with --whole-run)")
    parser.add_argument("--frames", type=int, help="frames per run (default 20,000; 100,000 with --whole-run)")
    parser.add_argument("--frames-per-batch", type=int, default=2000)
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--device", default="cpu",
                        help="train.py's device: networks, memory and estimator (e.g. cuda; MuJoCo stays on the CPU)")
    parser.add_argument("--repeats", type=int, default=1, help="interleaved rounds (median reported)")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument("--no-sb3", action="store_true", help="skip the Stable-Baselines3 reference")
    parser.add_argument("--whole-run", action="store_true",
                        help="ppo vs att_ppo on InvertedDoublePendulum-v5, reward_norm, 100k frames, per stage")
    parser.add_argument("--memory-sample", type=int, nargs="*", default=[1500],
                        help="--whole-run: also att_ppo with each of these memory_sample values")
    parser.add_argument("--no-exact", action="store_true",
                        help="--whole-run: leave out att_ppo with the exact critic (memory_sample=null)")
    parser.add_argument("--protocols", nargs="+", default=list(PROTOCOLS), choices=PROTOCOLS,
                        help="--whole-run: alone (one run on the machine) and/or busy (one run per core, the "
                             "other core running one of the same kind)")
    parser.add_argument("--compile", action="store_true",
                        help="also each attention run with compile=true (the critic's step compiled)")
    parser.add_argument("--also", action="append", default=[], metavar="'VARIANT KEY=VALUE ...'",
                        help="--whole-run: also this run, a variant and its overrides, e.g. 'ppo reuse.batches=2' "
                             "(repeatable; its row is named by the string)")
    parser.add_argument("--override", nargs="*", default=[], metavar="KEY=VALUE",
                        help="--whole-run: overrides for every run, e.g. optim.epochs=40 with --frames-per-batch 500 "
                             "--num-envs 4 (a ratio of conf/ratio/)")
    args = parser.parse_args(argv)
    if args.whole_run:
        if args.variants != parser.get_default("variants"):
            parser.error("--whole-run times ppo against att_ppo; --variants does not apply to it")
        args.env = args.env or "InvertedDoublePendulum-v5"
        args.frames = args.frames or 100_000
        whole_run(args)
        return
    args.env = args.env or "InvertedPendulum-v5"
    args.frames = args.frames or 20_000
    if importlib.util.find_spec("stable_baselines3") is not None:  # not a dependency: its reference row if there
        with_sb3 = not args.no_sb3
    else:
        with_sb3 = False
        print("stable_baselines3 is not installed: no reference row", file=sys.stderr)

    runs = {name: (name,) for name in args.variants}
    if args.compile:
        runs = with_compiled(runs)
    names = list(runs) + (["sb3_ppo"] if with_sb3 else [])
    fps: dict[str, list[float]] = {name: [] for name in names}
    phases: dict[str, list[dict[str, float]]] = {name: [] for name in runs}
    second: dict[str, list[float]] = {name: [] for name in runs}
    start = time.perf_counter()
    for round_ in range(args.repeats):
        for name in names:
            if name == "sb3_ppo":
                fps[name].append(run_sb3(args))
            else:
                variant, *extra = runs[name]
                value, split, optimise_2 = run_ours(variant, args, *extra)
                fps[name].append(value)
                phases[name].append(split)
                if optimise_2 is not None:
                    second[name].append(optimise_2)
            print(f"round {round_ + 1}/{args.repeats} {name}: {fps[name][-1]:.0f} frames/s "
                  f"({time.perf_counter() - start:.0f} s elapsed)", file=sys.stderr, flush=True)

    median = {name: statistics.median(values) for name, values in fps.items()}
    print(f"\n{args.env}, {args.frames} frames, {args.frames_per_batch} per batch, "
          f"num_envs={args.num_envs}, 1 thread, median of {args.repeats}; phases: mean seconds per "
          f"iteration once the memory is full")
    extra_head = (" iteration 2 optimise s |", "---:|") if args.compile else ("", "")
    print(f"| run | frames/s | vs ppo | vs sb3_ppo | collect s | estimate s | optimise s |{extra_head[0]}\n"
          f"|---|---:|---:|---:|---:|---:|---:|{extra_head[1]}")
    for name in names:
        vs_ppo = f"{median[name] / median['ppo']:.2f}x" if "ppo" in median else "-"
        vs_sb3 = f"{median[name] / median['sb3_ppo']:.2f}x" if "sb3_ppo" in median else "-"
        split = " | ".join(f"{statistics.median(p[phase] for p in phases[name]):.3f}" for phase in PHASES) \
            if name in phases else "- | - | -"
        if args.compile:
            split += f" | {statistics.median(second[name]):.3f}" if second.get(name) else " | -"
        print(f"| {name} | {median[name]:.0f} | {vs_ppo} | {vs_sb3} | {split} |")


if __name__ == "__main__":
    main()
