"""A minimal progress bar (runs done, elapsed, time left) without a dependency."""

from __future__ import annotations

import sys
import time


class Progress:
    """A minimal progress bar on ``stream``: runs done, elapsed and estimated time left.

    Redraws in place on a terminal; elsewhere (logs, CI) prints a line at every tenth.
    """

    def __init__(self, total: int, done: int, stream=None, enabled: bool = True, width: int = 28):
        self.total, self.done, self.width = total, done, width
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and total > 0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start, self.first = time.perf_counter(), done
        self._shown = -1
        self.draw()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.start
        new = self.done - self.first
        left = (self.total - self.done) * elapsed / new if new else None
        filled = int(self.width * self.done / self.total) if self.total else self.width
        bar = "#" * filled + "-" * (self.width - filled)
        eta = f"~{clock(left)} left" if left is not None else "time left: --"
        return f"[{bar}] {self.done}/{self.total} runs  {clock(elapsed)} elapsed  {eta}"

    def draw(self) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + self.line())
        else:
            tenth = int(10 * self.done / self.total)
            if tenth == self._shown:
                return
            self._shown = tenth
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def advance(self, runs: int) -> None:
        self.done += runs
        self.draw()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def clock(seconds: float) -> str:
    """``m:ss`` (``h:mm:ss`` from an hour)."""
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
