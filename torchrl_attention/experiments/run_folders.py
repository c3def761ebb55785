"""Read training run directories into a tidy list of runs, and say which are unusable.

A run is a Hydra run directory holding ``.hydra/config.yaml`` and, once it has
logged, ``metrics.csv`` (one row per iteration, an empty cell where a value is
absent) and, once it has finished, ``final_eval.json`` (the run conventions of
``scripts/train.py``). ``metrics.csv`` is read by
:func:`torchrl_attention.training.metrics.read_metrics_csv`, beside the logger that
writes it (also importable from here). Runs are found by walking the given directories for
``.hydra/config.yaml``; what a run is (task, variant, seed, reward
normalisation) is read from its config, never from directory names.

The config keys read are ``env.name``, ``variant.name``, ``seed``,
``reward_norm``, ``total_frames`` and ``frames_per_batch``; :func:`run_overrides` reads the
command-line overrides a run was started with (:func:`cell_of`: its ``cell``). Runs are put in
groups by :mod:`torchrl_attention.experiments.groups`; the statistics over them are in
:mod:`torchrl_attention.experiments.tables`, the numbers themselves in
:mod:`torchrl_attention.experiments.stats`. Besides that reader, only the standard library,
numpy, and omegaconf are used.

**Failed runs.** A run that fails leaves ``failed.json`` in its directory
(:func:`torchrl_attention.experiments.failures.record_failure`: the error, its
traceback); :func:`read_run` gives such a run the status ``failed``.
"""

from __future__ import annotations


import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torchrl_attention.training.metrics import read_metrics_csv

__all__ = ["Run", "cell_of", "find_run_dirs", "load_runs", "read_run", "run_overrides", "select_runs"]

#: Status of a run, from best to worst.
COMPLETE = "complete"  # all expected rows and final_eval.json
NO_FINAL_EVAL = "no_final_eval"  # all expected rows, no final_eval.json (in its final eval, or crashed there)
PARTIAL = "partial"  # fewer rows than total_frames / frames_per_batch (still running, or killed)
FAILED = "failed"  # failed.json: the run raised (its error is in the file)
MISSING = "missing"  # no metrics.csv, or no data row in it
INVALID = "invalid"  # config unreadable or lacking a key: cannot be grouped

#: The marker a failed run leaves in its directory.
FAILED_FILE = "failed.json"

_CONFIG_KEYS = {
    "env_name": ("env.name", str),
    "variant": ("variant.name", str),
    "seed": ("seed", int),
    "reward_norm": ("reward_norm", bool),
    "total_frames": ("total_frames", int),
    "frames_per_batch": ("frames_per_batch", int),
}


@dataclass(frozen=True, eq=False)
class Run:
    """One training run: its config fields, its metrics and what is wrong with it.

    Attributes:
        path: the run directory.
        env_name, variant, seed, reward_norm, total_frames, frames_per_batch:
            from ``.hydra/config.yaml`` (``None`` when unreadable).
        metrics: column name -> float64 array over rows (``NaN`` for an empty cell).
        final_eval: the content of ``final_eval.json``, or ``None``.
        status: one of ``complete``, ``no_final_eval``, ``partial``, ``missing``, ``invalid``.
        problems: human-readable reasons behind a status other than ``complete``.
    """

    path: Path
    env_name: str | None = None
    variant: str | None = None
    seed: int | None = None
    reward_norm: bool | None = None
    total_frames: int | None = None
    frames_per_batch: int | None = None
    metrics: dict = field(default_factory=dict)
    final_eval: dict | None = None
    status: str = INVALID
    problems: tuple = ()

    @property
    def num_rows(self) -> int:
        """Number of logged rows (iterations)."""
        return int(self.metrics["frames"].size) if "frames" in self.metrics else 0

    @property
    def expected_rows(self) -> int | None:
        """``ceil(total_frames / frames_per_batch)``, or ``None`` if unknown."""
        if not self.total_frames or not self.frames_per_batch or self.total_frames <= 0 or self.frames_per_batch <= 0:
            return None
        return math.ceil(self.total_frames / self.frames_per_batch)

    @property
    def group(self) -> tuple:
        """``(reward_norm, env_name, variant)``: the runs of a group differ only by seed."""
        return (self.reward_norm, self.env_name, self.variant)

    @property
    def display_path(self) -> str:
        """The run directory relative to the working directory when below it (tables that get
        committed name no machine's absolute paths), absolute otherwise."""
        try:
            return str(self.path.relative_to(Path.cwd().resolve()))
        except ValueError:
            return str(self.path)

    def describe(self) -> str:
        """One line naming the run by its config and path."""
        return (
            f"{self.env_name} / {self.variant} / seed={self.seed} / reward_norm={self.reward_norm} "
            f"({self.display_path})"
        )


