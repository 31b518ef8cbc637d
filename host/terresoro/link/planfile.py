"""Read the parts of a plan file (`terresoro plan --out plan.json`) that sending it needs.

The planner owns the format; the link needs only the gait steps and the hash of the gait
library they were planned with: {"gait_library": {"name": ..., "hash": "0x..."},
"steps": [{"gait": "T1", "cycles": 3}, ...], ...}. Everything else is left alone.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path


class PlanFileError(ValueError):
    """A plan file that cannot be sent; the message names the file and the field."""


@dataclass(frozen=True)
class PlanFile:
    path: Path
    library_name: str
    library_hash: int
    steps: tuple[tuple[str, int], ...]

    @property
    def total_cycles(self) -> int:
        return sum(c for _, c in self.steps)


def _hash(value, path) -> int:
    if isinstance(value, str):
        try:
            value = int(value, 16) if value.lower().startswith("0x") else int(value)
        except ValueError:
            raise PlanFileError(f"{path}: field 'gait_library.hash' is not a number: {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFFFF_FFFF:
        raise PlanFileError(f"{path}: field 'gait_library.hash' must be a 32-bit number like \"0x1a2b3c4d\"")
    return value


def load_plan_file(path: str | Path) -> PlanFile:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise PlanFileError(f"{path}: plan file not found") from None
    except json.JSONDecodeError as exc:
        raise PlanFileError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise PlanFileError(f"{path}: expected a JSON object at the top level")
    lib = doc.get("gait_library")
    if not isinstance(lib, dict) or "hash" not in lib:
        raise PlanFileError(f"{path}: missing field 'gait_library.hash'")
    raw = doc.get("steps")
    if not isinstance(raw, list):
        raise PlanFileError(f"{path}: missing field 'steps' (a list of {{\"gait\": ..., \"cycles\": ...}})")
    steps = []
    for i, s in enumerate(raw):
        if not isinstance(s, dict) or not isinstance(s.get("gait"), str) or not s["gait"]:
            raise PlanFileError(f"{path}: field 'steps[{i}].gait' must be a gait name")
        cycles = s.get("cycles")
        if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
            raise PlanFileError(f"{path}: field 'steps[{i}].cycles' must be a whole number >= 1, got {cycles!r}")
        steps.append((s["gait"], cycles))
    return PlanFile(path=path, library_name=str(lib.get("name", "")), library_hash=_hash(lib["hash"], path),
                    steps=tuple(steps))
