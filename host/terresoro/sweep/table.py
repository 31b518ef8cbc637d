"""The sweep's figures per world and setting: success rate, collisions, time to goal, replans."""
from __future__ import annotations

import math

import numpy as np

from .settings import value_text


def varying_keys(grid) -> set:
    """The --set keys with more than one value: the ones that tell the settings apart."""
    return {k for i, k in enumerate(grid.keys) if len({value_text(s[i][1]) for s in grid.settings}) > 1}


def constant_settings(grid) -> str:
    """The --set keys every run shares, as 'key=value ...' (said once above the table)."""
    if not grid.settings:
        return ""
    var = varying_keys(grid)
    return " ".join(f"{k}={value_text(v)}" for k, v in grid.settings[0] if k not in var)


def stats(grid, records: dict) -> list[dict]:
    """One entry per (world, setting) in grid order, over the runs that have a record."""
    out = []
    varying = varying_keys(grid)
    for world in grid.worlds:
        for setting in grid.settings:
            recs = [records[r.name] for r in grid.runs
                    if r.world_id == world and r.setting == setting and r.name in records]
            if not recs:
                continue
            sums = [rec.get("summary") or {} for rec in recs]
            reached = [s for s in sums if s.get("reached")]
            ran = [s for s in sums if s]
            times = [s["duration_s"] for s in reached]
            label = " ".join(f"{k}={value_text(v)}" for k, v in setting if k in varying) or "all runs"
            out.append({
                "world": world, "setting": label, "runs": len(recs),
                "reached": len(reached),
                "success": len(reached) / len(recs),
                "collision_runs": sum(1 for s in ran if s.get("collisions")),
                "collisions": sum(s.get("collisions") or 0 for s in ran),
                "time_median_s": float(np.median(times)) if times else math.nan,
                "time_p90_s": float(np.percentile(times, 90)) if times else math.nan,
                "times_s": times,
                "replans_mean": float(np.mean([s["replans"] for s in ran])) if ran else math.nan,
                "replans": [s["replans"] for s in ran],
                "cycles_median": float(np.median([s["gait_cycles"] for s in reached])) if reached else math.nan,
                "failed": len(recs) - len(reached),
            })
    return out


def format_table(rows: list[dict]) -> str:
    ww = max([len(r["world"]) for r in rows] + [5])
    sw = max([len(r["setting"]) for r in rows] + [7])
    head = (f"{'world':{ww}} {'setting':{sw}} {'runs':>4} {'success':>8} {'coll.runs':>9} "
            f"{'t_med_s':>8} {'t_p90_s':>8} {'replans':>7} {'cycles':>6}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['world']:{ww}} {r['setting']:{sw}} {r['runs']:4d} "
                     f"{100 * r['success']:7.0f}% {r['collision_runs']:9d} "
                     f"{r['time_median_s']:8.1f} {r['time_p90_s']:8.1f} "
                     f"{r['replans_mean']:7.1f} {r['cycles_median']:6.0f}")
    return "\n".join(lines)
