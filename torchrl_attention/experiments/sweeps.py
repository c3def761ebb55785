"""What a sweep preset runs, which of its runs a sweep has finished, what they cost, and the copy
of their small files that gets committed.

A sweep that runs in sittings (``experiment=thesis9``: 225 runs on a 2-core machine) is at any
time part done. :func:`preset_runs` expands a preset's sweep grid into the runs it names, so a
table can say which are missing instead of crossing only the values it has seen;
:func:`collect_runs` copies the small files of the finished runs (the ones that get committed,
never checkpoints); :func:`run_costs` reads what each finished run cost from its own
``metrics.csv`` (``time/wall_s``).
"""

from __future__ import annotations

import itertools
import math
import shutil
from pathlib import Path

import numpy as np

from torchrl_attention.experiments.groups import expected_against_found
from torchrl_attention.experiments.run_folders import (
    COMPLETE,
    FAILED,
    FAILED_FILE,
    INVALID,
    MISSING,
    NO_FINAL_EVAL,
    PARTIAL,
    find_run_dirs,
    read_run,
)
from torchrl_attention.training.machine import MACHINE_FILE

__all__ = ["SMALL_FILES", "collect_runs", "expected_status", "preset_runs", "run_costs"]

#: A run's files that :func:`collect_runs` copies (each when present): what the tables, the
#: figures and ``skip_complete`` read, and the composed config. Checkpoints and logs stay behind.
_RANK = {COMPLETE: 0, NO_FINAL_EVAL: 1, PARTIAL: 2, FAILED: 3, MISSING: 4, INVALID: 5}

_TEXT = {NO_FINAL_EVAL: "no final_eval.json", PARTIAL: "partial", FAILED: "failed (failed.json)",
         MISSING: "started, nothing logged", INVALID: "config unreadable"}

SMALL_FILES = ("metrics.csv", "final_eval.json", FAILED_FILE, MACHINE_FILE, ".hydra/config.yaml",
               ".hydra/overrides.yaml")


