"""plan.json: the planner's output, read by the closed loop (format ``terresoro-plan/1``).

Written here; read (and checked field by field) by the one plan-file reader, terresoro.plandoc.

Poses are the predicted pose after every gait cycle, in the world frame (cm, degrees CCW), each
tagged with the 0-based index of its step and the 1-based cycle within that step.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from terresoro.gaitlib import GaitLibrary
from terresoro.outfile import atomic_write
from terresoro.plandoc import FORMAT, PlanFileError, read_plan

from .planner import Plan, PlannedPose, PlanStep

__all__ = ["FORMAT", "PlanFileError", "load_plan", "plan_to_json", "save_plan"]


def plan_to_json(plan: Plan, world_file: str | Path | None = None,
                 library: GaitLibrary | None = None) -> dict:
    """The plan as a JSON-ready dict; give the library to record its file and the duration."""
    doc = {
        "format": FORMAT,
        "world": {"name": plan.world, "file": None if world_file is None else str(world_file)},
        "start": {"x_cm": plan.start[0], "y_cm": plan.start[1], "theta_deg": plan.start[2]},
        "goal": {"x_cm": plan.goal[0], "y_cm": plan.goal[1]},
        "goal_radius_cm": plan.goal_radius_cm,
        "gait_library": {"name": plan.library_name, "hash": f"0x{plan.library_hash:08x}",
                         "file": None if library is None or library.path is None
                         else str(library.path)},
        "search": plan.search,
        "objective": plan.objective,
        "planner": dict(plan.params),
        "summary": {
            "cycles": plan.n_cycles,
            "duration_s": None if library is None else round(plan.duration_s(library), 3),
            "length_cm": round(plan.length_cm, 3),
            "cost_to_go_at_start": round(plan.cost_to_go_at_start, 3),
            "cost_to_go_at_end": round(plan.cost_to_go_at_end, 3),
            "expansions": plan.expansions,
            "timings_s": {k: round(v, 6) for k, v in plan.timings_s.items()},
        },
        "steps": [{"gait": s.gait, "cycles": s.cycles} for s in plan.steps],
        "poses": [{"step": p.step, "cycle": p.cycle, "x_cm": round(p.x_cm, 4),
                   "y_cm": round(p.y_cm, 4), "theta_deg": round(p.theta_deg, 4)}
                  for p in plan.poses],
    }
    return doc


def save_plan(plan: Plan, path: str | Path, **kw) -> None:
    atomic_write(path, json.dumps(plan_to_json(plan, **kw), indent=1) + "\n")


def load_plan(path: str | Path) -> Plan:
    """Read plan.json back into a Plan (without the search's explored expansions), through the
    one plan-file reader (terresoro.plandoc)."""
    doc = read_plan(path)
    summary = doc.summary

    def number(key, default):
        value = summary.get(key, default)
        return value if isinstance(value, (int, float)) and not isinstance(value, bool) else default
    timings = summary.get("timings_s", {})
    return Plan(
        world=doc.world_name, start=doc.start, goal=doc.goal, goal_radius_cm=doc.goal_radius_cm,
        library_name=doc.library_name, library_hash=doc.library_hash,
        search=doc.search, objective=doc.objective,
        steps=[PlanStep(g, c) for g, c in doc.steps],
        poses=[PlannedPose(*p) for p in doc.poses],
        cost_to_go_at_start=float(number("cost_to_go_at_start", math.nan)),
        cost_to_go_at_end=float(number("cost_to_go_at_end", math.nan)),
        expansions=int(number("expansions", 0)),
        expanded=np.zeros((0, 3)), explored=np.zeros((0, 3)),
        timings_s=dict(timings) if isinstance(timings, dict) else {},
        params=doc.planner)
