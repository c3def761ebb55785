"""Training progress on the terminal: a bar on a TTY, plain lines otherwise.

Examples:
    >>> p = Progress("lines", total=400, every=1)
    >>> p.update(200, iteration=1, fps=1000.0, ret=12.5)
    frames 200/400 (50%) | iteration 1 | 1000 fps | return 12.50
    >>> p.close()
"""
from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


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
        if mode not in ("auto", "bar", "lines", "none"):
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