def preset_runs(experiment: str, *, config_dir: str | Path) -> list[tuple]:
    """Every run an experiment preset sweeps, as ``(env_name, variant, reward_norm, seed)``.

    The preset's ``hydra.sweeper.params`` are expanded as Hydra's basic sweeper does (a cross
    product; ``range(5)`` and comma lists), and each combination is composed, so config groups
    that set several keys (``cell=att_ppo_raw``) give the values a run gets.

    Args:
        experiment: a preset of ``torchrl_attention/conf/experiment/`` (``"thesis9"``).
        config_dir: the ``torchrl_attention/conf/`` folder.

    Returns:
        list of ``(env_name, variant, reward_norm, seed)``, sorted, without repeats.

    Examples:
        >>> from torchrl_attention.conf import CONFIG_DIR as conf
        >>> runs = preset_runs("quick", config_dir=conf)
        >>> len(runs), runs[0]
        (36, ('InvertedDoublePendulum-v5', 'att_critic', False, 0))
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.override_parser.overrides_parser import OverridesParser

    import torchrl_attention.training.config  # noqa: F401  (registers torchrl_attention/conf/config.yaml's schema, train_schema)

    if not isinstance(experiment, str) or not experiment:
        raise ValueError(f"experiment must be a preset name, got {experiment!r}")
    config_dir = Path(config_dir).resolve()
    if not (config_dir / "experiment" / f"{experiment}.yaml").is_file():
        raise ValueError(f"experiment {experiment!r}: no {config_dir / 'experiment' / (experiment + '.yaml')}")
    parser = OverridesParser.create()
    with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
        preset = compose("config", overrides=[f"experiment={experiment}"], return_hydra_config=True)
        params = preset.hydra.sweeper.params or {}
        grid = {}
        for key, value in params.items():
            (override,) = parser.parse_overrides([f"{key}={value}"])
            grid[key] = [str(v) for v in override.sweep_iterator()]
        seeds = [int(s) for s in grid.pop("seed", [preset.seed])]
        runs = set()
        for values in itertools.product(*grid.values()):  # composing per seed too would be 5x slower
            overrides = [f"experiment={experiment}", *(f"{k}={v}" for k, v in zip(grid, values))]
            cfg = compose("config", overrides=overrides)
            runs.update((cfg.env.name, cfg.variant.name, bool(cfg.reward_norm), seed) for seed in seeds)
    return sorted(runs)


def collect_runs(source: str | Path, destination: str | Path) -> list[Path]:
    """Copy the small files of every finished run under ``source`` into ``destination``.

    A run is finished when it is complete (every iteration in ``metrics.csv`` and
    ``final_eval.json``) or failed (``failed.json``: its error is worth keeping); partial runs
    are left out (the next sitting continues them). Each run keeps its path relative to
    ``source``; the files of :data:`SMALL_FILES` are copied. A run whose copy in ``destination`` is
    already complete is left as it is: a resumed sweep's Hydra rewrites a skipped run's
    ``.hydra/overrides.yaml`` before the run is skipped, and a run copied in from another sweep
    would lose the record of where it was made. A failed copy is replaced.

    Args:
        source: a sweep folder (``multirun/thesis9``).
        destination: where the copies go (``docs/results/thesis9/runs``); created if absent.

    Returns:
        list of the run folders written under ``destination``, sorted (not those kept as they were).

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     collect_runs(Path(tmp) / "sweep", Path(tmp) / "copy")
        []
    """
    source, destination = Path(source), Path(destination)
    if source.exists() and not source.is_dir():
        raise ValueError(f"source must be a folder, got the file {source}")
    if destination.resolve() == source.resolve() or source.resolve() in destination.resolve().parents:
        raise ValueError(f"destination {destination} must not be source {source} or inside it")
    written = []
    for run_dir in find_run_dirs([source]) if source.is_dir() else []:
        target = destination / run_dir.relative_to(source.resolve())
        if target.is_dir() and read_run(target).status == COMPLETE:
            continue  # kept as it is (and its source not read again)
        if read_run(run_dir).status not in (COMPLETE, FAILED):
            continue
        for name in SMALL_FILES:
            if (run_dir / name).is_file():
                (target / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(run_dir / name, target / name)
        written.append(target)
    return sorted(written)


def run_costs(runs) -> list[dict]:
    """Wall time of the complete runs, per ``(env_name, variant, reward_norm)``.

    A run's cost is the last ``time/wall_s`` of its ``metrics.csv``: seconds from the run's start
    to its last iteration (environment creation and the final evaluation are not in it; a run
    continued from a checkpoint counts its sittings' training time, not the pause).

    Args:
        runs (sequence of Run): as :func:`torchrl_attention.experiments.run_folders.load_runs` gives.

    Returns:
        list of dict rows, sorted by task, variant, reward_norm: ``env_name``, ``variant``,
        ``reward_norm``, ``runs``, ``mean_s``, ``min_s``, ``max_s``, ``total_s``; and a last row
        with ``env_name`` ``"all"`` summing every complete run (``None`` for the per-run columns).

    Examples:
        >>> run_costs([])
        [{'env_name': 'all', 'variant': None, 'reward_norm': None, 'runs': 0, 'mean_s': None, 'min_s': None, 'max_s': None, 'total_s': 0.0}]
    """
    seconds: dict[tuple, list[float]] = {}
    for run in runs:
        wall = run.metrics.get("time/wall_s")
        if run.status != COMPLETE or wall is None or not np.isfinite(wall).any():
            continue
        last = float(wall[np.isfinite(wall)][-1])
        seconds.setdefault((run.env_name, run.variant, run.reward_norm), []).append(last)
    rows = [
        {"env_name": env, "variant": variant, "reward_norm": reward_norm, "runs": len(s),
         "mean_s": sum(s) / len(s), "min_s": min(s), "max_s": max(s), "total_s": math.fsum(s)}
        for (env, variant, reward_norm), s in sorted(seconds.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2]))
    ]
    total = math.fsum(r["total_s"] for r in rows)
    rows.append({"env_name": "all", "variant": None, "reward_norm": None, "runs": sum(r["runs"] for r in rows),
                 "mean_s": None, "min_s": None, "max_s": None, "total_s": total})
    return rows


def expected_status(runs, expected, *, preset: str) -> tuple[list[str], list[str]]:
    """How far a sweep is: a header line counting the expected runs that are complete, and one note
    per task and cell with runs that are not (never started, partial, failed, ...).

    Args:
        runs (sequence of Run): every run found.
        expected (sequence of tuple): ``(env_name, variant, reward_norm, seed)`` of every run the
            sweep should have (:func:`preset_runs`).
        preset: its name, for the text.

    Returns:
        ``(header, notes)``: lists of Markdown lines. Runs found that the preset does not name are
        noted too (they are still used by the tables).

    Examples:
        >>> header, notes = expected_status([], [("Hopper-v5", "ppo", True, 0)], preset="demo")
        >>> header[0]
        '**0 of 1 runs of `experiment=demo` complete** (0 partial or unfinished, 0 failed, 1 not started): the tables use the complete runs only.'
        >>> notes
        ['not complete: Hopper-v5 / ppo / reward_norm=True: seed 0 not started']
    """
    if not expected:
        raise ValueError("expected must name at least one run")
    status = {}
    for run in runs:
        key = (run.env_name, run.variant, run.reward_norm, run.seed)
        if key not in status or _RANK[run.status] < _RANK[status[key]]:
            status[key] = run.status  # the best of repeated runs
    pairs, extra = expected_against_found(sorted(set(expected)), status)
    counts = {"complete": 0, "failed": 0, "started": 0, "absent": 0}
    by_group: dict[tuple, list[str]] = {}
    for key, found in pairs:
        kind = ("complete" if found == COMPLETE else "failed" if found == FAILED
                else "absent" if found is None else "started")
        counts[kind] += 1
        if kind != "complete":
            text = "not started" if found is None else _TEXT[found]
            by_group.setdefault(key[:3], []).append(f"seed {key[3]} {text}")
    header = [
        f"**{counts['complete']} of {len(pairs)} runs of `experiment={preset}` complete** "
        f"({counts['started']} partial or unfinished, {counts['failed']} failed, {counts['absent']} not started): "
        "the tables use the complete runs only."
    ]
    notes = [f"not complete: {env} / {variant} / reward_norm={rn}: {', '.join(seeds)}"
             for (env, variant, rn), seeds in by_group.items()]
    notes += [f"found, not in `experiment={preset}`: {e} / {v} / reward_norm={n} / seed={s}" for e, v, n, s in extra]
    return header, notes
