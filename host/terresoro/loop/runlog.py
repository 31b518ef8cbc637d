"""The run's output folder: the JSON-lines log of events, poses and decisions, and summary.json."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from terresoro.outfile import atomic_write


def _clean(v):
    # Exact types first (a record a frame, a score of values each): plain floats, ints, strings.
    t = type(v)
    if t is float:
        return round(v, 4) if math.isfinite(v) else None
    if t is int or t is str or t is bool or v is None:
        return v
    if isinstance(v, float):
        return None if not math.isfinite(v) else round(v, 4)
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if hasattr(v, "item"):      # numpy scalars
        return _clean(v.item())
    return v


# The fields of log.jsonl records and of summary.json that measure wall time (host CPU speed,
# machine load). Everything else is fixed by the world, the seed and the options under the
# lockstep clock (docs/simulator.md, "The clock").
WALL_TIME_FIELDS = frozenset({
    "wall",                 # every record: wall seconds since the log opened
    "planning_s",           # plan records: wall seconds the planner took
    "duration_wall_s",      # summary: wall seconds of the run
    "realtime_factor",      # summary: simulated seconds per wall second
    "frame_cost_s",         # summary (--realtime only): measured render + localize cost
    "mcap_cost_s",          # summary: the recorder's time on the loop's thread
    "mcap_encode_s",        # summary: the recorder's JPEG thread's time
    "mcap_camera_dropped",  # summary: camera frames left out because the JPEG thread was behind,
    "mcap_camera_frames",   #   and so the frames written
})


# One encoder for every line (json.dumps with options builds a new one per call; a frame's line
# is written 30 times a second). Records are plain values after _clean: no cycles to check.
_LINE = json.JSONEncoder(separators=(",", ":"), check_circular=False)


class RunLog:
    """``write(type, t_s, **fields)`` appends one JSON object per line to DIR/log.jsonl and keeps
    it in memory (``records``) for the summary and the report figure.

    ``listeners``: callables given every record as it is written (the MCAP recorder, the live
    view). A listener that raises is dropped with a ``listener_failed`` record: what watches the
    run must not stop it, and leave the robot moving."""

    def __init__(self, out_dir: str | Path | None):
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.records: list[dict] = []
        self._f = None
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self._f = open(self.out_dir / "log.jsonl", "w")
        self.wall0 = time.monotonic()
        self.listeners: list = []

    def write(self, type_: str, t_s: float, **fields) -> dict:
        rec = _clean({"type": type_, "t": t_s, "wall": time.monotonic() - self.wall0, **fields})
        self._append(rec)
        for listener in list(self.listeners):
            try:
                listener(rec)
            except Exception as exc:
                self.listeners.remove(listener)
                self._append(_clean({"type": "listener_failed", "t": t_s, "listener": repr(listener),
                                     "error": f"{type(exc).__name__}: {exc}"}))
        return rec

    def _append(self, rec: dict) -> None:
        self.records.append(rec)
        if self._f is not None:
            self._f.write(_LINE.encode(rec) + "\n")

    def of(self, *types: str) -> list[dict]:
        return [r for r in self.records if r["type"] in types]

    def write_summary(self, summary: dict) -> None:
        if self.out_dir is not None:
            atomic_write(self.out_dir / "summary.json", json.dumps(_clean(summary), indent=2) + "\n")

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
