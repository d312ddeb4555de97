"""The progress bar of campaigns and calibrations: runs done, failures and time left on stderr."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["ProgressBar"]


class ProgressBar:
    """Runs done, failures and time left, on one line of a terminal (or a line every 10 %).

    The time left extrapolates the elapsed time by the cost still to do (JSBSim runs weigh more
    than linear ones, see :class:`ftfc.experiment.plan.Task`).
    """

    def __init__(self, total_runs: int, total_cost: float, stream: TextIO | None = None,
                 enabled: bool = True, done_runs: int = 0) -> None:
        self.total = total_runs
        self.total_cost = max(total_cost, 1e-12)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.monotonic()
        self.done = done_runs
        self.first = done_runs
        self.failed = 0
        self.cost = 0.0
        self._last_decile = -1
        self._last_draw = 0.0

    def update(self, runs: int, failed: int, cost: float) -> None:
        """Count ``runs`` more done, ``failed`` of them not ok, ``cost`` of work."""
        self.done += runs
        self.failed += failed
        self.cost += cost
        if not self.enabled:
            return
        now = time.monotonic()
        frac = self.done / self.total if self.total else 1.0
        if self.tty:
            if now - self._last_draw < 0.1 and self.done < self.total:
                return
            self._last_draw = now
            width = 28
            fill = int(round(width * frac))
            self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {self.line()}\x1b[K")
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            decile = int(frac * 10)
            if decile == self._last_decile and self.done < self.total:
                return
            self._last_decile = decile
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def line(self) -> str:
        """``"123/456 runs, 2 failed, 0:42 left"``."""
        elapsed = time.monotonic() - self.start
        if self.done >= self.total:
            left = "done in " + _clock(elapsed)
        elif self.cost > 0:
            left = _clock(elapsed * (self.total_cost - self.cost) / self.cost) + " left"
        else:
            left = "time left unknown"
        return f"{self.done}/{self.total} runs, {self.failed} failed, {left}"


def _clock(seconds: float) -> str:
    s = int(round(max(seconds, 0.0)))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"

