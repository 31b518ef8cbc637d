"""plan.json: the planner's output, read by the closed loop (format ``terresoro-plan/1``).

Poses are the predicted pose after every gait cycle, in the world frame (cm, degrees CCW), each
tagged with the 0-based index of its step and the 1-based cycle within that step.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from terresoro.docfile import read_json
from terresoro.gaitlib import GaitLibrary

from .planner import Plan, PlannedPose, PlanStep

FORMAT = "terresoro-plan/1"


class PlanFileError(ValueError):
    """A plan file that cannot be used; the message names the file and the field."""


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
    Path(path).write_text(json.dumps(plan_to_json(plan, **kw), indent=1) + "\n")


def _field(doc, key, where, path):
    if not isinstance(doc, dict) or key not in doc:
        raise PlanFileError(f"{path}: missing field '{where}{key}'")
    return doc[key]


def _num(value, name, path) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PlanFileError(f"{path}: field '{name}' must be a finite number, got {value!r}")
    return float(value)


def load_plan(path: str | Path) -> Plan:
    """Read plan.json back into a Plan (without the search's explored expansions)."""
    path = Path(path)
    doc = read_json(path, "plan file", PlanFileError)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise PlanFileError(f"{path}: field 'format' must be {FORMAT!r}")
    start = _field(doc, "start", "", path)
    goal = _field(doc, "goal", "", path)
    lib = _field(doc, "gait_library", "", path)
    hash_text = _field(lib, "hash", "gait_library.", path)
    try:
        lib_hash = int(hash_text, 16)
    except (TypeError, ValueError):
        raise PlanFileError(f"{path}: field 'gait_library.hash' must be a hex string like"
                            f" '0x2f64f5e6', got {hash_text!r}") from None
    steps = []
    for i, s in enumerate(_field(doc, "steps", "", path)):
        gait = _field(s, "gait", f"steps[{i}].", path)
        cycles = _field(s, "cycles", f"steps[{i}].", path)
        if not isinstance(gait, str) or not isinstance(cycles, int) or cycles < 1:
            raise PlanFileError(f"{path}: field 'steps[{i}]' needs a gait name and cycles >= 1")
        steps.append(PlanStep(gait, cycles))
    poses = []
    for i, p in enumerate(_field(doc, "poses", "", path)):
        w = f"poses[{i}]."
        step = _field(p, "step", w, path)
        cycle = _field(p, "cycle", w, path)
        if not isinstance(step, int) or not 0 <= step < len(steps):
            raise PlanFileError(f"{path}: field '{w}step' must index 'steps', got {step!r}")
        if not isinstance(cycle, int) or not 1 <= cycle <= steps[step].cycles:
            raise PlanFileError(f"{path}: field '{w}cycle' must be 1..{steps[step].cycles}, got {cycle!r}")
        poses.append(PlannedPose(step, cycle, *(_num(_field(p, k, w, path), w + k, path)
                                               for k in ("x_cm", "y_cm", "theta_deg"))))
    if len(poses) != sum(s.cycles for s in steps):
        raise PlanFileError(f"{path}: field 'poses' has {len(poses)} entries, but 'steps' add up"
                            f" to {sum(s.cycles for s in steps)} cycles")
    summary = doc.get("summary", {}) or {}
    return Plan(
        world=str(_field(_field(doc, "world", "", path), "name", "world.", path)),
        start=tuple(_num(_field(start, k, "start.", path), "start." + k, path)
                    for k in ("x_cm", "y_cm", "theta_deg")),
        goal=tuple(_num(_field(goal, k, "goal.", path), "goal." + k, path) for k in ("x_cm", "y_cm")),
        goal_radius_cm=_num(_field(doc, "goal_radius_cm", "", path), "goal_radius_cm", path),
        library_name=str(_field(lib, "name", "gait_library.", path)), library_hash=lib_hash,
        search=str(doc.get("search", "")), objective=str(doc.get("objective", "")),
        steps=steps, poses=poses,
        cost_to_go_at_start=float(summary.get("cost_to_go_at_start", math.nan)),
        cost_to_go_at_end=float(summary.get("cost_to_go_at_end", math.nan)),
        expansions=int(summary.get("expansions", 0)),
        expanded=np.zeros((0, 3)), explored=np.zeros((0, 3)),
        timings_s=dict(summary.get("timings_s", {})),
        params=dict(doc.get("planner", {}) or {}))