def find_run_dirs(sweep_dirs) -> list[Path]:
    """Every directory under ``sweep_dirs`` (themselves included) holding ``.hydra/config.yaml``.

    Args:
        sweep_dirs (sequence of path-like): directories to walk (symlinks are not followed).

    Returns:
        list[Path]: the run directories, sorted, without duplicates.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     (Path(tmp) / "a" / "3" / ".hydra").mkdir(parents=True)
        ...     _ = (Path(tmp) / "a" / "3" / ".hydra" / "config.yaml").write_text("seed: 3\\n")
        ...     print([p.name for p in find_run_dirs([tmp])])
        ['3']
    """
    if isinstance(sweep_dirs, (str, os.PathLike)):
        raise ValueError("sweep_dirs must be a sequence of directories, not one path")
    found = set()
    for top in sweep_dirs:
        top = Path(top)
        if not top.is_dir():
            raise ValueError(f"sweep_dirs: {top} is not a directory")
        for dirpath, dirnames, _ in os.walk(top):
            if (Path(dirpath) / ".hydra" / "config.yaml").is_file():
                found.add(Path(dirpath).resolve())
            dirnames[:] = sorted(d for d in dirnames if d != ".hydra")
    return sorted(found)


def _read_config(path: Path) -> tuple[dict, list[str]]:
    from omegaconf import OmegaConf  # installed with hydra-core

    try:
        cfg = OmegaConf.load(path)
    except Exception as err:  # any YAML or OmegaConf error makes the run unusable, not the analysis
        return {}, [f"config.yaml unreadable: {type(err).__name__}: {err}"]
    fields, problems = {}, []
    for name, (key, kind) in _CONFIG_KEYS.items():
        try:
            value = OmegaConf.select(cfg, key, default=None)
        except Exception as err:
            problems.append(f"config key {key} unresolvable: {err}")
            continue
        if value is None:
            problems.append(f"config key {key} missing")
        elif kind is bool and not isinstance(value, bool):
            problems.append(f"config key {key} is not a bool: {value!r}")
        elif kind is int and (isinstance(value, bool) or not isinstance(value, int)):
            problems.append(f"config key {key} is not an int: {value!r}")
        elif kind is str and not isinstance(value, str):
            problems.append(f"config key {key} is not a string: {value!r}")
        else:
            fields[name] = value
    return fields, problems


def read_run(run_dir) -> Run:
    """Read one run directory; never raises for a broken or unfinished run.

    Args:
        run_dir (path-like): a directory holding ``.hydra/config.yaml``.

    Returns:
        Run: with ``status`` and ``problems`` saying what is missing.

    Examples:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp()); (d / ".hydra").mkdir()
        >>> _ = (d / ".hydra" / "config.yaml").write_text("env:\\n  name: Hopper-v5\\nvariant:\\n  name: ppo\\nseed: 2\\n"
        ...                                               "reward_norm: true\\ntotal_frames: 100\\nframes_per_batch: 50\\n")
        >>> run = read_run(d)
        >>> run.group, run.seed, run.status, run.problems
        ((True, 'Hopper-v5', 'ppo'), 2, 'missing', ('no metrics.csv', 'no final_eval.json'))
    """
    run_dir = Path(run_dir)
    fields, problems = _read_config(run_dir / ".hydra" / "config.yaml")
    metrics = {}
    if (run_dir / "metrics.csv").is_file():
        metrics, csv_problems = read_metrics_csv(run_dir / "metrics.csv")
        problems += csv_problems
    else:
        problems.append("no metrics.csv")
    final_eval = None
    if (run_dir / "final_eval.json").is_file():
        try:
            final_eval = json.loads((run_dir / "final_eval.json").read_text())
        except ValueError as err:
            problems.append(f"final_eval.json unreadable: {err}")
    else:
        problems.append("no final_eval.json")
    failure = None
    if (run_dir / FAILED_FILE).is_file():
        try:
            failure = json.loads((run_dir / FAILED_FILE).read_text()).get("error", "unknown error")
        except (ValueError, AttributeError):
            failure = f"{FAILED_FILE} unreadable"
        problems.insert(0, failure)
    run = Run(path=run_dir, metrics=metrics, final_eval=final_eval, **fields)
    if len(fields) < len(_CONFIG_KEYS):
        status = INVALID
    elif failure is not None:
        status = FAILED
        if run.expected_rows is not None and run.num_rows < run.expected_rows:
            problems.append(f"{run.num_rows}/{run.expected_rows} rows")
    elif run.num_rows == 0:
        status = MISSING
        if metrics:
            problems.append("metrics.csv has no data row")
    elif run.expected_rows is not None and run.num_rows < run.expected_rows:
        status = PARTIAL
        problems.append(f"{run.num_rows}/{run.expected_rows} rows")
    elif final_eval is None:
        status = NO_FINAL_EVAL
    else:
        status = COMPLETE
    return Run(path=run_dir, metrics=metrics, final_eval=final_eval, status=status, problems=tuple(problems), **fields)


