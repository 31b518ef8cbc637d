"""A one-line text progress bar on stderr, for everything that runs the robot (or its model)."""
from __future__ import annotations

import sys
import time


class ProgressBar:
    """``bar = ProgressBar(total, 'tour 1/5'); bar.update(k); bar.close()``; silent when disabled."""

    def __init__(self, total: int, label: str = "", enabled: bool = True, stream=None, width: int = 30):
        self.total = max(int(total), 1)
        self.label = label
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.width = width
        self.t0 = time.monotonic()
        self._last = -1e9

    def update(self, done: int, total: int | None = None) -> None:
        if total is not None:
            self.total = max(int(total), 1)
        if not self.enabled:
            return
        frac = min(max(done / self.total, 0.0), 1.0)
        filled = int(frac * self.width)
        # Redraw at most every 0.2 s (and at the end), so a fast model run does not flood the terminal.
        now = time.monotonic()
        if done < self.total and now - self._last < 0.2:
            return
        self._last = now
        elapsed = now - self.t0
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                          f"{done}/{self.total} {elapsed:6.1f}s")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()

    def __call__(self, done: int, total: int | None = None) -> None:
        self.update(done, total)
