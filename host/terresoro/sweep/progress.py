"""The sweep's progress line on stderr: rewritten in place on a terminal, one line per finished
run otherwise (a log file then says which run ended how)."""
from __future__ import annotations

import sys
import time


def _mmss(s: float) -> str:
    return f"{int(s // 60)}m{int(s % 60):02d}s"


class SweepProgress:
    def __init__(self, total: int, skipped: int, enabled: bool = True, stream=None):
        self.total, self.skipped, self.enabled = total, skipped, enabled
        self.stream = stream or sys.stderr
        self.tty = self.enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        if enabled:
            self._say(f"sweep: {total} runs, {skipped} already done, {total - skipped} to run")

    def _say(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r\x1b[K" + text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def finished(self, record: dict) -> None:
        self.done += 1
        s = record.get("summary") or {}
        if not s.get("reached"):
            self.failed += 1
        if not self.enabled:
            return
        todo = self.total - self.skipped
        el = time.monotonic() - self.t0
        eta = el / self.done * (todo - self.done)
        bar_w = 24
        fill = int(bar_w * self.done / max(todo, 1))
        outcome = ("reached" if s.get("reached") else (record.get("failure") or "not reached"))
        sim = f", {s['duration_s']:.1f} s simulated" if s.get("duration_s") is not None else ""
        if self.tty:
            self._say(f"[{'#' * fill}{'.' * (bar_w - fill)}] {self.done}/{todo} runs "
                      f"({self.failed} not reached)  {_mmss(el)} elapsed, eta {_mmss(eta)}  "
                      f"last: {record['run']} {outcome[:40]}")
        else:
            self._say(f"sweep: {self.done}/{todo} {record['run']}: {outcome}"
                      f"{sim}"
                      f"  ({_mmss(el)} elapsed, eta {_mmss(eta)})")

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()
