"""``metrics.csv``: a TorchRL logger that writes one row per training iteration.

TorchRL's :class:`~torchrl.record.loggers.CSVLogger` writes one file per
metric (``scalars/<name>.csv``). The analysis side of this project reads one
table per run, one row per iteration, one column per metric, an empty cell
where a value is absent (no episode finished, no evaluation that iteration).
:class:`MetricsTable` is that table as a :class:`~torchrl.record.loggers.Logger`,
so the training loop logs to it exactly as it logs to any TorchRL backend;
:func:`read_metrics_csv` reads the table back (``skip_complete``'s check of a finished run,
:mod:`torchrl_attention.experiments`' run folders).
"""
from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from torchrl.record.loggers import Logger

__all__ = ["COLUMNS", "LEARNING_COLUMNS", "MetricsTable", "make_backend_logger", "read_metrics_csv"]

#: ``metrics.csv``'s columns, in order: an interface (docs/training.md, "metrics.csv columns", gives
#: each its meaning; ``torchrl_attention.experiments`` reads them back).
COLUMNS = (
    "iteration", "frames",
    "train/episode_return", "train/episodes", "eval/episode_return",
    "loss/objective", "loss/critic", "loss/entropy", "loss/bisim", "loss/total",
    "train/entropy", "train/kl_approx", "train/clip_fraction", "train/grad_norm",
    "train/grad_norm_actor", "train/grad_norm_critic", "train/adam_step_actor", "train/adam_step_critic",
    "train/advantage_std", "train/spread_signal", "train/value_target_mean", "train/reward_scale",
    "memory/size", "estimate/solver_iterations", "estimate/solver_residual", "estimate/beta_ret",
    "critic/beta", "critic/explained_variance", "critic/explained_variance_mc",
    "shadow/explained_variance", "shadow/explained_variance_mc", "shadow/loss",
    "reuse/samples", "reuse/total_variation", "reuse/actor_lr",
    "time/collect_s", "time/estimate_s", "time/optimise_s", "time/fps", "time/wall_s",
)

#: The columns a seed determines (all but the ``time/`` ones): a resumed run, or the same
#: seed on the same machine, writes these identically.
LEARNING_COLUMNS = tuple(c for c in COLUMNS if not c.startswith("time/"))


class MetricsTable(Logger):
    """One CSV row per logged step, columns fixed at construction.

    Args:
        path (str): the CSV file (``<run dir>/metrics.csv``); its folder is created.
        columns (sequence of str): the column names, in order.

    Keyword Args:
        rows (sequence of mappings, optional): rows already logged (a resumed
            run): the file is rewritten with them first. Defaults to none (a new
            file with only the header).

    :meth:`log_metrics` writes a row at once (and flushes); :meth:`log_scalar`
    fills the row of its step, written when a later step is logged or at
    :meth:`flush`. A metric that is not a column raises ``ValueError``; a
    column with no value, or a NaN, is an empty cell. :attr:`rows` keeps every
    row written (as strings), which is what a checkpoint stores.

    Examples:
        >>> import tempfile
        >>> from pathlib import Path
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     table = MetricsTable(Path(tmp) / "metrics.csv", ["frames", "loss/critic"])
        ...     _ = table.log_metrics({"frames": 200, "loss/critic": 0.5}, step=1)
        ...     _ = table.log_metrics({"frames": 400}, step=2)
        ...     table.close()
        ...     print((Path(tmp) / "metrics.csv").read_text().strip())
        frames,loss/critic
        200,0.5
        400,
    """

    def __init__(
        self, path: str, columns: Sequence[str], *, rows: Sequence[Mapping[str, str]] = ()
    ) -> None:
        self.path = os.fspath(path)
        self.columns = list(columns)
        if len(set(self.columns)) != len(self.columns):
            raise ValueError(f"columns must be distinct, got {self.columns}")
        self.rows: list[dict[str, str]] = []
        self._pending: dict[str, str] = {}
        self._pending_step: int | None = None
        super().__init__(exp_name=os.path.basename(self.path),
                         log_dir=os.path.dirname(self.path) or ".")
        for row in rows:
            self._write_row({k: str(v) for k, v in row.items()})

    def _create_experiment(self):
        os.makedirs(self.log_dir, exist_ok=True)
        self._file = open(self.path, "w", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns)
        self._writer.writeheader()
        self._file.flush()
        return self._file

    @staticmethod
    def _cell(value: Any) -> str:
        if value is None:
            return ""
        if hasattr(value, "item"):
            value = value.item()
        if isinstance(value, float):
            return "" if math.isnan(value) else repr(value)
        return str(value)

    def _write_row(self, row: Mapping[str, str]) -> None:
        unknown = set(row) - set(self.columns)
        if unknown:
            raise ValueError(f"metrics {sorted(unknown)} are not columns of {self.path}")
        full = {c: row.get(c, "") for c in self.columns}
        self._writer.writerow(full)
        self._file.flush()
        self.rows.append(full)

    def log_scalar(self, name: str, value: float, step: int | None = None) -> None:
        """Set ``name`` in the row of ``step`` (written when another step begins)."""
        if name not in self.columns:
            raise ValueError(f"metric {name!r} is not a column of {self.path}")
        if self._pending and step != self._pending_step:
            self.flush()
        self._pending_step = step
        self._pending[name] = self._cell(value)

    def log_metrics(self, metrics: Mapping[str, Any], step: int | None = None, **kwargs: Any) -> dict:
        """Write one row with ``metrics`` (missing columns empty) and flush it."""
        if self._pending:
            self.flush()
        row = {name: self._cell(value) for name, value in metrics.items()}
        self._write_row(row)
        return dict(metrics)

    def flush(self, timeout: float | None = None) -> None:
        """Write the pending :meth:`log_scalar` row, if any."""
        if self._pending:
            pending, self._pending = self._pending, {}
            self._write_row(pending)
        if not self._file.closed:
            self._file.flush()

    def shutdown(self, timeout: float | None = None) -> None:
        """Flush and close the file."""
        if not self._file.closed:
            self.flush()
            self._file.close()
        self._service_shutdown = True

    def log_video(self, name: str, video: Any, step: int | None = None, **kwargs: Any) -> None:
        raise NotImplementedError("MetricsTable holds scalars only")

    def log_histogram(self, name: str, data: Sequence, **kwargs: Any) -> None:
        raise NotImplementedError("MetricsTable holds scalars only")

    def log_hparams(self, cfg: Any) -> None:
        """Hyperparameters live in Hydra's ``.hydra/config.yaml``; nothing to write."""

    def __repr__(self) -> str:
        return f"MetricsTable(path={self.path!r}, columns={len(self.columns)}, rows={len(self.rows)})"


