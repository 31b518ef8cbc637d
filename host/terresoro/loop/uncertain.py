"""The closed loop under uncertainty (``--loop uncertainty``): plans that know their spread,
replans on evidence without stopping, and gaits learned while walking.

Differences from the classic loop (closed_loop.ClosedLoop, kept as ``--loop classic``):

- One planner with the chance-constrained collision check (``collision_check: chance``) and the
  expected-time objective; no graded margins, no clearance guard, no projected starts.
- Tracking: at each CYCLE_DONE the measured pose is compared with the plan's predicted
  distribution for that cycle (mean and first-order covariance from the gaits' covariances,
  the one the chance check used, plus the localizer's spread): Mahalanobis distance squared.
- Replan on evidence: when that distance exceeds ``mahalanobis_d2`` (chi-square, 3 degrees of
  freedom) or when the rest of the plan, re-evaluated from the measured pose, breaks the chance
  constraint (a cycle's collision probability above epsilon, and above what the plan itself
  predicted there). The fixed triggers (error over a threshold at a gait switch, every N
  cycles) remain as options, off by default.
- Replan without stopping: the new plan starts from the predicted pose at the end of the cycle
  that is running (measured pose (+) that cycle's learned motion, its spread added) and is sent
  with replace mode ``after_cycle``: the firmware switches at that cycle's end. An evidence
  replan's plan replaces the running one only when it is better than what remains of it, scored
  from the same pose (plan_choice.choose); otherwise the loop walks on with the old rest and
  tracks it from there.
- Long plans are streamed: the firmware holds ``Info.max_steps`` steps, and the rest of a
  longer plan is appended (mode ``append``, the same plan) as steps complete, so a long route
  is one plan, not one per 32 steps with a stop and a replan from rest between them.
- Learning: each completed cycle's measured twist (between the measured poses at its two
  ends) updates that gait's estimate (plan.gait_estimate, NIW with forgetting); replans use the
  learned library. The log's ``cycle`` records carry the estimate; session writes it with
  ``--learn-out``.
- Steering (``--steer``, plan/steer.py): where the widest corridor to the goal is narrower than
  a plan's blind stretch can pass at the chance bound (a robot whose spread is as large as its
  motion), the loop chooses each cycle's gait at the end of the cycle before, instead of
  following plans; it plans again where the corridor is twice as wide. Steering commands are
  one-gait plans, counted as ``steers``, not replans.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from terresoro import se2
from terresoro.plan import steer
from terresoro.plan.gait_estimate import GaitEstimator
from terresoro.plan.planner import Planner, PlanningError
from terresoro.plan.spread import compose_cov, to_rad_cov
from terresoro.plan.steer_value import SteeringValue

from .closed_loop import ClosedLoop, LoopFailure
from .plan_choice import Prospect, choose
from .value_solver import ValueSolver

CHI2_3_999 = 16.27      # chi-square quantile, 3 dof, 0.999: a false alarm every ~1000 cycles
CHI2_3_99 = 11.34       # chi-square quantile, 3 dof, 0.99
# A plan is made to pass obstacles at collision probability epsilon, and one standard deviation
# of ordinary tracking noise moves the rest of it across that line about half the time: with
# the trigger at epsilon itself, world1 seed 100 replanned 16 times for risk in its first 80 s
# while every Mahalanobis distance stayed below 2.5 (and at 5 epsilon world2 seed 100 still
# replanned 10 times). Two tiers therefore: the cycles a new plan can no longer change (the
# running one, the one a replan made now waits for, and one more) must keep the plan's own
# bound, epsilon; the later ones, which the loop will look at again with a smaller spread,
# trigger at RISK_FACTOR x epsilon (z 2.33 -> 1.28 sigma at epsilon 0.01).
IMMINENT_CYCLES = 3
RISK_FACTOR = 10.0
# The triggers whose replan is a question (is there a better plan?) answered by
# plan_choice.choose; the fixed ones (threshold, every_n_cycles: the paper's settings) replace.
EVIDENCE = ("mahalanobis", "collision_risk")
STEERING = ("auto", "always", "never")      # when the loop steers cycle by cycle (plan/steer.py)
STEER_BY = ("value", "field")               # how it chooses: plan/steer_value.py, or steer.choose


class UncertaintyLoop(ClosedLoop):
    """``ClosedLoop`` with evidence-driven, non-stopping replans and online gait learning."""

    MAHALANOBIS_D2 = CHI2_3_999      # the tracking trigger's default threshold
    # Replans plan with a gait's learned estimate only when it rules out the library's mean at
    # this level (GaitEstimator.library): in the matched case (world2 seed 115) six T1 cycles
    # moved the estimate's turn from the library's -0.40 to -0.86 deg a cycle, about one
    # standard error of that mean, and the rest of the plan re-evaluated with it went from a
    # collision probability of 0.15 to 0.69: a replan for noise.
    LEARNED_D2 = CHI2_3_99

    def __init__(self, rig, world, library, robot, *, planner: Planner, learn: bool = True,
                 mahalanobis_d2: float | None = None, steering: str = "auto", steer_by: str = "value",
                 **kw):
        super().__init__(rig, world, library, robot, planner=planner, **kw)
        self.cfg = replace(self.cfg, guard_cm=-math.inf)     # the chance check subsumes the guard
        if not planner.chance:
            raise ValueError("the uncertainty loop needs a planner with collision_check 'chance'")
        self.base_planner = planner
        self.estimator = GaitEstimator(library)
        self.learn = learn
        self.mahalanobis_d2 = float(self.MAHALANOBIS_D2 if mahalanobis_d2 is None else mahalanobis_d2)
        # plan_id -> {"plan" (the whole plan, streamed), "sent" (its steps sent), "planner",
        # "track_pose" (N, 3) x, y, theta_deg, "track_cov" (N, 3, 3): what each cycle is
        # tracked against (re-anchored when a replan keeps the plan)}
        self.plans_by_id: dict[int, dict] = {}
        self.replans_declined = 0                    # evidence replans whose plan was not better
        # plans sent after_cycle that have not begun, oldest first: a steering command may
        # replace one that has begun in the firmware before its first event reached the loop
        self.pending: list[int] = []
        self.cycle_start: dict | None = None        # measured pose where the running cycle began
        self.prev_last_state: int | None = None     # the state the running cycle was entered from
        self.learned_cycle: int | None = None       # the last cycle given to the estimator
        # the transition running now: (gait, j, measured pose where it began, whether it is
        # the j-th of the gait's own cycle), learned when the next begins (_on_transition_begun)
        self.entered: tuple | None = None
        if steering not in STEERING:
            raise ValueError(f"steering must be one of {STEERING}, got {steering!r}")
        self.steer_mode = steering
        if steer_by not in STEER_BY:
            raise ValueError(f"steer_by must be one of {STEER_BY}, got {steer_by!r}")
        self.steer_by = steer_by
        self.steering = False                        # steering now (plan/steer.py), not planning
        self.plans_stalled = False                   # plans made no progress: steer to the end
        self.steers = 0                              # steering commands sent
        self._steer_cache: tuple | None = None       # (estimates' key, library, planner or None)
        self._value: SteeringValue | None = None     # steering's value, of the gaits it was solved for
        self._value_age = 0                          # choices made from it
        # a value is solved at once where the clock stands still while the host computes
        # (lockstep), in the background where the robot walks on (loop/value_solver.py)
        self._solver = ValueSolver(background=rig.clock_mode != "lockstep",
                                   within=self.STEER_WITHIN_CYCLE)

    # Steering's value prices only the touches at the cycles' ends, not those inside a cycle
    # (SteeringValue's ``within``), though the gaits' transitions are learned (item 3) and the
    # value can. Why: judged as the simulator judges with a perfect model (bench/steer_routes.py
    # --robot primitives) the price took World 1's touches from 2.8 % to 1.9 % of 1200 routes,
    # but in the loop, on the first seeds of mismatch_exp2 (seventeenth session, partial),
    # first runs were slower (726-802 s against main's 567-577 s on seeds 100-101) and one had
    # a contact (seed 100, 2 frames), where main's had none: not shown better in the loop yet.
    STEER_WITHIN_CYCLE = False

    # ---- planning -------------------------------------------------------------------------
    def _current_planner(self) -> Planner:
        if not self.learn or not any(p.n for p in self.estimator.post.values()):
            return self.base_planner
        learned = self.estimator.library(evidence_d2=self.LEARNED_D2)
        if all(a is b for a, b in zip(learned.gaits, self.library.gaits)):
            return self.base_planner
        return self.base_planner.with_library(learned)

    def _new_plan(self, t_s: float, reason: str, running: bool = False, settle_from=None) -> None:
        """Plan from the measured pose of a robot standing still (start, plan end, reacquired,
        firmware reset); ``running`` replans go through _replan_ahead instead."""
        if running:
            self._replan_ahead(t_s, reason)
            return
        if settle_from is not None:
            self._settle(settle_from)
            t_s = self.s.est.t_s
        if self._at_goal(t_s):
            return
        pose = tuple(self.s.last_pose)
        cov = self.planner.start_cov()
        if self._steer_from(pose, t_s):
            self._send_steer(t_s, reason, pose, cov, mode="now", start_state=0, predicted_from=None)
            return
        self._send(t_s, reason, pose, cov, mode="now", predicted_from=None)

    # ---- steering (plan/steer.py) ----------------------------------------------------------
    def _steer_library(self):
        """Steering's gaits: the learned means where the evidence rules the library's out (as
        _current_planner), every learned spread wider than the library's (its risk filter
        needs the spread the robot shows) and the learned switch cycles. Made again only when
        the estimates changed; None while nothing is learned (the library's own)."""
        if not self.learn or not (any(p.n for p in self.estimator.post.values()) or self.estimator.entry_post):
            return None
        # (the transitions learned are taken as they stand when the cycles' estimates change:
        # only a solve of steering's value reads them, and keyed on them the library and its
        # planner were made again at every transition, which took the loop's time 4-fold)
        key = (tuple((p.n, p.rejected, p.reseeded) for p in self.estimator.post.values()),
               tuple((k, p.n) for k, p in self.estimator.entry_post.items()))
        if self._steer_cache is None or self._steer_cache[0] != key:
            learned = self.estimator.library(evidence_d2=self.LEARNED_D2, learned_spread=True)
            self._steer_cache = (key, learned, None)
        return self._steer_cache[1]

    def _steer_planner(self) -> Planner:
        """The planner of steering's gaits (``_steer_library``), made when it is first needed:
        the check whether to steer, at every cycle, needs only the gaits."""
        library = self._steer_library()
        if library is None:
            return self.base_planner
        key, _, planner = self._steer_cache
        if planner is None:
            planner = self.base_planner.with_library(library)
            self._steer_cache = (key, library, planner)
        return planner

    @property
    def pending_id(self) -> int | None:
        """The latest plan sent after_cycle that has not begun (None: none)."""
        return self.pending[-1] if self.pending else None

    def _wants_steering(self, pose) -> bool:
        """Whether to steer from ``pose`` (x, y, theta_deg): ``steering`` always / never, or
        (auto) when the widest corridor from there to the goal leaves the body less than z
        sigma of a plan's blind stretch (steer.needs_steering)."""
        if self.steer_mode != "auto":
            return self.steer_mode == "always"
        if self.plans_stalled:
            return True
        return steer.needs_steering(self.base_planner, pose, steering=self.steering,
                                    library=self._steer_library())

    def _set_steering(self, on: bool, t_s: float, pose) -> None:
        if on != self.steering:
            self.steering = on
            self.log.write("steering", t_s, on=on, pose=list(pose))
            self.progress.say(f"t={t_s:.1f}s {'steering cycle by cycle' if on else 'planning again'}"
                              f" at ({pose[0]:.1f}, {pose[1]:.1f}) cm")

    def _steer_from(self, pose, t_s: float) -> bool:
        want = self._wants_steering(pose)
        self._set_steering(want, t_s, pose)
        return want

    # Steering's value (--steer-by value, the default) is solved again for the learned gaits
    # when a gait's mean has moved by more than VALUE_SHIFT_SIGMA of its cycle's spread, or its
    # spread by more than VALUE_SPREAD_RATIO, since the gaits it was solved for; and no sooner
    # than VALUE_MIN_CHOICES after the last solve: a solve from the last value costs 4-15 s of
    # CPU (World 1, the exp2 robot), and in a first run the gaits move that much every few
    # cycles for a minute (at 0.5 sigma, 1.25x and 5 choices a run solved at every fifth
    # choice). The cycle chosen is priced by the latest gaits in any case (SteeringValue.choose).
    VALUE_SHIFT_SIGMA = 1.0
    VALUE_SPREAD_RATIO = 1.5
    VALUE_MIN_CHOICES = 20

    def _choose_steer(self, planner: Planner, start, cov, state, t_s: float):
        """The steering choice from ``start`` (spread ``cov``, curl state ``state``), by the
        field (steer.choose) or by value (``--steer-by``)."""
        value = self._steer_value(planner, t_s) if self.steer_by == "value" else None
        if value is not None:
            return value.choose(start, cov, state, planner)
        return steer.choose(planner, start, cov, state)   # by field, or until the first value

    def _steer_value(self, planner: Planner, t_s: float) -> SteeringValue | None:
        """Steering's value for ``planner``'s gaits: solved when first needed, then again from
        the last one when the gaits moved (VALUE_SHIFT_SIGMA, VALUE_SPREAD_RATIO). None while
        the first is being solved in the background (``_solver``)."""
        done = self._solver.ready()
        if done is not None:
            self._take_value(done, t_s)
        v = self._value
        if not self._solver.solving() and (v is None or (
                v.library is not planner.library and self._value_age >= self.VALUE_MIN_CHOICES
                and _gaits_moved(v.library, planner.library, self.VALUE_SHIFT_SIGMA,
                                 self.VALUE_SPREAD_RATIO))):
            done = self._solver.request(planner, warm=v)
            if done is not None:
                self._take_value(done, t_s)
        if self._value is not None:
            self._value_age += 1
        return self._value

    def _take_value(self, value: SteeringValue, t_s: float) -> None:
        self._value, self._value_age = value, 0
        self.log.write("steer_value", t_s, improvements=value.improvements,
                       solve_s=round(value.solve_s, 3), background=self._solver.background)

    def _send_steer(self, t_s, reason, start, cov, mode, start_state, predicted_from, choice=None) -> None:
        """Send the steering choice from ``start`` (spread ``cov``, curl state ``start_state``):
        ``choice``, or the one made here."""
        planner = self._steer_planner()
        ch = choice if choice is not None else self._choose_steer(planner, start, cov, start_state, t_s)
        plan = planner.plan_of_steps(start, [(ch.gait, self.STEER_SEND_CYCLES)], cov, start_state)
        self.steers += 1
        self._send(t_s, reason, start, cov, mode=mode, predicted_from=predicted_from, planner=planner,
                   start_state=start_state, plan=plan, replan=False, expected_time_s=ch.time_s)

    # While steering, no progress is judged over this many cycles at least: the exp2 robot
    # (its gaits move it 0.2-1.1 cm a cycle with a spread of 0.4-1.1 cm) went up to 96 cycles
    # without lowering its best cost-to-go by 1 cm on runs that reached the goal (12 seeds,
    # planning with the truth's own library).
    STEER_PROGRESS_WINDOW_CYCLES = 150

    def _progress_window_cycles(self) -> int:
        base = super()._progress_window_cycles()
        steering = self.steering or self.plans_stalled     # handed over, or to be at the next cycle
        return max(base, self.STEER_PROGRESS_WINDOW_CYCLES) if steering else base

    def _no_progress(self, t: float) -> None:
        """Plans that have stopped gaining on the goal hand over to steering (``--steer auto``)
        for the rest of the run, which then fails only when steering makes no progress either
        (its window, from the last gain). Why: a plan's chance check weighs the whole blind
        stretch ahead, and on a route where that stretch is near the bound a few per cent of
        spread more make each replan turn away before the passage: with the library its first
        run wrote at 922feec (spreads at the pooled noise scale, switch cycles as entry
        motions), mismatch_ref seed 102's second run replanned for risk five times in front of
        World 1's passage and ended "no progress" at 70 cm; handed over, it steered through in
        329 s without a contact (a choice made every cycle needs only that cycle's spread)."""
        if self.steering or self.plans_stalled or self.steer_mode != "auto":
            super()._no_progress(t)     # raises
        self.plans_stalled = True
        s = self.s
        self.log.write("plans_stalled", t, cycles=s.cycles_without_progress,
                       best_ctg_cm=round(s.best_ctg_cm, 2))
        self.progress.say(f"t={t:.1f}s no progress by plans in {s.cycles_without_progress} cycles:"
                          f" steering to the goal")

    # A steering command runs its gait this long unless the next choice differs (it is sent
    # again when fewer than two of its cycles are left, so it never ends on its own).
    STEER_SEND_CYCLES = 10

    def _steer_ahead(self, t_s: float) -> None:
        """The steering choice for the cycle after the running one, from the pose predicted at
        its end; sent only when it differs from what the firmware would run then.

        At a cycle's end a command sent at the one before has just begun in the firmware (its
        first event has not reached the loop yet): its first cycle is the running one, and a
        new choice replaces the rest of it after that cycle. So a choice is bound to one cycle,
        not two, and its risk is that of one cycle's spread more."""
        s = self.s
        if s.est is None or not s.est.ok:
            return
        if self.pending:
            begun = self.plans_by_id[self.pending[-1]]["plan"]
            running = begun.steps[0].gait
            following = begun.steps[begun.poses[1].step].gait if len(begun.poses) > 1 else None
        else:
            running = self._next_cycle()
            k = s.cycles_since_plan + 1          # the plan's cycle after the running one
            poses = s.plan.poses if s.plan is not None else []
            following = s.plan.steps[poses[k].step].gait if k + 1 < len(poses) else None
        if running is None:
            return
        planner = self._steer_planner()
        start, cov, state = self._predicted_start(planner, running)
        ch = self._choose_steer(planner, start, cov, state, t_s)
        if ch.gait == following:
            return
        self._send_steer(t_s, "steer", start, cov, mode="after_cycle", start_state=state,
                         predicted_from=list(s.est.pose), choice=ch)

    def _predicted_start(self, planner: Planner, running: str):
        """The pose (x, y, theta_deg), spread (cm, rad) and curl state at the end of the running
        cycle of gait ``running``: the measured pose (+) that cycle's motion."""
        s = self.s
        g = planner.library[running]
        meas = np.array([s.est.pose[0], s.est.pose[1], math.radians(s.est.pose[2])])
        # the running cycle was entered from the last state of the cycle before it (a switch's
        # first cycle moves otherwise: Gait.cycle_from)
        motion, q = g.cycle_from(self.prev_last_state)
        pred, cov = compose_cov(meas, self.planner.start_cov(), np.asarray(motion), to_rad_cov(q))
        return (float(pred[0]), float(pred[1]), math.degrees(float(pred[2]))), cov, g.states[-1]

    def _replan_ahead(self, t_s: float, reason: str) -> None:
        """Plan from the predicted pose at the end of the running cycle; switch there."""
        s = self.s
        if self.pending_id is not None or s.est is None or not s.est.ok:
            return
        nxt = self._next_cycle()
        if nxt is None:
            return            # the plan's last cycle runs: plan_ended replans from rest
        planner = self._current_planner()
        start, cov, state = self._predicted_start(planner, nxt)
        old_rest = None
        if reason in EVIDENCE:
            old_rest = self._old_rest(planner, start, cov, state)
        self._send(t_s, reason, start, cov, mode="after_cycle", predicted_from=list(s.est.pose),
                   planner=planner, start_state=state, old_rest=old_rest)

    def _window(self) -> int:
        """Cycles of a rest the risk trigger and the plan comparison look at: two spread horizons
        (beyond them the loop will have looked again)."""
        return 2 * self.planner.params["spread_horizon_cycles"]

    def _old_rest(self, planner: Planner, start, cov, start_state) -> dict:
        """What remains of the running plan after the running cycle, re-evaluated from the
        predicted pose at that cycle's end (``start``, spread ``cov``) with ``planner``'s gaits:
        its steps, predicted poses, spreads, collision probabilities and Prospect."""
        rest = self._rest_steps(self.s.cycles_since_plan + 1, math.inf)
        poses, covs, prob = planner.risk(start, rest, cov, start_state=start_state)
        end = poses[-1] if len(poses) else np.array([start[0], start[1], math.radians(start[2])])
        prospect = Prospect(risk=float(prob[:self._window()].max()) if len(prob) else 0.0,
                            time_s=self._rest_time_s(planner, rest, poses, end))
        return {"poses": poses, "covs": covs, "prob": prob, "prospect": prospect, "start": start,
                "cov": cov, "planner": planner}

    def _rest_time_s(self, planner: Planner, rest, poses, end) -> float:
        """The expected time (s) to the goal along a rest: its cycles' periods up to the first
        predicted inside the goal radius (as Plan.expected_time_s counts a new plan's), or all
        of them and what comes after its end (``_time_after_s``)."""
        periods = np.repeat([planner.library[gname].period_s for gname, _ in rest],
                            [n for _, n in rest])
        gx, gy = self.world.goal
        inside = np.flatnonzero(np.hypot(poses[:, 0] - gx, poses[:, 1] - gy)
                                <= self.world.goal_radius_cm) if len(poses) else []
        if len(inside):
            return float(periods[:inside[0] + 1].sum())
        return float(periods.sum()) + self._time_after_s(planner, end)

    def _time_after_s(self, planner: Planner, end) -> float:
        """The expected time (s) from a plan's predicted end (x, y, theta_rad) to the goal: 0
        inside the goal radius; else what the loop would do there: the plan ends, the limbs
        are released and it plans from rest (plan_ended), so the release's settling time plus
        the expected time of that plan (inf if there is none). Without it a rest that drifted
        off the goal was judged by a lower bound on what it still needs and kept, and then
        ended outside the goal and was replanned from rest anyway (world2 seed 104)."""
        x, y = float(end[0]), float(end[1])
        gx, gy = self.world.goal
        if math.hypot(x - gx, y - gy) <= self.world.goal_radius_cm:
            return 0.0
        try:
            after = self._plan_to_goal(planner, (x, y, math.degrees(float(end[2]))), None, 0)
        except PlanningError:
            return math.inf
        return self._settle_s() + after.expected_time_s

    def _keep(self, t_s: float, reason: str, old_rest: dict, new_prospect: Prospect, why: str) -> None:
        """Walk on with the running plan: from now on it is tracked against its re-evaluation
        from the predicted pose (``_old_rest``), not its first prediction, so the same
        Mahalanobis evidence does not ask the same question again next cycle. Its rest's risk
        stays judged against the plan's own bound: a rest kept because no plan was safer asks
        again at the next cycle, and is replaced as soon as a safer one exists. (Raising the
        bound to the kept rest's risk silenced the trigger: world2_long seed 110 walked 30
        cycles with the rest's risk at 0.6-0.999 and touched the box 3 times.)"""
        s = self.s
        entry = self.plans_by_id[s.plan_id]
        r = s.cycles_since_plan                     # the running cycle
        n = len(old_rest["prob"])
        st = old_rest["start"]
        entry["track_pose"][r] = st
        entry["track_cov"][r] = old_rest["cov"]
        if n:
            p = old_rest["poses"]
            entry["track_pose"][r + 1:r + 1 + n] = np.column_stack([p[:, 0], p[:, 1], np.degrees(p[:, 2])])
            entry["track_cov"][r + 1:r + 1 + n] = old_rest["covs"]
        entry["planner"] = old_rest["planner"]
        self.replans_declined += 1
        old = old_rest["prospect"]
        self.log.write("replan_declined", t_s, reason=reason, why=why, plan_no=s.plan_no,
                       old_risk=old.risk, old_time_s=old.time_s, new_risk=new_prospect.risk,
                       new_time_s=new_prospect.time_s)

    def _send(self, t_s, reason, start, cov, mode, predicted_from, planner=None,
              from_rest: bool = True, start_state: int | None = 0, old_rest: dict | None = None,
              plan=None, replan: bool = True, expected_time_s: float | None = None) -> None:
        """Plan from ``start`` (spread ``cov``), the robot in curl state ``start_state`` there
        (0 at rest; the running gait's last state after_cycle), and send it; with ``old_rest``
        (an evidence replan) only if it is better than that (plan_choice.choose)."""
        s = self.s
        planner = planner or self._current_planner()
        t0 = time.perf_counter()
        try:
            if plan is None:
                plan = self._plan_to_goal(planner, start, cov, start_state)
        except PlanningError as exc:
            if mode != "now":
                # Planning from the predicted pose failed (it may be closer to an obstacle than
                # the robot will be): plan from the measured pose and switch at once (mode now:
                # the limbs go straight to the new plan's state). Walking on with a plan found
                # unsafe is what drove the robot into the wall in world1 seed 100, exp2 truth.
                self.log.write("plan_fallback", t_s, error=str(exc), start=list(start))
                # mid-cycle: the limbs go to the new plan's first state from wherever they are
                self._send(t_s, reason, tuple(s.est.pose), self.planner.start_cov(), mode="now",
                           predicted_from=None, planner=planner, from_rest=False, start_state=None)
                return
            plan = self._plan_riskier(t_s, planner, start, cov, start_state)
            if plan is None and self.steer_mode != "never":
                # no plan at all from here: steer (cycle by cycle, the least risky gait first)
                self.log.write("steer_fallback", t_s, error=str(exc), start=list(start))
                self._set_steering(True, t_s, start)
                self._send_steer(t_s, reason, start, cov, mode=mode, start_state=start_state,
                                 predicted_from=predicted_from)
                return
            if plan is None:
                raise PlanningError(f"from the measured pose ({start[0]:.1f}, {start[1]:.1f}) cm, "
                                    f"{start[2]:.0f} deg ({reason}): {exc}") from None
        plan_s = time.perf_counter() - t0
        if not plan.steps:
            if mode == "now":
                raise LoopFailure(f"the planner returned an empty plan from ({start[0]:.1f},"
                                  f" {start[1]:.1f}) cm outside the goal radius")
            return            # the running cycle ends inside the goal radius
        choice = None
        if old_rest is not None:
            new = Prospect(risk=float(plan.collision_prob[:self._window()].max()),
                           time_s=plan.expected_time_s + self._time_after_s(
                               planner, np.array([plan.end[0], plan.end[1], math.radians(plan.end[2])])))
            longest = max(gt.period_s for gt in planner.library.gaits)
            take, why = choose(old_rest["prospect"], new, planner.params["epsilon"], longest)
            if not take:
                self._keep(t_s, reason, old_rest, new, why)
                return
            old = old_rest["prospect"]
            choice = {"why": why, "old_risk": old.risk, "old_time_s": old.time_s,
                      "new_risk": new.risk, "new_time_s": new.time_s}
        if s.plan is not None and replan:
            s.replans += 1
            s.replan_reasons[reason] = s.replan_reasons.get(reason, 0) + 1
            self.plans[-1]["abandoned_at_cycle"] = s.cycles_since_plan
            self.plans[-1]["end_reason"] = reason
        if hasattr(self.rig, "catch_up"):
            self.rig.catch_up()
        cap = self._queue_steps() or len(plan.steps)
        if mode != "now":
            cap -= 1          # the running step stays in the firmware's queue
        if len(plan.steps) > cap:
            # the rest is appended as steps complete (_top_up)
            self.log.write("plan_streamed", t_s, steps=len(plan.steps), sent=cap)
        steps = [(st.gait, st.cycles) for st in plan.steps]
        plan_id = self.rig.link.send_plan(steps[:cap], mode=mode)
        # Tracking compares with the plan's own spread, the one its chance check used: it grows
        # for spread_horizon_cycles and then holds, so a robot that keeps drifting is replanned
        # from where it is (with the spread grown over the whole plan, world1 seed 100 drifted
        # for 116 s without a replan and took 1.3x its predicted time).
        self.plans_by_id[plan_id] = {
            "plan": plan, "sent": min(cap, len(steps)), "planner": planner,
            "track_pose": np.array([[p.x_cm, p.y_cm, p.theta_deg] for p in plan.poses]).reshape(-1, 3),
            "track_cov": np.array(plan.covariances, dtype=float)}
        s.plan_no += 1
        entry = {"plan_no": s.plan_no, "plan_id": plan_id, "reason": reason, "t": t_s,
                 "start": list(plan.start), "steps": steps, "sent": min(cap, len(steps)),
                 "choice": choice, "length_cm": plan.length_cm,
                 "n_cycles": plan.n_cycles, "planning_s": plan_s, "fallback": False,
                 "margin_cm": None, "mode": mode, "predicted_from": predicted_from,
                 "start_state": plan.start_state,
                 "expected_time_s": plan.expected_time_s if expected_time_s is None else expected_time_s,
                 "path": plan.path_xy().tolist(),
                 "poses": [[p.step, p.cycle, p.x_cm, p.y_cm, p.theta_deg] for p in plan.poses],
                 "pose_cov": np.round(plan.covariances, 5).tolist(),
                 "collision_prob": np.round(plan.collision_prob, 6).tolist(),
                 "learned_library": planner.library is not self.library}
        self.plans.append(entry)
        self.log.write("plan", t_s, **entry)
        if mode == "now":
            self._activate(plan_id, t_s)
            self.cycle_start = {"pose": s.last_pose}
            # from rest the limbs are released (state 0); a switch mid-cycle is no clean start
            self.prev_last_state = 0 if from_rest else None
        else:
            self.pending.append(plan_id)
        label = f"replan #{s.replans} ({reason}, {mode})" if reason != "start" else "plan"
        self.progress.say(f"t={t_s:.1f}s {label}: {' '.join(f'{g}x{n}' for g, n in steps)} "
                          f"({plan.n_cycles} cycles, {plan.expected_time_s:.0f} s)")

    def _plan_to_goal(self, planner: Planner, start, cov, start_state):
        """The plan from ``start`` (spread ``cov``, curl state ``start_state``) to the goal."""
        return planner.plan(start=start, search=self.cfg.search, start_cov=cov, start_state=start_state)

    # Epsilon x these when no plan from the measured pose meets the bound (the robot is close
    # to an obstacle and any first cycle's spread reaches it): the least risky plan there is
    # beats ending the run there (world2 seed 102 and world2_long seed 103 ended so, 1.3-1.4
    # cm clear of the touch distance, at 905afc4); logged as plan_riskier.
    RISKIER = (5.0, 25.0)

    def _plan_riskier(self, t_s, planner, start, cov, start_state):
        eps0 = planner.params["epsilon"]
        for factor in self.RISKIER:
            eps = min(eps0 * factor, 0.45)
            try:
                plan = planner.with_epsilon(eps).plan(start=start, search=self.cfg.search, start_cov=cov,
                                                      start_state=start_state)
            except PlanningError:
                continue
            self.log.write("plan_riskier", t_s, epsilon=eps, start=list(start))
            self.progress.say(f"t={t_s:.1f}s no plan meets epsilon {eps0:g} from the measured pose:"
                              f" planned with {eps:g}")
            return plan
        return None

    def _activate(self, plan_id: int, t_s: float) -> None:
        s = self.s
        s.plan_id, s.plan, s.plan_t0 = plan_id, self.plans_by_id[plan_id]["plan"], t_s
        s.cycles_since_plan = 0
        s.step, s.gait = 0, s.plan.steps[0].gait
        # plans sent after this one stay pending; those before it will never run
        self.pending = self.pending[self.pending.index(plan_id) + 1:] if plan_id in self.pending else []
        for old in [k for k in self.plans_by_id if k != plan_id and k not in self.pending]:
            del self.plans_by_id[old]

    def _queue_steps(self) -> int:
        """The steps the firmware's queue holds (``Info.max_steps``; 0 unknown)."""
        return getattr(getattr(self.rig.link, "info", None), "max_steps", 0)

    def _top_up(self, done: int, t_s: float) -> None:
        """Append the running plan's next steps to the firmware's queue as far as they fit,
        ``done`` of its steps completed. Not while a replacement waits (the firmware appends
        only to the latest plan)."""
        if self.pending_id is not None:
            return
        track = self.plans_by_id[self.s.plan_id]
        plan, sent = track["plan"], track["sent"]
        cap = self._queue_steps() or len(plan.steps)
        free = cap - (sent - done)
        more = [(st.gait, st.cycles) for st in plan.steps[sent:sent + max(free, 0)]]
        if not more:
            return
        self.rig.link.send_plan(more, mode="append", plan_id=self.s.plan_id)
        track["sent"] = sent + len(more)
        self.log.write("plan_appended", t_s, plan_no=self.s.plan_no, steps=more, sent=track["sent"])

    def _next_cycle(self) -> str | None:
        """The gait of the plan's cycle after the last one completed (running now)."""
        s = self.s
        k = s.cycles_since_plan      # cycles of this plan done; poses[k] is the running one
        if s.plan is None or k >= len(s.plan.poses):
            return None
        return s.plan.steps[s.plan.poses[k].step].gait

    # ---- events ---------------------------------------------------------------------------
    def _on_event(self, ev, frame) -> None:
        t = self.rig.event_time_s(ev)
        if ev.kind != "STATE_ENTERED":
            self.log.write("event", t, kind=ev.kind, plan_id=ev.plan_id, step=ev.step_index,
                           cycle=ev.cycle_index, reason=ev.reason, current=ev.plan_id == self.s.plan_id)
        self._check_boot(ev)
        if ev.plan_id in self.pending:
            self._activate(ev.plan_id, t)     # the firmware switched at the cycle's end
        if ev.plan_id != self.s.plan_id or self.s.stopped_for_lost or self.s.reached:
            return
        s = self.s
        if ev.kind == "STATE_ENTERED":
            if ev.step_index < len(s.plan.steps):
                s.step, s.gait = ev.step_index, s.plan.steps[ev.step_index].gait
                self._on_transition_begun(s.gait, ev.state)
        elif ev.kind == "CYCLE_DONE":
            self._on_cycle(ev, frame, t)
        elif ev.kind == "STEP_DONE":
            self._top_up(ev.step_index + 1, t)
            last = ev.step_index + 1 >= len(s.plan.steps)
            self.log.write("gait_switch", t, step=ev.step_index, pos_err_cm=s.last_err_cm,
                           measured=s.last_pose, last_step=last)
            if not last and s.last_err_cm > self.cfg.replan_threshold_cm:
                self._replan_ahead(frame.t_s, "threshold")
        elif ev.kind == "PLAN_DONE":
            self.cycle_start = None
            self.prev_last_state = None
            self.entered = None
            self._new_plan(frame.t_s, "plan_ended", settle_from=t)
        elif ev.kind == "STOPPED" and ev.reason != "REPLACED":
            raise LoopFailure(f"the firmware stopped the plan itself (reason {ev.reason})")

    def _on_transition_begun(self, gait: str, state: int) -> None:
        """A transition of ``gait`` into ``state`` begins (STATE_ENTERED), so the one before it
        has ended: learn that one's motion, from the poses measured where it began and here,
        when it was a transition of its gait's own cycle (Gait.transitions; steering's value
        prices the touches inside a cycle by them)."""
        s = self.s
        pose = list(s.est.pose) if s.est is not None and s.est.ok else None
        states = self.library[gait].states
        j = states.index(state) if state in states else None
        before, self.entered = self.entered, None
        if j is None or pose is None:
            return
        if self.learn and before is not None and before[3]:
            a = np.array([before[2][0], before[2][1], math.radians(before[2][2])])
            tw = se2.between(a, np.array([pose[0], pose[1], math.radians(pose[2])]))
            self.estimator.update_transition(before[0], before[1], (tw[0], tw[1], math.degrees(tw[2])))
        # the first transition of a cycle is the gait's own when it leaves the gait's last state
        own = j > 0 or (before is not None and before[0] == gait and before[1] == len(states) - 1)
        self.entered = (gait, j, pose, own)

    def _on_cycle(self, ev, frame, t) -> None:
        s = self.s
        s.cycles += 1
        s.cycles_since_plan += 1
        k = s.cycles_since_plan - 1
        plan = s.plan
        track = self.plans_by_id[s.plan_id]
        pp = track["track_pose"][k] if k < len(plan.poses) else None
        gait = plan.steps[ev.step_index].gait if ev.step_index < len(plan.steps) else s.gait
        meas = s.est.pose if s.est.ok else None
        rec = {"cycle": s.cycles, "plan_no": s.plan_no, "step": ev.step_index,
               "step_cycle": ev.cycle_index, "gait": gait,
               "expected": [float(v) for v in pp] if pp is not None else None,
               "measured": meas, "truth": list(frame.truth) if frame.truth else None}
        trigger = None
        if pp is not None and meas is not None:
            e = np.array([meas[0] - pp[0], meas[1] - pp[1],
                          math.radians((meas[2] - pp[2] + 180.0) % 360.0 - 180.0)])
            s.last_err_cm = math.hypot(e[0], e[1])
            cov = track["track_cov"][k] + self.planner.start_cov()
            d2 = float(e @ np.linalg.solve(cov, e))
            rec.update(pos_err_cm=s.last_err_cm, heading_err_deg=math.degrees(e[2]),
                       mahalanobis_d2=d2, pred_cov=np.round(cov, 5).tolist())
            if d2 > self.mahalanobis_d2:
                trigger = "mahalanobis"
            # the rest of the plan from the measured pose: the running cycle and after
            # the next two spread horizons: beyond them the loop will have looked again
            rest = self._rest_steps(k + 1, self._window())
            if rest:
                planner = track["planner"]
                # from the end of the cycle just done: the next is entered from its gait's last state
                _, _, prob = planner.risk(meas, rest, start_state=planner.library[gait].states[-1])
                worst = float(prob.max())
                planned = plan.collision_prob[k + 1:k + 1 + len(prob)]
                bound = np.maximum(planner.params["epsilon"], planned)   # what the plan promised
                bound[IMMINENT_CYCLES:] *= RISK_FACTOR
                rec.update(collision_prob_rest=worst)
                if trigger is None and np.any(prob > bound * 1.0001):
                    trigger = "collision_risk"
        # learning: the twist of the cycle that just ended, from its two measured ends
        if self.learn and meas is not None and self.cycle_start and self.cycle_start.get("pose"):
            a = np.array([*self.cycle_start["pose"][:2], math.radians(self.cycle_start["pose"][2])])
            b = np.array([meas[0], meas[1], math.radians(meas[2])])
            tw = se2.between(a, b)
            twist = (tw[0], tw[1], math.degrees(tw[2]))
            if self._pure_cycle(gait):
                # consecutive learned cycles share a pose fix (a bad one corrupts both twists)
                ok = self.estimator.update(gait, twist, follows=self.learned_cycle == s.cycles - 1)
                self.learned_cycle = s.cycles
                rec["learned"] = {**self.estimator.snapshot(gait), "accepted": ok,
                                  "twist": [round(float(tw[0]), 4), round(float(tw[1]), 4),
                                            round(math.degrees(float(tw[2])), 3)]}
            elif self.prev_last_state is not None:
                # a switch's first cycle: its own estimate, for steering (gait_estimate.library)
                self.estimator.update_entry(gait, self.prev_last_state, twist)
        self.cycle_start = {"pose": meas}
        self.prev_last_state = self.library[gait].states[-1]
        self.log.write("cycle", t, **rec)
        self._check_progress(t)
        if meas is not None and (self.steering or not self.pending):
            if self._wants_steering(tuple(meas)):
                self._set_steering(True, t, meas)
                self._steer_ahead(frame.t_s)
                return
            if self.steering:
                if not self.pending:     # plan again once the last command has begun
                    self._set_steering(False, t, meas)
                    self._replan_ahead(frame.t_s, "steering_ended")
                return
        elif self.steering:
            return
        if trigger is None and self.cfg.replan_every and s.cycles_since_plan >= self.cfg.replan_every:
            trigger = "every_n_cycles"
        if trigger is not None:
            self._replan_ahead(frame.t_s, trigger)

    def _rest_steps(self, k: int, most: int):
        """[(gait, cycles)] of the plan from its k-th cycle (0-based) on, at most ``most`` cycles."""
        plan = self.s.plan
        if k >= len(plan.poses):
            return []
        first = plan.poses[k]
        out = [(plan.steps[first.step].gait, plan.steps[first.step].cycles - first.cycle + 1)]
        out += [(st.gait, st.cycles) for st in plan.steps[first.step + 1:]]
        cut, left = [], most
        for g, n in out:
            if left <= 0:
                break
            cut.append((g, min(n, left)))
            left -= n
        return cut

    def _pure_cycle(self, gait: str) -> bool:
        """Whether the completed cycle was its gait's own: its first transition came from the
        gait's own last state (a switch from a gait that ends elsewhere, or a start from rest
        in state 0, makes that transition another one, of another motion)."""
        return self.prev_last_state is not None and self.prev_last_state == self.library[gait].states[-1]

    def _check_frame(self, frame) -> bool:
        est, s = self.s.est, self.s
        if est.ok and s.lost_since is None and s.plan is not None:
            if self._at_goal(frame.t_s):
                return True
            gx, gy = self.world.goal
            self.progress.update(f"t={frame.t_s:6.1f}s  plan {s.plan_no} gait {s.gait:<3} "
                                 f"step {s.step + 1}/{len(s.plan.steps)}  cycle {s.cycles:4d}  "
                                 f"goal {math.hypot(est.pose[0] - gx, est.pose[1] - gy):5.1f} cm  "
                                 f"err {s.last_err_cm:4.1f} cm  replans {s.replans}")
            return False
        if est.ok:
            self.cycle_start = None       # lost in between: the next cycle has no clean start
            self.prev_last_state = None
        return super()._check_frame(frame)

    def _summary(self, t0: float, t1: float, wall_s: float) -> dict:
        out = super()._summary(t0, t1, wall_s)
        out["loop"] = "uncertainty"
        out["replans_declined"] = self.replans_declined
        out["steers"] = self.steers
        out["plans_stalled"] = self.plans_stalled
        out["learned"] = {n: self.estimator.snapshot(n) for n in self.estimator.post}
        out["noise_scale"] = round(self.estimator.noise_scale(), 3)
        out["transitions_learned"] = {f"{g}/{j}": p.n for (g, j), p in sorted(self.estimator.transition_post.items())}
        return out


def _gaits_moved(old, new, shift_sigma: float, spread_ratio: float) -> bool:
    """Whether a gait of ``new`` has its mean more than ``shift_sigma`` of its cycle's spread
    (Mahalanobis, under new's covariance) from ``old``'s, or its spread (the covariance's
    trace in cm and rad) more than ``spread_ratio`` times wider or narrower."""
    for a, b in zip(old.gaits, new.gaits):
        qa, qb = to_rad_cov(a.covariance), to_rad_cov(b.covariance)
        d = np.asarray(b.motion, float) - np.asarray(a.motion, float)
        if float(d @ np.linalg.pinv(qb) @ d) > shift_sigma ** 2:    # pinv: a gait without spread
            return True
        wa, wb = float(np.trace(qa)), float(np.trace(qb))
        if not wa / spread_ratio <= wb <= wa * spread_ratio:
            return True
    return False
