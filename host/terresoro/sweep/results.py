"""DIR/results.csv (one row per run, in grid order) and DIR/timing.csv (its wall-time measures).

results.csv holds only what the run did in simulated time, so the same sweep writes the same
file on one worker or many; how long each run took on this machine is in timing.csv.
"""
from __future__ import annotations

import csv
from pathlib import Path

from .record import RESULT_COLUMNS, TIMING_COLUMNS, row, timing_row


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return " ".join(v.split())          # one line per row, whatever the failure text held
    return v


def _write(path: Path, columns: list, rows: list[dict]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in columns])
    tmp.replace(path)


def result_columns(keys: tuple) -> list:
    return ["world", "seed", *keys, *RESULT_COLUMNS]


def write_results(out: Path, grid, records: dict) -> Path:
    """records: run name -> record, for the runs that have one; rows in grid order."""
    rows = [row(records[r.name], grid.keys) for r in grid.runs if r.name in records]
    path = out / "results.csv"
    _write(path, result_columns(grid.keys), rows)
    _write(out / "timing.csv", ["run", *TIMING_COLUMNS],
           [timing_row(records[r.name]) for r in grid.runs if r.name in records])
    return path
