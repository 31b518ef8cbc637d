"""Comparing two runs' records: everything but the fields that measure wall time."""
from terresoro.loop.runlog import WALL_TIME_FIELDS


def without_wall_time(rec):
    """rec (a log.jsonl record, a summary, or a list of them) with every WALL_TIME_FIELDS key
    dropped, at any depth."""
    if isinstance(rec, dict):
        return {k: without_wall_time(v) for k, v in rec.items() if k not in WALL_TIME_FIELDS}
    if isinstance(rec, list):
        return [without_wall_time(v) for v in rec]
    return rec