def run_overrides(run_dir) -> dict[str, str]:
    """The command-line overrides a run was started with (``.hydra/overrides.yaml``), as key -> value.

    Hydra writes them next to the composed config; ``+``/``~`` prefixes are kept in the key.
    An unreadable or absent file gives ``{}``.

    Args:
        run_dir (path-like): the run directory.

    Returns:
        dict: override key -> its value, as text.

    Examples:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp()); (d / ".hydra").mkdir()
        >>> _ = (d / ".hydra" / "overrides.yaml").write_text("[seed=3, optim.clip_grad=joint]")
        >>> run_overrides(d)
        {'seed': '3', 'optim.clip_grad': 'joint'}
    """
    from omegaconf import OmegaConf

    try:
        items = OmegaConf.to_container(OmegaConf.load(Path(run_dir) / ".hydra" / "overrides.yaml"))
    except (OSError, ValueError):
        return {}
    out = {}
    for item in items or []:
        key, _, value = str(item).partition("=")
        out[key] = value
    return out


def cell_of(run) -> str:
    """The cell a run was started with: its ``cell`` override (``.hydra/overrides.yaml``), its variant if none.

    The name by which a screening tells designs of one variant apart
    (:func:`~torchrl_attention.experiments.comparisons.design_of`) and ``plot_columns --by cell`` groups runs.

    Args:
        run (Run): a run whose folder holds its overrides.

    Returns:
        str: the ``cell`` override's value, or ``run.variant``.

    Examples:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp()); (d / ".hydra").mkdir()
        >>> cell_of(Run(d, "A-v5", "att_ppo", 0, True))
        'att_ppo'
        >>> _ = (d / ".hydra" / "overrides.yaml").write_text("[seed=0, cell=att_ppo_rn_learned]")
        >>> cell_of(Run(d, "A-v5", "att_ppo", 0, True))
        'att_ppo_rn_learned'
    """
    return run_overrides(run.path).get("cell", run.variant)


def load_runs(sweep_dirs, *, progress: bool = False) -> list[Run]:
    """Find and read every run under ``sweep_dirs``.

    Args:
        sweep_dirs (sequence of path-like): directories to walk.

    Keyword Args:
        progress (bool): print a line every 50 runs read.

    Returns:
        list[Run]: in path order, broken runs included (see ``Run.status``).

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     (Path(tmp) / "1" / ".hydra").mkdir(parents=True)
        ...     _ = (Path(tmp) / "1" / ".hydra" / "config.yaml").write_text("seed: 1\\n")
        ...     [(r.seed, r.status) for r in load_runs([tmp])]
        [(1, 'invalid')]
    """
    dirs = find_run_dirs(sweep_dirs)
    runs = []
    for i, run_dir in enumerate(dirs):
        runs.append(read_run(run_dir))
        if progress and (i + 1) % 50 == 0:
            print(f"read {i + 1}/{len(dirs)} runs", flush=True)
    return runs


def select_runs(runs, *, metric: str, include_partial: bool = False) -> tuple[list[Run], list[str]]:
    """The runs an analysis of ``metric`` can use, and a note for every other problem.

    Used: runs whose status is ``complete`` or ``no_final_eval`` (training
    rows all logged), plus ``partial`` ones if ``include_partial`` (never
    ``failed`` ones: they are listed with their error), that have
    at least one value of ``metric``. Of several runs with the same task,
    variant, reward_norm and seed, the first in path order among the best
    status is used and the others are reported as duplicates.

    Args:
        runs (sequence of Run): as from :func:`load_runs`.

    Keyword Args:
        metric (str): the metrics.csv column to analyse.
        include_partial (bool): also use runs that have not logged all their rows.

    Returns:
        (used, notes): the used runs (path order) and one line per problem.

    Examples:
        >>> runs = [Run(Path("a"), "Hopper-v5", "ppo", 0, True, status=COMPLETE, metrics={"m": np.array([1.0])}),
        ...         Run(Path("b"), "Hopper-v5", "ppo", 0, True, status=COMPLETE, metrics={"m": np.array([2.0])}),
        ...         Run(Path("c"), "Hopper-v5", "ppo", 1, True, status=PARTIAL, problems=("1/2 rows",))]
        >>> used, notes = select_runs(runs, metric="m")
        >>> [str(r.path) for r in used], notes[0]
        (['a'], 'excluded (duplicate of a): Hopper-v5 / ppo / seed=0 / reward_norm=True (b)')
    """
    usable_status = {COMPLETE, NO_FINAL_EVAL} | ({PARTIAL} if include_partial else set())
    order = [COMPLETE, NO_FINAL_EVAL, PARTIAL, FAILED, MISSING, INVALID]
    used, notes, seen = [], [], {}
    for run in sorted(runs, key=lambda r: (order.index(r.status), str(r.path))):
        if run.status not in usable_status:
            if run.status == INVALID:
                notes.append(f"excluded ({run.status}: {'; '.join(run.problems)}): {run.path}")
            else:
                notes.append(f"excluded ({run.status}: {'; '.join(run.problems)}): {run.describe()}")
            continue
        key = run.group + (run.seed,)
        if key in seen:
            notes.append(f"excluded (duplicate of {seen[key].path}): {run.describe()}")
            continue
        values = run.metrics.get(metric)
        if values is None or np.isnan(values).all():
            notes.append(f"excluded (no value of {metric}): {run.describe()}")
            continue
        seen[key] = run
        used.append(run)
        if run.status != COMPLETE:
            notes.append(f"used ({run.status}: {'; '.join(run.problems)}): {run.describe()}")
    return sorted(used, key=lambda r: str(r.path)), notes