def make_backend_logger(cfg: Any, run_dir: str | os.PathLike) -> Logger | None:
    """The TorchRL logger of ``cfg.logger.backend`` (csv, tensorboard, wandb, or none).

    It receives the same metrics as ``metrics.csv``; ``csv`` writes TorchRL's
    per-metric files under ``<run_dir>/torchrl_logs/``.

    Examples:
        >>> import tempfile
        >>> from omegaconf import OmegaConf
        >>> make_backend_logger(OmegaConf.create({"logger": {"backend": None}}), tempfile.gettempdir()) is None
        True
    """
    from torchrl.record.loggers import get_logger

    backend = cfg.logger.backend
    if not backend:
        return None
    kwargs = {}
    if backend == "wandb":
        kwargs["wandb_kwargs"] = {"project": cfg.logger.get("project"), "dir": os.fspath(run_dir)}
    return get_logger(backend, logger_name=os.path.join(os.fspath(run_dir), "torchrl_logs"),
                      experiment_name=f"{cfg.env.name}_{cfg.variant.name}_seed{cfg.seed}", **kwargs)


def read_metrics_csv(path) -> tuple[dict, list[str]]:
    """Read ``metrics.csv`` into float64 columns (``NaN`` for an empty or unparsable cell).

    A last line without a newline is being written by a live run and is
    dropped; rows with no ``frames`` value are dropped.

    Args:
        path (path-like): the csv file; its first line names the columns.

    Returns:
        (columns, problems): column name -> array over the kept rows, and
        notes on what was dropped.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     p = Path(tmp) / "metrics.csv"
        ...     _ = p.write_text("iteration,frames,train/episode_return\\n0,100,\\n1,200,5.5\\n2,30")
        ...     cols, problems = read_metrics_csv(p)
        >>> print(cols["frames"].tolist(), cols["train/episode_return"].tolist())
        [100.0, 200.0] [nan, 5.5]
        >>> problems
        ['dropped a last line still being written']
    """
    text = Path(path).read_text()
    problems = []
    lines = text.splitlines()
    if text and not text.endswith("\n") and len(lines) > 1:
        lines = lines[:-1]
        problems.append("dropped a last line still being written")
    reader = csv.reader(lines)
    header = next(reader, None)
    if not header:
        return {}, problems + ["metrics.csv has no header"]
    rows = []
    for row in reader:
        values = []
        for i in range(len(header)):
            cell = row[i].strip() if i < len(row) else ""
            try:
                values.append(float(cell) if cell else math.nan)
            except ValueError:
                values.append(math.nan)
        rows.append(values)
    table = np.asarray(rows, dtype=np.float64).reshape(len(rows), len(header))
    columns = {name: table[:, i].copy() for i, name in enumerate(header)}
    if "frames" not in columns:
        return {}, problems + ["metrics.csv has no 'frames' column"]
    keep = ~np.isnan(columns["frames"])
    if not keep.all():
        problems.append(f"dropped {int((~keep).sum())} rows without a frames value")
        columns = {name: col[keep] for name, col in columns.items()}
    return columns, problems
