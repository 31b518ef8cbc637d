"""A sweep end to end: find the runs already done, run the others on Ray, write the results.

    result = run_sweep(grid, Path("out/sweep"), workers=2)
    result.records, result.ran, result.skipped, result.interrupted

Steps:
  1. Resume: every run whose folder holds its finished record (or summary.json) is taken as is.
  2. The remaining runs go to Ray seed by seed, at most `workers` at a time; each finished run becomes a
     record at once (a failing run is a record with its failure, never an exception here).
  3. results.csv and timing.csv are written over all runs with a record, in grid order, also
     after Ctrl-C (then with the runs finished so far, those whose task wrote its record as
     the interrupt came included, and `interrupted` set).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from .execute import run_one
from .progress import SweepProgress
from .record import RecordMismatch, make_record, read_done
from .results import write_results


class SweepError(Exception):
    """The sweep cannot start: its output folder holds other runs, Ray is missing..."""


@dataclass
class SweepResult:
    records: dict            # run name -> record, for every run with one
    ran: int                 # runs executed by this call
    ran_names: list          # their names, in the order they finished
    skipped: int             # runs already done before this call
    interrupted: bool
    wall_s: float            # wall time of this call's runs (Ray start included)
    results_csv: Path


def run_task(item) -> dict:
    """The Ray task: one run into its folder (a module-level function, so Ray ships it by name)."""
    run, folder = item
    return run_one(run, folder)


def run_sweep(grid, out: Path, workers: int | None = None, address: str | None = None,
              progress: bool = True) -> SweepResult:
    from .pool import PoolError, RayPool
    out = Path(out)
    runs_dir = out / "runs"
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"--out {out}: cannot make {runs_dir}: {exc.strerror}") from None
    # 1. resume
    records: dict = {}
    try:
        for run in grid.runs:
            rec = read_done(runs_dir / run.name, run)
            if rec is not None:
                records[run.name] = rec
    except RecordMismatch as exc:
        raise SweepError(str(exc)) from None
    # Seed-major: after any number of finished runs every world and setting has about as many
    # (a sweep stopped early is still a fair comparison); results.csv keeps the grid order.
    order = {r.name: i for i, r in enumerate(grid.runs)}
    todo = sorted((r for r in grid.runs if r.name not in records),
                  key=lambda r: (r.seed, order[r.name]))
    bar = SweepProgress(len(grid.runs), len(records), enabled=progress)
    skipped, interrupted = len(records), False
    t0 = time.monotonic()

    # 2. the rest on Ray
    ran_names: list = []

    def done(item, record):
        records[item[0].name] = record
        ran_names.append(item[0].name)
        bar.finished(record)

    def lost(item, exc):
        text = str(exc).strip().splitlines()
        done(item, make_record(item[0], "crashed",
                               failure=f"crashed: {type(exc).__name__}: {text[-1] if text else ''}"))

    if todo:
        try:
            with RayPool(workers=workers, address=address) as pool:
                pool.map(run_task, [(r, str(runs_dir / r.name)) for r in todo], done, lost)
        except PoolError as exc:
            raise SweepError(str(exc)) from None
        except KeyboardInterrupt:
            interrupted = True
    if interrupted:
        # A run can finish (its record written by the task) after the driver stopped listening:
        # it is done, so it belongs in results.csv now, not only in the next call's.
        for run in todo:
            if run.name not in records:
                try:
                    rec = read_done(runs_dir / run.name, run)
                except RecordMismatch:
                    rec = None
                if rec is not None:
                    records[run.name] = rec
                    ran_names.append(run.name)
    bar.close()
    # 3. results
    path = write_results(out, grid, records)
    return SweepResult(records=records, ran=len(ran_names), ran_names=ran_names, skipped=skipped,
                       interrupted=interrupted, wall_s=time.monotonic() - t0, results_csv=path)
