"""The sweep's progress bar: runs done, elapsed and time left, on a terminal only.

Drawn with ``tqdm`` when it is installed (else a minimal bar redrawn in place); off when the
stream is not a terminal (logs, CI, pipes), where the sweep prints its plan line before it
starts and its summary line when done, nothing in between.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


class Progress:
    """A progress bar on ``stream`` (default stderr) of ``total`` runs, ``done`` of them already.

    ``enabled`` False, or a stream that is not a terminal, draws nothing. :meth:`line` is
    the text of the bar (also what the tests read).
    """

    def __init__(self, total: int, done: int, stream: TextIO | None = None, enabled: bool = True, width: int = 28):
        self.total, self.done, self.width = total, done, width
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled = enabled and total > 0 and self.tty
        self.start, self.first = time.perf_counter(), done
        self._tqdm: Any = None
        if self.enabled:
            try:
                from tqdm import tqdm  # type: ignore[import-untyped, import-not-found, unused-ignore]  # no stubs
            except ImportError:
                tqdm = None
            if tqdm is not None:
                self._tqdm = tqdm(total=total, initial=done, file=self.stream, unit="run", dynamic_ncols=True,
                                  smoothing=0.0)  # average over the whole sweep: runs take similar times
        self.draw()

    def line(self) -> str:
        """``[####----] 4/10 runs  0:04 elapsed  ~0:12 left``."""
        elapsed = time.perf_counter() - self.start
        new = self.done - self.first
        left = (self.total - self.done) * elapsed / new if new else None
        filled = int(self.width * self.done / self.total) if self.total else self.width
        bar = "#" * filled + "-" * (self.width - filled)
        eta = f"~{clock(left)} left" if left is not None else "time left: --"
        return f"[{bar}] {self.done}/{self.total} runs  {clock(elapsed)} elapsed  {eta}"

    def draw(self) -> None:
        """Redraw the minimal bar (tqdm redraws itself)."""
        if self.enabled and self._tqdm is None:
            self.stream.write("\r" + self.line())
            self.stream.flush()

    def advance(self, runs: int) -> None:
        """``runs`` more runs are done."""
        self.done += runs
        if self._tqdm is not None:
            self._tqdm.update(runs)
        self.draw()

    def close(self) -> None:
        """End the bar's line."""
        if self._tqdm is not None:
            self._tqdm.close()
        elif self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def clock(seconds: float) -> str:
    """``m:ss`` (``h:mm:ss`` from an hour)."""
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
