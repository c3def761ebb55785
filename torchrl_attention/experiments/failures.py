"""Failed runs: the ``failed.json`` a failing run leaves, and the sweep's report of them.

A run that fails leaves ``failed.json`` in its directory (:func:`record_failure`: the error,
its traceback). In a multirun the failing job does not raise, so Hydra goes on with the other
jobs and keeps their results; at the end of the sweep :class:`FailedJobsReport` (a Hydra
callback, ``torchrl_attention/conf/config.yaml``) lists the failed jobs and the sweep exits with status 1.
:func:`torchrl_attention.experiments.run_folders.read_run` gives such a run the status ``failed``.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

from torchrl_attention.experiments.run_folders import FAILED_FILE, find_run_dirs

__all__ = ["FailedJobsReport", "record_failure"]

log = logging.getLogger(__name__)



@contextmanager
def record_failure(run_dir: str | os.PathLike, *, keep_going: bool) -> Iterator[None]:
    """Leave ``failed.json`` in ``run_dir`` when the body fails; with ``keep_going``, do not raise.

    A stale ``failed.json`` (from an earlier attempt in the same directory) is removed on
    entry. A failure is an exception or a ``SystemExit`` with a non-zero status (a script's
    ``sys.exit("message")``); ``failed.json`` holds its one-line ``error``, its ``type``,
    the ``traceback`` and the ``time``, and the traceback is also logged at INFO (the run's
    log file under :func:`torchrl_attention.training.progress.log_to_file`). Then it is re-raised,
    or, with ``keep_going`` (a multirun job: the sweep goes on), the error is printed on one
    line to stderr and the context exits normally. ``KeyboardInterrupt`` always propagates.

    Args:
        run_dir (path-like): the run directory.

    Keyword Args:
        keep_going (bool): report the failure instead of raising it.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     with record_failure(tmp, keep_going=True):
        ...         raise RuntimeError("simulator exploded")
        ...     print(json.loads((Path(tmp) / FAILED_FILE).read_text())["error"])
        RuntimeError: simulator exploded
    """
    marker = Path(run_dir) / FAILED_FILE
    marker.unlink(missing_ok=True)
    try:
        yield
    except (Exception, SystemExit) as err:
        if isinstance(err, SystemExit) and err.code in (None, 0):
            raise
        if isinstance(err, SystemExit):
            error = str(err.code)
        else:
            error = f"{type(err).__name__}: {err}"
        error = error.strip().splitlines()[0] if error.strip() else type(err).__name__
        trace = traceback.format_exc()
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(json.dumps({
            "error": error, "type": type(err).__name__, "traceback": trace,
            "time": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }, indent=2) + "\n")
        log.info("the run failed:\n%s", trace)
        if not keep_going:
            raise
        print(f"{error} (this job failed and left {marker}; the sweep goes on)", file=sys.stderr, flush=True)


class FailedJobsReport(Callback):
    """Hydra callback: at the end of a multirun, list the jobs that left ``failed.json`` and exit 1.

    Hydra's sweeper raises the first failed job's exception once the whole batch has run, and
    a job's ``sys.exit`` stops a sweep at once; the training script instead catches its own
    failure (:func:`record_failure` with ``keep_going=True``), so every job runs and keeps its
    results. This callback, named in ``torchrl_attention/conf/config.yaml`` under ``hydra.callbacks``, then makes
    the failures impossible to miss: one line per failed job (its folder and error) on stderr,
    and exit status 1. A sweep without failures ends normally.
    """

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        failed = sorted(sweep_dir.rglob(FAILED_FILE)) if sweep_dir.is_dir() else []
        if not failed:
            return
        jobs = len(find_run_dirs([sweep_dir]))
        lines = [f"{len(failed)} of {jobs} jobs failed (the others' results are kept):"]
        for marker in failed:
            try:
                error = json.loads(marker.read_text()).get("error", "?")
            except (ValueError, AttributeError):
                error = "?"
            lines.append(f"  {marker.parent}: {error}")
        sys.exit("\n".join(lines))
