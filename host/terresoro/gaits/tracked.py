"""Running a state sequence while the camera tracks the robot, as the paper's Euler experiments did.

:class:`TrackedRunner` is a runner (see ``characterize.py``) over a *rig*: the real robot
(``loop.hardware.HardwareRig``) or the simulator (``sim.harness.SimRig``), which both offer

    rig.link                  a handshaken RobotLink (``send_states``)
    rig.next_frame()          the next camera frame, ``.t_s`` and ``.image``
    rig.events_until(t_s)     the link events stamped up to t_s, in order
    rig.event_time_s(ev)      an event's time on the frames' clock

and a localizer (``localize.Localizer``: ``update(image, t_s) -> Estimate``). It sends the states
as one ad-hoc sequence, localizes every frame into a pose track, records when the firmware
reports entering each state, and cuts the track there: the robot is at rest in state k when the
transition to state k+1 starts, and after the last transition ``transition_s`` later.

This module imports nothing of link, localize, sim or loop; it only calls what it is given.
"""
from __future__ import annotations

import math

import numpy as np

from .euler import cut_times_from_starts, poses_at

END_KINDS = ("PLAN_DONE", "STOPPED")


class TrackingError(RuntimeError):
    """A tracked run that cannot be cut into poses (events missing, track lost at a cut time)."""


class TrackedRunner:
    describes = "a tracked rig"

    def __init__(self, rig, localizer, transition_s: float = 0.45, settle_s: float = 0.15,
                 timeout_factor: float = 3.0, max_gap_s: float = 0.3, describes: str | None = None):
        self.rig = rig
        self.localizer = localizer
        self.transition_s = float(transition_s)
        self.settle_s = float(settle_s)
        self.timeout_factor = float(timeout_factor)
        self.max_gap_s = float(max_gap_s)   # longest track gap a cut may be interpolated across
        if describes:
            self.describes = describes
        self.lost_frames = 0
        self.frames = 0

    def __call__(self, states, on_step=None) -> np.ndarray:
        states = [int(s) for s in states]
        if len(states) < 2:
            raise ValueError("a tracked run needs at least 2 states")
        rig = self.rig
        plan_id = rig.link.send_states(states)
        track_t, track = [], []
        entered: list[tuple[float, int]] = []
        ended_at = None
        t_first = None
        budget_s = self.timeout_factor * len(states) * self.transition_s + 5.0
        while True:
            frame = rig.next_frame()
            t_first = frame.t_s if t_first is None else t_first
            est = self.localizer.update(frame.image, frame.t_s)
            self.frames += 1
            if est.pose is not None:
                x, y, th_deg = est.pose
                track_t.append(frame.t_s)
                track.append((x, y, math.radians(th_deg)))
            else:
                self.lost_frames += 1
            for ev in rig.events_until(frame.t_s):
                if ev.plan_id != plan_id:
                    continue
                if ev.kind == "STATE_ENTERED":
                    entered.append((rig.event_time_s(ev), int(ev.state)))
                    if on_step is not None:
                        on_step(min(len(entered), len(states)), len(states))
                elif ev.kind in END_KINDS:
                    ended_at = rig.event_time_s(ev)
                    if ev.kind == "STOPPED":
                        raise TrackingError(f"the firmware stopped the sequence ({ev.reason}) after "
                                            f"{len(entered)} of {len(states)} states")
            if ended_at is not None and entered and frame.t_s >= entered[-1][0] + self.transition_s + self.settle_s:
                break
            if frame.t_s - t_first > budget_s:
                raise TrackingError(f"sequence of {len(states)} states not done after {budget_s:.0f} s "
                                    f"({len(entered)} states entered)")
        # The robot may already rest in states[0] (then the firmware need not enter it): what is
        # needed is the start of every transition after it, i.e. entering states[1:].
        tail = entered[-(len(states) - 1):]
        if len(entered) < len(states) - 1 or [s for _, s in tail] != states[1:]:
            raise TrackingError(f"firmware reported entering {[s for _, s in entered][:12]}..., "
                                f"the sequence was {states[:12]}...")
        cuts = cut_times_from_starts([t for t, _ in tail], self.transition_s)
        if len(track_t) < 2:
            raise TrackingError("the camera never found the robot")
        track_t = np.array(track_t)
        # A cut inside a long gap (robot lost, tether over the markers) would be a guess.
        i = np.clip(np.searchsorted(track_t, cuts), 1, len(track_t) - 1)
        gaps = track_t[i] - track_t[i - 1]
        if (bad := np.flatnonzero(gaps > self.max_gap_s)).size:
            k = int(bad[0])
            raise TrackingError(f"robot not tracked around the start of transition {k} "
                                f"(t = {cuts[k]:.2f} s, gap {gaps[k]:.2f} s > {self.max_gap_s} s)")
        try:
            return poses_at(track_t, np.array(track), cuts)
        except ValueError as exc:
            raise TrackingError(f"pose track does not cover the transitions: {exc}") from None
