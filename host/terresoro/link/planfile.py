"""The plan file (`terresoro plan --out plan.json`) as `terresoro send` reads it.

There is one reader of plan files, terresoro.plandoc (below the ground floors); the link sends
its steps [(gait, cycles), ...] and checks its gait library hash against the firmware's. These
names are that reader's, kept here for the link's callers.
"""
from __future__ import annotations

from terresoro.plandoc import PlanDoc as PlanFile, PlanFileError, read_plan as load_plan_file

__all__ = ["PlanFile", "PlanFileError", "load_plan_file"]
