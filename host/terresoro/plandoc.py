"""plan.json, format ``terresoro-plan/1``: the one reader of plan files, for every command.

The planner writes the file (plan/planfile.py) and builds its Plan from what this module reads;
the link (link/planfile.py, `terresoro send`) sends the steps read here. One reader means a file
that one command refuses, no other command runs. This module sits below the ground floors.

Every field is checked: the format version, the gait library's name and hash, the steps (gait
name, cycles 1..MAX_CYCLES_PER_STEP), the predicted pose after every cycle (finite numbers,
tagged with its step and cycle, one per cycle), the start, goal and goal radius.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from terresoro.docfile import read_json

FORMAT = "terresoro-plan/1"
# The wire's step cycles are a uint32; a step of more cycles than this (hours of walking) is a
# broken file, not a plan.
MAX_CYCLES_PER_STEP = 100_000


class PlanFileError(ValueError):
    """A plan file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class PlanDoc:
    """A checked plan file: plain values, no planner types."""
    path: Path
    world_name: str
    world_file: str | None
    start: tuple[float, float, float]       # x_cm, y_cm, theta_deg
    goal: tuple[float, float]
    goal_radius_cm: float
    library_name: str
    library_hash: int
    steps: tuple[tuple[str, int], ...]      # (gait, cycles)
    poses: tuple[tuple[int, int, float, float, float], ...]   # (step, cycle, x_cm, y_cm, theta_deg)
    search: str = ""
    objective: str = ""
    planner: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)

    @property
    def total_cycles(self) -> int:
        return sum(c for _, c in self.steps)


def _field(doc, key, where, path):
    if not isinstance(doc, dict) or key not in doc:
        raise PlanFileError(f"{path}: missing field '{where}{key}'")
    return doc[key]


def _num(value, name, path) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PlanFileError(f"{path}: field '{name}' must be a finite number, got {value!r}")
    return float(value)


def _hash(value, path) -> int:
    if isinstance(value, str):
        try:
            value = int(value, 16) if value.lower().startswith("0x") else int(value)
        except ValueError:
            raise PlanFileError(f"{path}: field 'gait_library.hash' must be a hex string like"
                                f" '0x2f64f5e6', got {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFFFF_FFFF:
        raise PlanFileError(f"{path}: field 'gait_library.hash' must be a hex string like"
                            f" '0x2f64f5e6' (32 bits), got {value!r}")
    return value


def read_plan(path: str | Path) -> PlanDoc:
    """The checked contents of a plan file; PlanFileError names the file and the first bad field."""
    path = Path(path)
    if path.is_dir():
        raise PlanFileError(f"{path}: is a folder, expected a plan file (plan.json)")
    doc = read_json(path, "plan file", PlanFileError)
    if not isinstance(doc, dict):
        raise PlanFileError(f"{path}: expected a JSON object at the top level")
    if doc.get("format") != FORMAT:
        raise PlanFileError(f"{path}: field 'format' must be {FORMAT!r}, got {doc.get('format')!r}"
                            f" (a plan file of another version or not a plan file)")
    lib = _field(doc, "gait_library", "", path)
    lib_hash = _hash(_field(lib, "hash", "gait_library.", path), path)
    raw_steps = _field(doc, "steps", "", path)
    if not isinstance(raw_steps, list):
        raise PlanFileError(f"{path}: field 'steps' must be a list of {{\"gait\": ..., \"cycles\": ...}}")
    steps = []
    for i, s in enumerate(raw_steps):
        gait = _field(s, "gait", f"steps[{i}].", path)
        cycles = _field(s, "cycles", f"steps[{i}].", path)
        if not isinstance(gait, str) or not gait:
            raise PlanFileError(f"{path}: field 'steps[{i}].gait' must be a gait name, got {gait!r}")
        if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= MAX_CYCLES_PER_STEP:
            raise PlanFileError(f"{path}: field 'steps[{i}].cycles' must be a whole number"
                                f" 1..{MAX_CYCLES_PER_STEP}, got {cycles!r}")
        steps.append((gait, cycles))
    raw_poses = _field(doc, "poses", "", path)
    if not isinstance(raw_poses, list):
        raise PlanFileError(f"{path}: field 'poses' must be a list")
    poses = []
    for i, p in enumerate(raw_poses):
        w = f"poses[{i}]."
        step = _field(p, "step", w, path)
        cycle = _field(p, "cycle", w, path)
        if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step < len(steps):
            raise PlanFileError(f"{path}: field '{w}step' must index 'steps', got {step!r}")
        if isinstance(cycle, bool) or not isinstance(cycle, int) or not 1 <= cycle <= steps[step][1]:
            raise PlanFileError(f"{path}: field '{w}cycle' must be 1..{steps[step][1]}, got {cycle!r}")
        poses.append((step, cycle, *(_num(_field(p, k, w, path), w + k, path)
                                     for k in ("x_cm", "y_cm", "theta_deg"))))
    total = sum(c for _, c in steps)
    if len(poses) != total:
        raise PlanFileError(f"{path}: field 'poses' has {len(poses)} entries, but 'steps' add up"
                            f" to {total} cycles")
    start = _field(doc, "start", "", path)
    goal = _field(doc, "goal", "", path)
    world = _field(doc, "world", "", path)
    radius = _num(_field(doc, "goal_radius_cm", "", path), "goal_radius_cm", path)
    if radius < 0:
        raise PlanFileError(f"{path}: field 'goal_radius_cm' must be >= 0, got {radius}")
    summary = doc.get("summary") or {}
    planner = doc.get("planner") or {}
    if not isinstance(summary, dict) or not isinstance(planner, dict):
        raise PlanFileError(f"{path}: fields 'summary' and 'planner' must be objects")
    return PlanDoc(
        path=path,
        world_name=str(_field(world, "name", "world.", path)),
        world_file=world.get("file"),
        start=tuple(_num(_field(start, k, "start.", path), "start." + k, path)
                    for k in ("x_cm", "y_cm", "theta_deg")),
        goal=tuple(_num(_field(goal, k, "goal.", path), "goal." + k, path) for k in ("x_cm", "y_cm")),
        goal_radius_cm=radius,
        library_name=str(_field(lib, "name", "gait_library.", path)), library_hash=lib_hash,
        steps=tuple(steps), poses=tuple(poses),
        search=str(doc.get("search", "")), objective=str(doc.get("objective", "")),
        planner=dict(planner), summary=dict(summary))
