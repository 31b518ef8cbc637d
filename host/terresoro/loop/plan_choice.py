"""Whether a replan's new plan replaces the plan the robot walks (the uncertainty loop).

An evidence replan (Mahalanobis distance, the rest's collision risk) is a question, not an
answer: the new plan is made from the same predicted pose as what remains of the old one, and
it replaces the old rest only when it is better. Without that rule every trigger replaced the
plan, and a new plan no better than the old rest (an escape whose own first cycles were over
epsilon, re-evaluated one cycle later over its bound again) replaced its predecessor cycle
after cycle: World 1 seed 119 dithered with 12 ``collision_risk`` replans in 40 s and ended
"no progress" (docs/closed-loop.md).

Both candidates are scored on the same footing, from the same start and spread and with the
same (learned) gait model (``Prospect``):

- ``risk``: the largest per-cycle collision probability in the window the trigger watches
  (the next two spread horizons; beyond it the loop looks again with a smaller spread);
- ``time_s``: the expected time to the goal: the gait periods of its cycles, plus, for a rest
  whose predicted end is outside the goal radius, what the loop would do there: the limbs'
  release and the expected time of the plan from rest (UncertaintyLoop._time_after_s).

The rule (``choose``), lexicographic, safety first:

1. A rest that breaks the chance constraint (risk over epsilon) is worse than one that keeps
   it; between two that break it, the less risky is better. So a new plan replaces an unsafe
   rest whenever it is safer, and never when it is not (the dithering case: both unsafe, the
   new one no less).
2. Between two that keep it (risk within epsilon: both are as safe as a plan is made to be),
   the new plan replaces the old rest only when it is faster by more than the two estimates
   resolve: more than one gait cycle (``min_gain_s``, the longest period: the lattice plans in
   whole cycles) and more than ``TIME_ERROR`` of the old rest's time. TIME_ERROR is the
   prediction's own error, measured: over world2 seeds 100-119 (uncertainty loop, 1e20575)
   a run's time over its first plan's prediction was 1.07 +- 0.088 (standard deviation), so
   a gain under 9 % of the time is within what the prediction gets wrong anyway.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


TIME_ERROR = 0.09     # relative standard deviation of an expected time to the goal (above)


@dataclass(frozen=True)
class Prospect:
    """What a plan (or what is left of one) promises from a start: its worst collision
    probability in the watched window and its expected time to the goal (s)."""
    risk: float
    time_s: float


def choose(old: Prospect, new: Prospect, epsilon: float, min_gain_s: float) -> tuple[bool, str]:
    """(replace?, why): whether ``new`` replaces ``old`` (module docstring)."""
    old_unsafe, new_unsafe = old.risk > epsilon, new.risk > epsilon
    if old_unsafe or new_unsafe:
        if new.risk < old.risk:
            return True, "safer"
        return False, "not safer"
    if math.isinf(old.time_s):
        return (True, "faster") if math.isfinite(new.time_s) else (False, "not faster")
    if new.time_s < old.time_s - max(min_gain_s, TIME_ERROR * old.time_s):
        return True, "faster"
    return False, "not faster"
