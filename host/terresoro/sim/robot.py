"""The simulated robot: a pose that moves when the firmware's limb outputs change its curl state.

Fed the firmware's trace in order (``feed``), it keeps the curl state the limb outputs describe
(a limb driven forward, F, is curled; an unspool pulse R or coasting C is not) and the true pose.
All limb changes stamped with one firmware time are one state change. A transition from state a
to state b begins when the outputs first describe b, and is *completed* when the next transition
begins or ``transition_ms`` after it began, whichever comes first; each completed transition
moves the robot by one draw of the truth model for edge a -> b (body frame at the start of the
transition). An interrupted transition (a Stop, a plan replaced mid-transition) still counts
whole: the robot cannot be partly in a state it has left.

``pose_at(t_ms)`` is the true pose at a firmware time inside what has been fed: during a
transition the increment is scaled linearly (``motion.interpolate``), so frames between trace
events see the robot move smoothly.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from terresoro import se2

from .motion import TruthModel, interpolate

CURLED = "F"


@dataclass
class Transition:
    t0_ms: int
    from_state: int
    to_state: int
    start: np.ndarray          # true pose (x_cm, y_cm, theta_rad) when it began
    delta: np.ndarray          # drawn body-frame motion
    t1_ms: int                 # when it completes (transition_ms after t0, or earlier if cut)

    @property
    def end(self) -> np.ndarray:
        return se2.compose(self.start, self.delta)


class SimRobot:
    """The robot's truth. ``feed(trace_records)``, then ``pose_at(t_ms)`` / ``state_at(t_ms)``."""

    def __init__(self, truth: TruthModel, start_pose, transition_ms: int = 450, state: int = 0):
        x, y, th_deg = (float(v) for v in start_pose)
        self.truth = truth
        self.transition_ms = int(transition_ms)
        self.pose = np.array([x, y, math.radians(th_deg)])   # at the end of all completed transitions
        self.state = int(state)          # the state the limb outputs describe now
        self.drives = ["F" if (state >> (3 - i)) & 1 else "C" for i in range(4)]
        self.current: Transition | None = None    # the transition in progress (or last one)
        self.history: list[Transition] = []       # every transition, completed or in progress
        self._t0s: list[int] = []
        self.start_pose = self.pose.copy()
        self.start_state = self.state
        self._group_t: int | None = None           # firmware time of the limb changes being read
        self.last_t_ms = 0
        self.states_reported: list[tuple[int, int]] = []   # the trace's own S lines
        self.completed = 0
        self.out_of_order = 0

    # ---- input ----------------------------------------------------------------------------
    def feed(self, records) -> None:
        for t_ms, kind, args in records:
            if t_ms < self.last_t_ms:
                # The firmware stamps a change with its scheduled time, which a late loop may
                # write after a later one; treat it as simultaneous with what came before.
                self.out_of_order += 1
                t_ms = self.last_t_ms
            if self._group_t is not None and t_ms != self._group_t:
                self._close_group()
            self.last_t_ms = t_ms
            if kind == "L":
                limb, drive = args
                if not 0 <= limb < 4 or drive not in "FRC":
                    raise ValueError(f"trace line '{t_ms} L {limb} {drive}': limb must be 0..3, drive F|R|C")
                self.drives[limb] = drive
                self._group_t = t_ms
            elif kind == "S":
                self.states_reported.append((t_ms, int(args[0])))

    def flush(self) -> None:
        """Close the limb changes read so far (call when the trace is known to be complete up to
        its last line, e.g. when the firmware clock has passed it)."""
        if self._group_t is not None:
            self._close_group()

    def _close_group(self) -> None:
        t = self._group_t
        self._group_t = None
        new = sum(1 << (3 - i) for i, d in enumerate(self.drives) if d == CURLED)
        if new == self.state:
            return     # e.g. an unspool pulse ending in coast: no change of curl state
        self._complete_until(t, cut=True)
        delta = self.truth.draw(self.state, new)
        tr = Transition(t, self.state, new, self.pose.copy(), delta, t + self.transition_ms)
        self.current = tr
        self.history.append(tr)
        self._t0s.append(t)
        self.state = new

    def _complete_until(self, t_ms: int, cut: bool = False) -> None:
        tr = self.current
        if tr is None or tr.t1_ms is None:
            return
        if cut and t_ms < tr.t1_ms:
            tr.t1_ms = t_ms
        if t_ms >= tr.t1_ms:
            self.pose = tr.end
            self.completed += 1
            tr.t1_ms = int(tr.t1_ms)
            self.current = None

    # ---- queries --------------------------------------------------------------------------
    def advance_to(self, t_ms: float) -> None:
        """The firmware clock is past t_ms: every limb change up to it has been fed."""
        if self._group_t is not None and self._group_t <= t_ms:
            self._close_group()
        if self.current is not None and t_ms >= self.current.t1_ms:
            self._complete_until(self.current.t1_ms)

    def pose_at(self, t_ms: float) -> np.ndarray:
        """True pose (x_cm, y_cm, theta_rad) at t_ms, anywhere in what has been fed."""
        self.advance_to(t_ms)
        k = bisect.bisect_right(self._t0s, t_ms) - 1
        if k < 0:
            return self.start_pose.copy()
        tr = self.history[k]
        if t_ms >= tr.t1_ms:
            return tr.end
        return interpolate(tr.start, tr.delta, (t_ms - tr.t0_ms) / (tr.t1_ms - tr.t0_ms))

    def state_at(self, t_ms: float) -> int:
        """The curl state the limb outputs described at t_ms, anywhere in what has been fed."""
        self.advance_to(t_ms)
        k = bisect.bisect_right(self._t0s, t_ms) - 1
        return self.start_state if k < 0 else self.history[k].to_state

    def velocity_at(self, t_ms: float) -> tuple[float, float, float]:
        """World-frame (vx_cm_s, vy_cm_s, omega_deg_s) during a transition, for motion blur."""
        tr = self.current
        if tr is None or not tr.t0_ms <= t_ms < tr.t1_ms:
            return (0.0, 0.0, 0.0)
        dur = (tr.t1_ms - tr.t0_ms) / 1000.0
        d = tr.end - tr.start
        return (float(d[0] / dur), float(d[1] / dur), float(math.degrees(se2.wrap_angle(d[2])) / dur))

    def pose_deg(self, t_ms: float) -> tuple[float, float, float]:
        x, y, th = self.pose_at(t_ms)
        return (float(x), float(y), float(math.degrees(th)))
