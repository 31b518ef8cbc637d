"""One status line on stderr, rewritten in place: gait, cycle, distance to goal, replans."""
from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, stream=None, enabled: bool = True, interval_s: float = 0.2):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.interval_s = interval_s
        self._last = 0.0
        self._width = 0
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def update(self, text: str, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < (self.interval_s if self.tty else 5.0):
            return
        self._last = now
        if self.tty:
            self.stream.write("\r" + text.ljust(self._width))
            self._width = len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def say(self, text: str) -> None:
        """A message on its own line (lost robot, replans, the end)."""
        if not self.enabled:
            return
        if self.tty and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()
