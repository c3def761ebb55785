"""What a training run shows on the terminal: its progress, and library logs only when they matter.

:class:`Progress` is a bar on a TTY, plain lines otherwise. :func:`log_to_file` sends
TorchRL's log records (storage initialised, checkpoint saved, resumed, ...) and this
package's to the run's log file, so they no longer interleave with the bar; warnings and
errors still reach the terminal as well.

Examples:
    >>> p = Progress("lines", total=400, every=1)
    >>> p.update(200, iteration=1, fps=1000.0, ret=12.5)
    frames 200/400 (50%) | iteration 1 | 1000 fps | return 12.50
    >>> p.close()
"""
from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

__all__ = ["Progress", "log_to_file"]

#: What ``progress=`` accepts.
MODES = ("auto", "bar", "lines", "none")
#: The loggers :func:`log_to_file` routes: TorchRL's and this package's.
LIBRARY_LOGGERS = ("torchrl", "torchrl_attention")
#: Hydra's default job-log format, so ``train.log`` reads as one file.
_FILE_FORMAT = "[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"


@contextmanager
def log_to_file(log_file: str | Path, *, loggers: Sequence[str] = LIBRARY_LOGGERS) -> Iterator[None]:
    """Route ``loggers``' records to ``log_file``; only warnings and errors also reach stderr.

    While the context is open each logger's own handlers (TorchRL's coloured terminal
    handler) are taken off and it stops propagating (Hydra's root handler prints to stdout);
    records at INFO and above go to ``log_file`` (appended, Hydra's format: ``train.log``
    of the run directory holds Hydra's lines too), and WARNING and above to stderr as well.
    Everything is put back as it was on exit.

    Args:
        log_file (str or Path): the file to append to.

    Keyword Args:
        loggers (sequence of str): logger names. Defaults to ``("torchrl", "torchrl_attention")``.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     with log_to_file(Path(tmp) / "train.log"):
        ...         logging.getLogger("torchrl").info("storage initialised")  # not on the terminal
        ...     print((Path(tmp) / "train.log").read_text().split("] - ")[-1].strip())
        storage initialised
    """
    to_file = logging.FileHandler(log_file, encoding="utf-8")
    to_file.setFormatter(logging.Formatter(_FILE_FORMAT))
    to_terminal = logging.StreamHandler(sys.stderr)
    to_terminal.setLevel(logging.WARNING)
    to_terminal.setFormatter(logging.Formatter("[%(name)s][%(levelname)s] %(message)s"))
    saved = []
    for name in loggers:
        logger = logging.getLogger(name)
        saved.append((logger, list(logger.handlers), logger.propagate, logger.level))
        for handler in list(logger.handlers):
            logger.removeHandler(handler)
        logger.addHandler(to_file)
        logger.addHandler(to_terminal)
        logger.propagate = False
        if logger.getEffectiveLevel() > logging.INFO:
            logger.setLevel(logging.INFO)
    try:
        yield
    finally:
        for logger, handlers, propagate, level in saved:
            logger.removeHandler(to_file)
            logger.removeHandler(to_terminal)
            for handler in handlers:
                logger.addHandler(handler)
            logger.propagate = propagate
            logger.setLevel(level)
        to_file.close()


class Progress:
    """Frames done, frames per second and the latest training return.

    Args:
        mode (str): ``"bar"`` (tqdm), ``"lines"`` (one plain line every
            ``every`` updates, for CI logs and sweeps), ``"none"``, or
            ``"auto"``: a bar when stderr is a terminal, lines otherwise.
        total (int): total frames.

    Keyword Args:
        initial (int): frames already done (a resumed run). Defaults to 0.
        every (int, optional): updates between lines in ``"lines"`` mode;
            defaults to about a tenth of the run.
    """

    def __init__(self, mode: str, total: int, *, initial: int = 0, every: int | None = None) -> None:
        if mode not in MODES:
            raise ValueError(f"progress mode must be auto, bar, lines or none, got {mode!r}")
        if mode == "auto":
            mode = "bar" if sys.stderr.isatty() else "lines"
        self.mode = mode
        self.total = total
        self.done = initial
        self.every = every
        self._updates = 0
        self._bar = None
        self._start = time.perf_counter()
        if mode == "bar":
            from tqdm import tqdm

            self._bar = tqdm(total=total, initial=initial, unit="frames", dynamic_ncols=True)

    def update(self, frames: int, *, iteration: int, fps: float, ret: float | None) -> None:
        """Advance by ``frames``; show fps and the latest return (``None``: no episode ended)."""
        self.done += frames
        self._updates += 1
        ret_s = "-" if ret is None else f"{ret:.2f}"
        if self._bar is not None:
            self._bar.set_postfix_str(f"it {iteration} | {fps:.0f} fps | return {ret_s}", refresh=False)
            self._bar.update(frames)
        elif self.mode == "lines":
            every = self.every or max(1, round(self.total / frames / 10))
            if self._updates % every == 0 or self.done >= self.total:
                print(
                    f"frames {self.done}/{self.total} ({100 * self.done // self.total}%) | "
                    f"iteration {iteration} | {fps:.0f} fps | return {ret_s}",
                    flush=True,
                )

    def close(self) -> None:
        """Close the bar (if any)."""
        if self._bar is not None:
            self._bar.close()
