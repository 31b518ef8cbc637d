"""The closed loop of Sec. III-D: localize the start, plan, send, track, replan, arrive.

The loop is the same for the simulator and the real robot: it talks to a *rig* that has a
handshaken ``link`` (RobotLink), ``next_frame() -> Frame`` (image + time), ``events_until(t)``
(firmware events up to the frame's time) and ``event_time_s(ev)``. It sees only frames, through
the real Localizer; a frame's ``truth`` (simulation) is used for collisions and the log only.

Tracking: the planner predicts the pose after every gait cycle. At each CYCLE_DONE event of the
running plan (step s, cycle c, 0-based) the expected pose is the prediction for that cycle and
the measured pose is the localizer's at the first frame at or after the event.
Replanning (from the measured pose, the new plan replaces the running one at once):
  - at a gait switch (STEP_DONE) when the last position error exceeds ``replan_threshold_cm``;
  - every ``replan_every`` gait cycles, if set (the paper's World 3);
  - when the plan ends outside the goal radius, and after a lost robot is found again.
Stop: inside the goal radius (measured) the limbs are stopped and the run has reached the goal.
Lost: after ``lost_stop_s`` without a pose the limbs are stopped; the loop waits for the
localizer to find the robot again and replans; after ``lost_timeout_s`` it gives up.
Firmware reset (a BOOT event, or the link's FirmwareReset): the plan is gone with the old
firmware. The loop handshakes again (the gait library's hash is checked again), waits for the
limbs' release and a fresh pose, and replans from it; after ``max_resets`` it gives up.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from terresoro.link.errors import FirmwareReset, LinkError
from terresoro.localize.localizer import Localizer
from terresoro.plan.planner import Plan, Planner, PlanningError

from .progress import Progress
from .runlog import RunLog


class LoopFailure(Exception):
    """The run could not reach the goal; the message says why."""


@dataclass
class LoopConfig:
    replan_threshold_cm: float = 3.0     # at a gait switch; inf: never for error
    replan_every: int = 10               # gait cycles; 0: off
    search: str | None = None            # planner search (None: the world's)
    # No progress: the run fails when the cost-to-go at the measured pose has not fallen by
    # progress_min_cm within progress_window_cycles gait cycles (a robot that cannot move, or
    # one that circles). 40 cycles: the longest non-progress stretch of a plan is a turn on the
    # spot, N_R = 9 cycles of the reference R per pair, a U-turn two to four pairs.
    progress_window_cycles: int = 40
    progress_min_cm: float = 1.0
    lost_stop_s: float = 0.5             # no pose this long: stop the limbs
    lost_timeout_s: float = 20.0         # no pose this long: give up
    acquire_timeout_s: float = 3.0       # the robot must be found this soon at the start
    max_duration_s: float = 1800.0       # of loop time (sim: firmware clock)
    max_resets: int = 3                  # firmware resets survived; one more ends the run
    # Clearance guard: stop and replan at once when the measured centre comes within
    # guard_cm of the world's "body may touch" distance (robot radius + 1 cell) and is
    # guard_drop_cm closer to an obstacle than where its plan started. inf: off.
    guard_cm: float = 1.0
    guard_drop_cm: float = 0.5


@dataclass
class LoopState:
    plan: Plan | None = None
    plan_id: int | None = None
    plan_t0: float = 0.0
    plan_no: int = 0
    cycles: int = 0
    cycles_since_plan: int = 0
    replans: int = 0
    replan_reasons: dict = field(default_factory=dict)
    last_err_cm: float = 0.0
    est: object = None                   # last localizer Estimate
    last_pose: tuple | None = None       # last measured pose
    lost_since: float | None = None
    stopped_for_lost: bool = False
    lost_episodes: int = 0
    collisions: int = 0
    collision_frames: int = 0
    in_collision: bool = False
    frames: int = 0
    reached: bool = False
    failure: str | None = None
    interrupted: bool = False       # ended by Ctrl-C / SIGTERM (terresoro.interrupt)
    gait: str = "-"
    step: int = 0
    resets: int = 0
    plan_clearance_cm: float = math.inf  # measured centre's obstacle distance where the plan began
    best_ctg_cm: float = math.inf        # least cost-to-go measured so far (no-progress check)
    cycles_without_progress: int = 0


class ClosedLoop:
    def __init__(self, rig, world, library, robot, *, config: LoopConfig | None = None,
                 log: RunLog | None = None, progress: Progress | None = None, planner=None,
                 localizer=None, on_frame=None):
        self.rig = rig
        self.world = world
        self.library = library
        self.cfg = config or LoopConfig()
        self.log = log or RunLog(None)
        self.progress = progress or Progress(enabled=False)
        # Planners with decreasing safety margins, the world's own c-space last (see _attempts).
        self.planners = list(planner) if isinstance(planner, (list, tuple)) else [planner or Planner(world, library)]
        self.planner = self.planners[0]
        self.localizer = localizer or Localizer(robot, rig.px_per_cm)
        self.on_frame = on_frame        # e.g. a video writer: fn(frame, estimate)
        self.s = LoopState()
        self.plans: list[dict] = []     # every plan sent, with the cycles it ran
        self.catch_interrupt = True     # Ctrl-C ends the run with a summary (False: re-raised)

    # ---- the run --------------------------------------------------------------------------
    def run(self) -> dict:
        wall0 = time.monotonic()
        t_start = None
        try:
            frame = self._acquire()
            t_start = frame.t_s
            self._new_plan(frame.t_s, "start")
            while True:
                try:
                    frame = self._frame()
                    if frame.t_s - t_start > self.cfg.max_duration_s:
                        raise LoopFailure(f"goal not reached within {self.cfg.max_duration_s:g} s")
                    for ev in self.rig.events_until(frame.t_s):
                        self._on_event(ev, frame)
                        if self.s.reached:
                            break
                    if self.s.reached or self._check_frame(frame):
                        break
                except FirmwareReset as exc:
                    # wherever it surfaced (an event, a command): the rest of that step is moot
                    why = str(exc)
                    while True:
                        try:
                            self._recover_reset(why)
                            break
                        except FirmwareReset as again:    # it reset again while reconnecting
                            why = str(again)
                    if self.s.reached:
                        break
        except LoopFailure as exc:
            self.s.failure = str(exc)
            self.log.write("failure", self.s.est.t_s if self.s.est else 0.0, reason=str(exc))
            self.progress.say(f"FAILED: {exc}")
            self._stop_limbs()
        except LinkError as exc:
            # The firmware died, the port went away, a command was refused: the run is over.
            self.s.failure = f"link to the robot failed: {exc}"
            self.log.write("failure", self.s.est.t_s if self.s.est else 0.0, reason=self.s.failure)
            self.progress.say(f"FAILED: {self.s.failure}")
            self._stop_limbs()
        except PlanningError as exc:
            self.s.failure = f"planning failed: {exc}"
            self.log.write("failure", self.s.est.t_s if self.s.est else 0.0, reason=self.s.failure)
            self.progress.say(f"FAILED: {self.s.failure}")
            self._stop_limbs()
        except KeyboardInterrupt:
            # Ctrl-C: stop the robot and still summarise what happened (the caller ignores
            # further Ctrl-Cs meanwhile: terresoro.interrupt), unless the caller wants it raised.
            if not self.catch_interrupt:
                raise           # the rig's close() (session.run's finally) sends the Stop
            self.s.interrupted = True
            self.s.failure = "interrupted (Ctrl-C): robot stopped"
            self.log.write("failure", self.s.est.t_s if self.s.est else 0.0, reason=self.s.failure)
            self.progress.say(f"INTERRUPTED: {self.s.failure}")
            self._stop_limbs()
        t_end = self.s.est.t_s if self.s.est else 0.0
        self.progress.close()
        return self._summary(t_start or 0.0, t_end, time.monotonic() - wall0)

    def _stop_limbs(self):
        try:
            self.rig.link.stop()
        except Exception as exc:   # the link may be the thing that failed
            self.log.write("stop_failed", 0.0, error=str(exc))

    def _frame(self):
        try:
            frame = self.rig.next_frame()
        except RuntimeError as exc:   # the camera stopped delivering frames: stop, report it
            raise LoopFailure(f"camera: {exc}") from None
        est = self.localizer.update(frame.image, frame.t_s)
        self.s.est = est
        self.s.frames += 1
        if est.ok:
            self.s.last_pose = est.pose
        rec = {"status": est.status, "pose": list(est.pose) if est.ok else None,
               "markers": est.markers_visible}
        if frame.truth is not None:
            rec["truth"] = list(frame.truth)
            rec["state"] = frame.state
            rec["collided"] = frame.collided
            if frame.collided and not self.s.in_collision:
                self.s.collisions += 1
                self.log.write("collision", frame.t_s, truth=list(frame.truth), state=frame.state)
                self.progress.say(f"t={frame.t_s:.1f}s COLLISION at true pose "
                                  f"({frame.truth[0]:.1f}, {frame.truth[1]:.1f}) cm")
            self.s.collision_frames += int(frame.collided)
            self.s.in_collision = frame.collided
        if "lag_s" in frame.info:
            rec["lag"] = frame.info["lag_s"]
        self.log.write("frame", frame.t_s, **rec)
        if self.on_frame is not None:
            self.on_frame(frame, est)
        return frame

    def _acquire(self):
        frame = self._frame()
        t0 = frame.t_s
        while not self.s.est.ok:
            if frame.t_s - t0 > self.cfg.acquire_timeout_s:
                raise LoopFailure(f"the robot was not found in the camera's frames within "
                                  f"{self.cfg.acquire_timeout_s:g} s at the start")
            frame = self._frame()
        self.log.write("start_localized", frame.t_s, pose=list(self.s.est.pose),
                       markers=self.s.est.markers_visible)
        return frame

    # ---- planning -------------------------------------------------------------------------
    def _halt(self) -> None:
        """Stop the limbs and wait (consuming frames) until the release transition is over, so
        the robot stands still while the new plan is made and the plan starts where it was made."""
        self.rig.link.stop()
        t0 = self.s.est.t_s if self.s.est else 0.0
        t_stop = None
        settle = self._settle_s()
        while True:
            frame = self._frame()
            for ev in self.rig.events_until(frame.t_s):
                self.log.write("event", self.rig.event_time_s(ev), kind=ev.kind, plan_id=ev.plan_id,
                               step=ev.step_index, cycle=ev.cycle_index, reason=ev.reason, current=False)
                self._check_boot(ev)
                if ev.kind in ("STOPPED", "PLAN_DONE") and ev.plan_id == self.s.plan_id:
                    t_stop = self.rig.event_time_s(ev)
            if t_stop is None and frame.t_s - t0 > 2.0:
                t_stop = t0      # no STOPPED came (nothing was running): settle from the request
            if t_stop is not None and frame.t_s >= t_stop + settle and self.s.est.ok:
                return
            if frame.t_s - t0 > self.cfg.lost_timeout_s:
                raise LoopFailure(f"the robot could not be seen after stopping it for a replan"
                                  f" ({frame.t_s - t0:.1f} s)")

    # After a release the limbs unwind for one transition; the loop waits this much longer
    # before it takes the robot as standing (the wait it has always had, now in one place).
    SETTLE_MARGIN_MS = 60.0   # [ms]

    def _settle_s(self) -> float:
        """Seconds from a release (Stop, a plan's end) until the robot stands still."""
        return (self.library.transition_ms + self.SETTLE_MARGIN_MS) / 1000.0

    def _settle(self, t_from: float, recheck_boot: bool = True) -> None:
        """Consume frames until the limbs' release after t_from is over and the robot is seen."""
        settle = self._settle_s()
        while not (self.s.est.t_s >= t_from + settle and self.s.est.ok):
            frame = self._frame()
            for ev in self.rig.events_until(frame.t_s):
                self.log.write("event", self.rig.event_time_s(ev), kind=ev.kind, plan_id=ev.plan_id,
                               step=ev.step_index, cycle=ev.cycle_index, reason=ev.reason, current=False)
                if recheck_boot:
                    self._check_boot(ev)
            if frame.t_s - t_from > self.cfg.lost_timeout_s:
                raise LoopFailure(f"the robot could not be seen after its plan ended"
                                  f" ({frame.t_s - t_from:.1f} s)")

    def _new_plan(self, t_s: float, reason: str, running: bool = False, settle_from=None) -> None:
        if running:
            self._halt()
            t_s = self.s.est.t_s
        elif settle_from is not None:
            self._settle(settle_from)     # the firmware released the limbs at the plan's end
            t_s = self.s.est.t_s
        pose = self.s.last_pose
        if self._at_goal(t_s):
            return     # the robot came inside the goal radius while it was being stopped
        if self.s.plan is not None:
            self.s.replans += 1
            self.s.replan_reasons[reason] = self.s.replan_reasons.get(reason, 0) + 1
            self.plans[-1]["abandoned_at_cycle"] = self.s.cycles_since_plan
            self.plans[-1]["end_reason"] = reason
        t0 = time.perf_counter()
        plan, errors, used = None, [], 0
        for k, (planner, start) in enumerate(self._attempts(pose)):
            try:
                plan = planner.plan(start=start, search=self.cfg.search)
                used = k
                break
            except PlanningError as exc:
                errors.append(str(exc))
                self.log.write("plan_fallback", t_s, error=str(exc))
        if plan is None:
            raise PlanningError(f"from the measured pose ({pose[0]:.1f}, {pose[1]:.1f}) cm, "
                                f"{pose[2]:.0f} deg ({reason}): {errors[-1] if errors else 'no free start within reach'}")
        if tuple(plan.start[:2]) != tuple(pose[:2]):
            self.log.write("start_projected", t_s, measured=list(pose), start=list(plan.start),
                           moved_cm=math.hypot(plan.start[0] - pose[0], plan.start[1] - pose[1]))
        plan_s = time.perf_counter() - t0
        steps = [(st.gait, st.cycles) for st in plan.steps]
        if not steps:
            raise LoopFailure(f"the planner returned an empty plan from ({pose[0]:.1f}, {pose[1]:.1f})"
                              " cm outside the goal radius")
        if hasattr(self.rig, "host_delay"):
            self.rig.host_delay("plan")   # the simulated robot walks on while the host plans
        if hasattr(self.rig, "catch_up"):
            self.rig.catch_up()    # planning took time: drop the frames that went stale
        full_time_s = plan.expected_time_s      # the whole plan's, before any truncation
        cap = getattr(getattr(self.rig.link, "info", None), "max_steps", 0) or len(steps)
        if len(steps) > cap:
            # The firmware holds cap steps; the loop replans when they are done ("plan_ended"),
            # so only the steps that fit are sent (and tracked).
            self.log.write("plan_truncated", t_s, steps=len(steps), sent=cap)
            steps = steps[:cap]
            plan = plan.head(cap)
        self.s.plan_id = self.rig.link.send_plan(steps, mode="now")
        self.s.plan_clearance_cm = self._clearance(self.s.last_pose)
        self.s.plan, self.s.plan_t0, self.s.plan_no = plan, t_s, self.s.plan_no + 1
        self.s.cycles_since_plan = 0
        self.s.step, self.s.gait = 0, steps[0][0]
        entry = {"plan_no": self.s.plan_no, "plan_id": self.s.plan_id, "reason": reason, "t": t_s,
                 "start": list(plan.start), "steps": steps, "length_cm": plan.length_cm,
                 "n_cycles": plan.n_cycles, "planning_s": plan_s, "fallback": used > 0,
                 "expected_time_s": full_time_s,
                 "margin_cm": self._margin_of(plan),
                 "path": plan.path_xy().tolist(),
                 "poses": [[p.step, p.cycle, p.x_cm, p.y_cm, p.theta_deg] for p in plan.poses]}
        self.plans.append(entry)
        self.log.write("plan", t_s, **entry)
        if reason != "start":
            self.progress.say(f"t={t_s:.1f}s replan #{self.s.replans} ({reason}): "
                              f"{' '.join(f'{g}x{n}' for g, n in steps)}")
        else:
            self.progress.say(f"plan: {' '.join(f'{g}x{n}' for g, n in steps)} "
                              f"({plan.n_cycles} cycles, {plan.length_cm:.1f} cm)")

    def _attempts(self, pose):
        """(planner, start) pairs to try in order.

        The planners have decreasing safety margins (session.make_planners). First, from the
        measured pose, each planner the pose is outside the c-space of: the first is the largest
        margin the robot still has, and its path keeps that clearance. Then the same planners
        again from the measured pose for the ones whose margin it is inside: the planner lets
        such a start escape, but its first rotate-translate pair is only checked against the
        thin "body may touch" grid, so that pair may run along an obstacle (what made World 2's
        corner contacts). Last, from the nearest free point (``_free_start``): the robot is not
        there, so the plan runs offset by up to the projection distance towards the obstacle."""
        inside = [bool(p.in_cspace(pose[0], pose[1])) for p in self.planners]
        for planner, occ in zip(self.planners, inside):
            if not occ:
                yield planner, tuple(pose)
        for planner, occ in zip(self.planners, inside):
            if occ:
                yield planner, tuple(pose)
        free = self._free_start(pose)
        if free is not None and free[:2] != tuple(pose[:2]):
            for planner in self.planners:
                yield planner, free

    def _clearance(self, pose) -> float:
        """Distance (cm) from the pose's centre to the nearest obstacle or border (world grid)."""
        if pose is None:
            return math.inf
        return self.planners[-1].clearance_cm(pose[0], pose[1])

    def _guard_tripped(self) -> float | None:
        """The measured clearance if the clearance guard trips (see LoopConfig.guard_cm)."""
        limit = self.planners[-1].touch_cm + self.cfg.guard_cm
        d = self._clearance(self.s.last_pose)
        if d < limit and d < self.s.plan_clearance_cm - self.cfg.guard_drop_cm:
            return d
        return None

    def _margin_of(self, plan) -> float:
        """The safety margin (cm beyond the world's own inflation) a plan was made with."""
        def d(params):
            return params["cost_decay_cm"] * math.log(1.0 / params["occupancy_threshold"])
        return round(d(plan.params) - d(self.planners[-1].params), 3)

    def _free_start(self, pose, reach_cm: float = 4.0, step_cm: float = 0.25):
        """The measured pose, or the nearest point outside the c-space obstacle of the first
        planner that has one within reach_cm (same heading); None if there is none.

        Between replans the robot strays by a few centimetres; when that takes its centre into
        the c-space margin (the body itself still clear) the planner refuses to start there.
        Planning from the nearest free point instead leads it out; the next replan corrects the
        small offset."""
        x, y = pose[0], pose[1]
        r = np.arange(-reach_cm, reach_cm + 1e-9, step_cm)
        gx, gy = np.meshgrid(r, r)
        d = np.hypot(gx, gy).ravel()
        order = np.argsort(d, kind="stable")
        px, py, d = x + gx.ravel()[order], y + gy.ravel()[order], d[order]
        keep = d <= reach_cm
        px, py = px[keep], py[keep]
        for planner in self.planners:
            occ = planner.in_cspace(px, py)
            if not occ[0]:
                return tuple(pose)
            free = np.flatnonzero(~occ)
            if len(free):
                i = free[0]
                return (float(px[i]), float(py[i]), float(pose[2]))
        return None

    def _at_goal(self, t_s: float) -> bool:
        """If the last measured pose is inside the goal radius: stop the limbs, mark reached."""
        if self.s.reached:
            return True
        est = self.s.est
        if est is None or not est.ok:
            return False
        gx, gy = self.world.goal
        dist = math.hypot(est.pose[0] - gx, est.pose[1] - gy)
        if dist > self.world.goal_radius_cm:
            return False
        self.rig.link.stop()
        self.s.reached = True
        self.log.write("goal_reached", est.t_s, pose=list(est.pose), dist_cm=dist)
        self.progress.say(f"t={est.t_s:.1f}s goal reached: {dist:.2f} cm from the goal")
        return True

    def _expected(self, step: int, cycle: int):
        for p in self.s.plan.poses:
            if p.step == step and p.cycle == cycle + 1:
                return (p.x_cm, p.y_cm, p.theta_deg)
        return None

    # ---- events ---------------------------------------------------------------------------
    def _on_event(self, ev, frame) -> None:
        t = self.rig.event_time_s(ev)
        mine = ev.plan_id == self.s.plan_id
        if ev.kind != "STATE_ENTERED":
            self.log.write("event", t, kind=ev.kind, plan_id=ev.plan_id, step=ev.step_index,
                           cycle=ev.cycle_index, reason=ev.reason, current=mine)
        self._check_boot(ev)
        if not mine or self.s.stopped_for_lost or self.s.reached:
            return
        if ev.kind == "STATE_ENTERED":
            if ev.step_index < len(self.s.plan.steps):
                self.s.step, self.s.gait = ev.step_index, self.s.plan.steps[ev.step_index].gait
        elif ev.kind == "CYCLE_DONE":
            self.s.cycles += 1
            self.s.cycles_since_plan += 1
            exp = self._expected(ev.step_index, ev.cycle_index)
            meas = self.s.est.pose if self.s.est.ok else None
            rec = {"cycle": self.s.cycles, "plan_no": self.s.plan_no, "step": ev.step_index,
                   "step_cycle": ev.cycle_index, "gait": self.s.gait, "expected": exp,
                   "measured": meas, "truth": list(frame.truth) if frame.truth else None}
            if exp is not None and meas is not None:
                self.s.last_err_cm = math.hypot(meas[0] - exp[0], meas[1] - exp[1])
                rec["pos_err_cm"] = self.s.last_err_cm
                rec["heading_err_deg"] = (meas[2] - exp[2] + 180.0) % 360.0 - 180.0
            self.log.write("cycle", t, **rec)
            self._check_progress(t)
            if self.cfg.replan_every and self.s.cycles_since_plan >= self.cfg.replan_every:
                self._new_plan(frame.t_s, "every_n_cycles", running=True)
        elif ev.kind == "STEP_DONE":
            last = ev.step_index + 1 >= len(self.s.plan.steps)
            self.log.write("gait_switch", t, step=ev.step_index, pos_err_cm=self.s.last_err_cm,
                           measured=self.s.last_pose, last_step=last)
            if not last and self.s.last_err_cm > self.cfg.replan_threshold_cm:
                self._new_plan(frame.t_s, "threshold", running=True)
        elif ev.kind == "PLAN_DONE":
            self._new_plan(frame.t_s, "plan_ended", settle_from=t)
        elif ev.kind == "STOPPED" and ev.reason != "REPLACED":
            raise LoopFailure(f"the firmware stopped the plan itself (reason {ev.reason})")

    def _progress_window_cycles(self) -> int:
        return self.cfg.progress_window_cycles

    def _check_progress(self, t: float) -> None:
        """Fail when the cost-to-go at the measured pose has not improved for a window of cycles."""
        s, cfg = self.s, self.cfg
        pose = s.est.pose if s.est is not None and s.est.ok else None
        c = self.planners[-1].progress_cost_at(pose[0], pose[1]) if pose else math.inf
        if c < s.best_ctg_cm - cfg.progress_min_cm:
            s.best_ctg_cm, s.cycles_without_progress = c, 0
            return
        s.cycles_without_progress += 1
        if s.cycles_without_progress >= self._progress_window_cycles():
            self._no_progress(t)

    def _no_progress(self, t: float) -> None:
        """The cost-to-go has not improved over the window: the run fails (the uncertainty
        loop hands over to steering first)."""
        s = self.s
        raise LoopFailure(
            f"no progress: the cost-to-go to the goal has not fallen below "
            f"{s.best_ctg_cm:.1f} cm (by {self.cfg.progress_min_cm:g} cm) in the last "
            f"{s.cycles_without_progress} gait cycles")

    # ---- firmware resets ------------------------------------------------------------------------
    def _check_boot(self, ev) -> None:
        if ev.kind == "BOOT":
            raise FirmwareReset(f"the firmware restarted (BOOT at {self.rig.event_time_s(ev):.2f} s)"
                                f" while plan {self.s.plan_id} was the loop's")

    def _recover_reset(self, why: str) -> None:
        """Reconnect after a firmware reset, relocalize and replan from the measured pose."""
        s = self.s
        t = s.est.t_s if s.est else 0.0
        s.resets += 1
        self.log.write("firmware_reset", t, reason=why, resets=s.resets, plan_id=s.plan_id)
        self.progress.say(f"t={t:.1f}s FIRMWARE RESET ({why}): reconnecting")
        if s.resets > self.cfg.max_resets:
            raise LoopFailure(f"the firmware reset {s.resets} times (limit {self.cfg.max_resets}"
                              f" resets per run); the last: {why}")
        s.plan_id = None                 # that plan died with the old firmware
        info = self.rig.reconnect()
        self.log.write("reconnected", t, library_hash=f"0x{info.library_hash:08x}",
                       max_steps=info.max_steps)
        # The reset released the limbs; once that is over and the robot is seen, replan from
        # the measured pose. A stale lost-robot stop no longer applies: the robot stands still.
        s.stopped_for_lost = False
        self._settle(t, recheck_boot=False)
        self._new_plan(s.est.t_s, "firmware_reset")

    # ---- per frame: goal and lost robot --------------------------------------------------------
    def _check_frame(self, frame) -> bool:
        est, s, cfg = self.s.est, self.s, self.cfg
        gx, gy = self.world.goal
        if est.ok:
            if s.lost_since is not None:
                self.log.write("reacquired", frame.t_s, after_s=frame.t_s - s.lost_since,
                               pose=list(est.pose))
                self.progress.say(f"t={frame.t_s:.1f}s robot found again after "
                                  f"{frame.t_s - s.lost_since:.1f} s")
                s.lost_since = None
                if s.stopped_for_lost:
                    s.stopped_for_lost = False
                    self._new_plan(frame.t_s, "reacquired")
            dist = math.hypot(est.pose[0] - gx, est.pose[1] - gy)
            if self._at_goal(frame.t_s):
                return True
            if s.plan is not None and not s.stopped_for_lost and (d := self._guard_tripped()) is not None:
                # R turns by 2.6 +- 2.9 deg a cycle on this robot and translates 1.5 cm: a heading
                # error swings its path towards an obstacle within a few cycles, before a gait
                # switch or the every-N check would notice (world2 seed 112, docs/closed-loop.md).
                self.log.write("clearance_guard", frame.t_s, clearance_cm=d,
                               plan_clearance_cm=s.plan_clearance_cm, pose=list(est.pose))
                self._new_plan(frame.t_s, "clearance", running=True)
                return self.s.reached
            self.progress.update(f"t={frame.t_s:6.1f}s  plan {s.plan_no} gait {s.gait:<3} "
                                 f"step {s.step + 1}/{len(s.plan.steps)}  cycle {s.cycles:4d}  "
                                 f"goal {dist:5.1f} cm  err {s.last_err_cm:4.1f} cm  "
                                 f"replans {s.replans}")
            return False
        if s.lost_since is None:
            s.lost_since = frame.t_s
            s.lost_episodes += 1
            self.log.write("lost", frame.t_s, last_pose=s.last_pose)
        lost_for = frame.t_s - s.lost_since
        if lost_for >= cfg.lost_stop_s and not s.stopped_for_lost:
            self.rig.link.stop()
            s.stopped_for_lost = True
            self.log.write("lost_stop", frame.t_s, lost_for_s=lost_for)
            self.progress.say(f"t={frame.t_s:.1f}s ROBOT LOST (no markers for {lost_for:.1f} s):"
                              " limbs stopped, waiting to find it again")
        if lost_for >= cfg.lost_timeout_s:
            raise LoopFailure(f"robot lost: the localizer found no pose for {lost_for:.1f} s"
                              f" (limit {cfg.lost_timeout_s:g} s); last pose {_pose_text(s.last_pose)}")
        return False

    # ---- the summary ------------------------------------------------------------------------
    def _summary(self, t0: float, t1: float, wall_s: float) -> dict:
        s = self.s
        frames = self.log.of("frame")
        truth = np.array([f["truth"][:2] for f in frames if f.get("truth")], dtype=float).reshape(-1, 2)
        meas = np.array([f["pose"][:2] for f in frames if f.get("pose")], dtype=float).reshape(-1, 2)
        gx, gy = self.world.goal

        def length(xy):
            return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0

        # Path lengths, true and measured, both through the poses at the gait-cycle ends (as the
        # planned path): inside a cycle the body rocks back and forth by centimetres that are not
        # progress, and the localizer's per-frame jitter would add up over a long run.
        out = {
            "world": self.world.name, "library": self.library.name,
            "library_path": str(self.library.path) if self.library.path else None,
            "rig": getattr(self.rig, "kind", "?"),
            "reached": s.reached, "failure": s.failure, "interrupted": s.interrupted,
            "collisions": s.collisions, "collision_frames": s.collision_frames,
            "replans": s.replans, "replan_reasons": s.replan_reasons, "plans": len(self.plans),
            "firmware_resets": s.resets,
            "gait_cycles": s.cycles, "lost_episodes": s.lost_episodes,
            "duration_s": t1 - t0, "duration_wall_s": wall_s,
            "realtime_factor": (t1 - t0) / wall_s if wall_s > 0 else None,
            "frames": s.frames,
            "final_error_cm": (math.hypot(s.last_pose[0] - gx, s.last_pose[1] - gy)
                               if s.last_pose else None),
            "path_length_planned_cm": self.plans[0]["length_cm"] if self.plans else None,
            # the first plan's own prediction of the time to the goal (its gaits' periods)
            "predicted_time_s": self.plans[0].get("expected_time_s") if self.plans else None,
            "path_length_measured_cm": length(_cycle_ends(self.log, "measured", meas)),
            "config": asdict(self.cfg),
        }
        if len(truth):
            out["final_error_true_cm"] = float(math.hypot(truth[-1, 0] - gx, truth[-1, 1] - gy))
            # Sampled at the gait-cycle ends, like the planned path: inside a cycle the body
            # rocks back and forth by centimetres that are not progress.
            out["path_length_true_cm"] = length(_cycle_ends(self.log, "truth", truth))
        for key in ("clock_mode", "speed", "seed", "frame_cost_s", "lag_s_max", "frames_skipped", "firmware",
                    "clock_resyncs", "clock_correction_ms_max"):
            if hasattr(self.rig, key):
                out[key] = getattr(self.rig, key)
        if hasattr(self.rig, "lag_s_sum") and s.frames:
            out["lag_s_mean"] = self.rig.lag_s_sum / s.frames
        return out


def _cycle_ends(log, key: str, frames_xy: np.ndarray) -> np.ndarray:
    """The (x, y) of `key` ("truth" or "measured") at the first frame, every gait-cycle end and the
    last frame."""
    if not len(frames_xy):
        return frames_xy
    ends = [c[key][:2] for c in log.of("cycle") if c.get(key)]
    return np.array([frames_xy[0]] + ends + [frames_xy[-1]], dtype=float)


def _pose_text(pose) -> str:
    """A pose for a message: cm to 0.1, degrees to 1 (not 15 digits)."""
    if pose is None:
        return "none"
    return f"({pose[0]:.1f} cm, {pose[1]:.1f} cm, {pose[2]:.0f} deg)"
