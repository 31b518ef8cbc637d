"""A run's record: DIR/runs/<run>/result.json, and the results.csv row made from it.

The record holds what the run was asked (its session options) and what came of it: the run's
summary.json as written, or the reason it did not run. Rows are made only from records, never
from a live result, so a row is the same whether the run happened now or in an earlier call.

status:
  done     the loop ran to its end (reached or not); the folder holds summary.json
  refused  the session refused to start (bad world, goal in an obstacle, bad option): deterministic,
           so a resumed sweep does not retry it
  crashed  an exception in the task or a lost worker: reported, never written, so retried
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from .settings import value_text

RECORD = "result.json"
SUMMARY = "summary.json"

# results.csv: what the run did in simulated time. Everything here is fixed by world, seed and
# options once the simulator's clock is the harness's; wall-time measures go to timing.csv.
RESULT_COLUMNS = ("reached", "collisions", "replans", "gait_cycles", "duration_s",
                  "final_error_cm", "path_length_cm", "path_length_planned_cm",
                  "firmware_resets", "lost_episodes", "frames", "failure")
TIMING_COLUMNS = ("duration_wall_s", "realtime_factor", "speed", "lag_s_max", "frames_skipped",
                  "frame_cost_s")


def jsonable(value):
    if isinstance(value, tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, list):
        return [jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return value_text(value)           # json has no inf; options compare by this text
    return value


def make_record(run, status: str, summary: dict | None = None, failure: str | None = None) -> dict:
    return {"run": run.name, "world": run.world_id, "seed": run.seed,
            "setting": {k: value_text(v) for k, v in run.setting},
            "options": jsonable(run.options_kwargs()), "status": status,
            "failure": summary.get("failure") if summary is not None else failure,
            "summary": summary}


def write_record(folder: Path, record: dict) -> None:
    tmp = folder / (RECORD + ".tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(folder / RECORD)            # a record is there whole or not at all


def read_done(folder: Path, run) -> dict | None:
    """The record of a run already done in `folder`, or None when it is to be (re)done.

    A folder with summary.json but no record (stopped between the two writes) gets its record
    rebuilt from the summary. RecordMismatch when the folder holds this run's name asked with
    other options (another --gaits, say): resuming would mix two sweeps.
    """
    rec_path, sum_path = folder / RECORD, folder / SUMMARY
    record = None
    if rec_path.is_file():
        try:
            record = json.loads(rec_path.read_text())
        except (OSError, ValueError):
            record = None
    if record is None or record.get("status") not in ("done", "refused"):
        if not sum_path.is_file():
            return None
        try:
            summary = json.loads(sum_path.read_text())
        except (OSError, ValueError):
            return None
        record = make_record(run, "done", summary=summary)
        write_record(folder, record)
    want = jsonable(run.options_kwargs())
    if record.get("options") != want:
        diff = sorted(k for k in set(want) | set(record.get("options") or {})
                      if (record.get("options") or {}).get(k) != want.get(k))
        raise RecordMismatch(f"{folder}: this run was done with other options ({', '.join(diff)});"
                             " give another --out, or delete the folder to redo it")
    return record


class RecordMismatch(Exception):
    pass


def row(record: dict, keys: tuple) -> dict:
    """The results.csv row of a record: world, seed, each --set key, then RESULT_COLUMNS."""
    s = record.get("summary") or {}
    out = {"world": record["world"], "seed": record["seed"]}
    out.update({k: record["setting"].get(k, "") for k in keys})
    path = s.get("path_length_actual_cm", s.get("path_length_measured_cm"))
    values = {"reached": bool(s.get("reached", False)), "collisions": s.get("collisions"),
              "replans": s.get("replans"), "gait_cycles": s.get("gait_cycles"),
              "duration_s": s.get("duration_s"), "final_error_cm": s.get("final_error_cm"),
              "path_length_cm": path, "path_length_planned_cm": s.get("path_length_planned_cm"),
              "firmware_resets": s.get("firmware_resets"), "lost_episodes": s.get("lost_episodes"),
              "frames": s.get("frames"), "failure": record.get("failure")}
    out.update(values)
    return out


def timing_row(record: dict) -> dict:
    s = record.get("summary") or {}
    return {"run": record["run"], **{k: s.get(k) for k in TIMING_COLUMNS}}
