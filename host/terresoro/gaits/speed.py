"""The default gait synthesis: the fastest simple cycle per second, by exact SE(2) composition.

A cycle of n states lasts n * TRANSITION_MS. For a cycle written s0 -> ... -> s_{n-1} -> s0 (ending
at its lowest state, as the library stores it) the *exact* per-cycle motion is the SE(2)
composition of the per-edge mean motions, and the per-cycle covariance is propagated around the
cycle (``plan.gait_covariance.cycle_covariance``). With period T = n * tau:

    translation (sector centred on heading c):
        maximise  |(dx, dy)| / T                       the speed along the gait's own heading
        s.t.      heading of (dx, dy) within c +- 45 deg (T1..T4: four sectors, four directions)
                  |dtheta| / T <= max_drift_deg_s         unwanted turning, per second
                  tr Sigma_pp (per cycle)  <= max_spread  (cm^2; the spread of the gait)
    rotation:
        maximise  s * dtheta / T                        (s = +1 ccw, -1 cw), deg/s
        s.t.      |(dx, dy)| / T <= max_translation_cm_s  unwanted translation, per second
                  Sigma_thetatheta (per cycle) <= max_spread  (deg^2)

Both objectives are ratios (reward of the cycle over its length n). With n fixed a ratio is
linear, so they are solved by enumeration over the cycle length: for each n, a BILP on the edge
vector z (the simple-cycle rows and lazy subtour cuts of ``synthesis.py``, plus 1 z = n) solved
with HiGHS. The BILP sees a *linear* model of the cycle:

* rotation: net dtheta = Theta z and Sigma_thetatheta = sum of the edges' theta variances are
  exact (headings add in SE(2); the theta row of the propagation Jacobians is [0 0 1]), so the R
  objective and its spread bound are exact. Only the translation bound is not: the BILP uses the
  relaxed box |P_x z|, |P_y z| <= RELAX_TRANSLATION * v_max * tau * 1z.
* translation: the BILP maximises the summed body-frame motion along a grid heading h
  (u_h^T P z, the paper's small-rotation sum), for the headings c - 30, c, c + 30 deg (every
  direction of the sector is within 15 deg of one); the drift bound |Theta z| <= w tau 1z is
  exact; the heading sector (widened to +-SECTOR_RELAX_DEG) and the spread
  (sum tr Sigma_pp,e <= RELAX_SPREAD * bound) are relaxations of the exact ones.

Every cycle the BILP proposes is evaluated exactly (:func:`measure`) and then cut off with a
no-good row (it may use at most n-1 of its edges). For each length and grid heading the BILP is
asked, with the row r z >= thr n, for a cycle whose linear rate could still beat the best exact
speed found (thr = best * cos 15 deg / (1 + BAND) for T, thr = best for R whose objective is
exact) until it proves there is none; a length whose LP relaxation is below thr is skipped. The
answer is the exactly feasible cycle of greatest exact speed. A solve that hits HiGHS's per-solve
limit leaves its length unproven, and the result reports the gap to HiGHS's bound there.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.optimize import LinearConstraint, milp

from terresoro.plan.gait_covariance import cycle_covariance
from terresoro.primitives import N_EDGES, N_STATES, TRANSITION_MS, EdgeModel, cycle_edges

from .synthesis import KINDS, SynthesisError, _subtour_cut, canonical_cycle, incidence, split_cycles

TRANSITION_S = TRANSITION_MS / 1000.0

# Defaults of `terresoro gaits synthesize` (see docs/gait-synthesis.md for why these values).
MAX_DRIFT_DEG_S = 3.0          # translation gaits: |net rotation| per second of walking
MAX_TRANSLATION_CM_S = 0.5     # rotation gait: |net translation| per second of turning
SECTOR_HALF_DEG = 45.0         # T1..T4: heading within +-45 deg of 0, 90, 180, 270 deg (+ --direction)

# How the BILP's linear model is widened around the exact constraints, and the ranking band.
GRID_OFFSETS_DEG = (-30.0, 0.0, 30.0)
GRID_HALF_STEP_DEG = 15.0
SECTOR_RELAX_DEG = 60.0
RELAX_SPREAD = 1.25
RELAX_TRANSLATION = 2.0
BAND = 0.05
MAX_CANDIDATES = 400
SCOUT_PER_LENGTH = 2           # cycles measured per length and heading while no feasible one is known


@dataclass(frozen=True)
class SpeedObjective:
    """One gait to synthesize for speed per second, with its per-second and spread bounds.

    Units: heading and sector in deg (body frame at the cycle's first state, 0 = +x, ccw);
    max_drift_deg_s in deg/s; max_translation_cm_s in cm/s; max_spread in cm^2 (translation:
    trace of the per-cycle position covariance) or deg^2 (rotation: per-cycle heading variance);
    None = no spread bound.
    """
    kind: str
    heading_deg: float = 0.0
    sector_half_deg: float = SECTOR_HALF_DEG
    ccw: bool = True
    max_drift_deg_s: float = MAX_DRIFT_DEG_S
    max_translation_cm_s: float = MAX_TRANSLATION_CM_S
    max_spread: float | None = None
    min_length: int = 2
    max_length: int = N_STATES

    def __post_init__(self):
        if self.kind not in KINDS:
            raise SynthesisError(f"objective kind must be one of {KINDS}, got {self.kind!r}")
        for name in ("heading_deg", "sector_half_deg", "max_drift_deg_s", "max_translation_cm_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise SynthesisError(f"objective field '{name}' must be a finite number, got {v!r}")
        if not 0 < self.sector_half_deg <= 90:
            raise SynthesisError(f"objective field 'sector_half_deg' must be in (0, 90], got {self.sector_half_deg}")
        for name in ("max_drift_deg_s", "max_translation_cm_s"):
            if getattr(self, name) < 0:
                raise SynthesisError(f"objective field '{name}' must be >= 0, got {getattr(self, name)}")
        if self.max_spread is not None and not (math.isfinite(self.max_spread) and self.max_spread >= 0):
            raise SynthesisError(f"objective field 'max_spread' must be a number >= 0, got {self.max_spread!r}")
        if not 2 <= self.min_length <= self.max_length <= N_STATES:
            raise SynthesisError(f"objective needs 2 <= min_length <= max_length <= {N_STATES}; got "
                                 f"min_length={self.min_length}, max_length={self.max_length}")

    def describe(self) -> str:
        spread = "" if self.max_spread is None else (
            f", spread <= {self.max_spread:.4g} {'cm^2' if self.kind == 'translation' else 'deg^2'}")
        n = f", length {self.min_length}..{self.max_length}"
        if self.kind == "translation":
            return (f"fastest translation heading {self.heading_deg:g} +- {self.sector_half_deg:g} deg, "
                    f"|drift| <= {self.max_drift_deg_s:g} deg/s{spread}{n}")
        return (f"fastest rotation {'ccw' if self.ccw else 'cw'}, |translation| <= "
                f"{self.max_translation_cm_s:g} cm/s{spread}{n}")


@dataclass
class SpeedEvaluation:
    """A cycle measured exactly: SE(2) composition of the mean motions, propagated covariance."""
    states: list[int]
    length: int
    period_s: float
    exact_motion: list[float]      # (dx_cm, dy_cm, dtheta_rad), body frame at states[0]
    linear_motion: list[float]     # the plain sum the BILP sees
    covariance: list[list[float]]  # per cycle, over (dx_cm, dy_cm, dtheta_deg)
    speed: float                   # T: cm/s along its own heading; R: deg/s in the wanted sense
    heading_deg: float             # direction of (dx, dy)
    unwanted: float                # T: |dtheta| deg/s; R: |(dx, dy)| cm/s
    spread: float                  # T: tr Sigma_pp cm^2; R: Sigma_thetatheta deg^2
    feasible: bool
    violations: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return asdict(self)


def _angle_off(a_deg: float, b_deg: float) -> float:
    return (a_deg - b_deg + 180.0) % 360.0 - 180.0


def measure(model: EdgeModel, obj: SpeedObjective, states) -> SpeedEvaluation:
    """The exact per-second motion, spread and constraint check of one cycle, as written."""
    states = [int(s) for s in states]
    if len(states) < 2 or len(set(states)) != len(states):
        raise SynthesisError(f"gait {states} is not a simple cycle of >= 2 distinct states")
    motion, cov = cycle_covariance(states, model)
    n = len(states)
    period = n * TRANSITION_S
    dx, dy, dth = (float(v) for v in motion)
    heading = math.degrees(math.atan2(dy, dx))
    violations = []
    if obj.kind == "translation":
        speed = math.hypot(dx, dy) / period
        unwanted = abs(math.degrees(dth)) / period
        spread = float(cov[0, 0] + cov[1, 1])
        off = _angle_off(heading, obj.heading_deg)
        if abs(off) > obj.sector_half_deg + 1e-9:
            violations.append(f"heading {heading:+.1f} deg is {off:+.1f} deg off {obj.heading_deg:g}")
        if unwanted > obj.max_drift_deg_s + 1e-9:
            violations.append(f"drift {unwanted:.2f} deg/s > {obj.max_drift_deg_s:g} deg/s")
    else:
        speed = (1.0 if obj.ccw else -1.0) * math.degrees(dth) / period
        unwanted = math.hypot(dx, dy) / period
        spread = float(cov[2, 2])
        if unwanted > obj.max_translation_cm_s + 1e-9:
            violations.append(f"translation {unwanted:.3f} cm/s > {obj.max_translation_cm_s:g} cm/s")
    if obj.max_spread is not None and spread > obj.max_spread * (1 + 1e-9):
        violations.append(f"spread {spread:.4g} > {obj.max_spread:.4g}")
    if not obj.min_length <= n <= obj.max_length:
        violations.append(f"length {n} outside {obj.min_length}..{obj.max_length}")
    return SpeedEvaluation(states, n, period, [dx, dy, dth], model.linear_sum(states).tolist(),
                           np.round(cov, 9).tolist(), speed, heading, unwanted, spread,
                           not violations, violations)


@dataclass
class SpeedResult:
    evaluation: SpeedEvaluation
    objective: SpeedObjective
    solves: int                 # MILP solves in all
    cuts: int                   # lazy subtour cuts
    no_goods: int               # cycles cut off (exactly infeasible, or measured and ranked)
    candidates: int             # cycles measured exactly
    unproven_lengths: list[int] # lengths where HiGHS hit its per-solve time limit
    gap: float                  # relative optimality gap (0: proven within the band, every length)
    band_exhausted: bool        # every cycle within the ranking band was measured
    mip_gap: float              # the largest relative MIP gap HiGHS reported on any solve (0 = all proven)
    solve_s: float

    @property
    def states(self) -> list[int]:
        return self.evaluation.states

    def to_json(self) -> dict:
        ev = self.evaluation
        return {"objective": asdict(self.objective), "method": "speed", "speed": ev.speed,
                "heading_deg": ev.heading_deg, "unwanted": ev.unwanted, "spread": ev.spread,
                "exact_motion": ev.exact_motion, "linear_motion": ev.linear_motion,
                "feasible": ev.feasible, "violations": ev.violations, "solves": self.solves,
                "lazy_cuts": self.cuts, "no_goods": self.no_goods, "candidates": self.candidates,
                "unproven_lengths": self.unproven_lengths, "gap": self.gap, "band_exhausted": self.band_exhausted,
                "mip_gap": self.mip_gap, "solve_s": round(self.solve_s, 4)}


class _Bilp:
    """The simple-cycle BILP with growing rows: lazy subtour cuts and no-good rows, shared by all solves."""

    def __init__(self, rows, lbs, ubs, obj: SpeedObjective, time_limit_s: float):
        B, self.B_in = incidence()
        self.base = [B, self.B_in, np.ones((1, N_EDGES))] + rows
        self.lb = [np.zeros(N_STATES), np.full(N_STATES, -np.inf), [obj.min_length]] + lbs
        self.ub = [np.zeros(N_STATES), np.ones(N_STATES), [obj.max_length]] + ubs
        self.cuts: list[np.ndarray] = []
        self.no_goods: list[np.ndarray] = []
        self.no_good_ub: list[float] = []
        self.solves = 0
        self.mip_gap = 0.0
        self.timeouts: list[tuple[int, float]] = []     # (length, dual bound) of solves that hit the time limit
        self.deadline = time.perf_counter() + time_limit_s
        self.node_limit: int | None = None     # branch-and-bound nodes per solve (a limit that does not depend on load)
        self.what = obj.describe()

    def exclude(self, states) -> None:
        row = np.zeros(N_EDGES)
        row[cycle_edges(states)] = 1.0
        self.no_goods.append(row)
        self.no_good_ub.append(len(states) - 1.0)

    def _rows(self, n: int, c: np.ndarray | None, floor: float | None):
        rows = self.base + ([np.array(self.cuts)] if self.cuts else []) + \
            ([np.array(self.no_goods)] if self.no_goods else [])
        lb = [np.asarray(x, float) for x in self.lb] + [np.full(len(self.cuts), -1.0),
                                                         np.full(len(self.no_goods), -np.inf)]
        ub = [np.asarray(x, float) for x in self.ub] + [np.full(len(self.cuts), np.inf),
                                                         np.asarray(self.no_good_ub, float)]
        lb[2], ub[2] = np.array([float(n)]), np.array([float(n)])      # the length row: exactly n
        if floor is not None:                                             # c z >= floor: only better cycles
            rows, lb, ub = rows + [c[None, :]], lb + [np.array([floor])], ub + [np.array([np.inf])]
        return LinearConstraint(np.vstack(rows), np.concatenate(lb), np.concatenate(ub))

    def lp_bound(self, c: np.ndarray, n: int) -> float | None:
        """max c z of the LP relaxation over length-n edge sets (None if even that is infeasible)."""
        res = milp(-c, integrality=np.zeros(N_EDGES), bounds=(0, 1), constraints=self._rows(n, c, None))
        return None if res.x is None else float(-res.fun)

    def best(self, c: np.ndarray, n: int, floor: float | None = None, time_limit_s: float = 10.0,
             upper: float = math.inf):
        """argmax c z over single simple cycles of n states not excluded, with c z >= floor.

        Returns (states, value); None if there is none; ("unproven", bound) if HiGHS hit the time
        limit before finding one (bound: its dual bound on c z, or ``upper`` -- e.g. the LP
        relaxation's -- if that is lower or HiGHS gave none).
        """
        while True:
            remaining = self.deadline - time.perf_counter()
            if remaining <= 0:
                raise SynthesisError(f"{self.what}: not solved within the time limit ({self.solves} MILP solves)")
            options = {"time_limit": min(remaining, time_limit_s)}
            if self.node_limit is not None:
                options["node_limit"] = self.node_limit
            res = milp(-c, integrality=np.ones(N_EDGES), bounds=(0, 1), constraints=self._rows(n, c, floor),
                       options=options)
            self.solves += 1
            if res.status == 2:
                return None
            # time or node limit (scipy reports HiGHS's node limit as an unrecognised status 16):
            # keep what is known, report the gap
            if res.status == 1 or (res.status not in (0, 2) and "limit" in str(res.message).lower()):
                bound = getattr(res, "mip_dual_bound", None)
                bound = math.inf if bound is None or not math.isfinite(bound) else -float(bound)
                bound = min(bound, upper)
                self.timeouts.append((n, bound))
                if res.x is None:
                    return "unproven", bound
                self.mip_gap = max(self.mip_gap, float(getattr(res, "mip_gap", 0.0) or 0.0))
            elif res.x is None:
                raise SynthesisError(f"{self.what}: HiGHS stopped without a solution ({res.message})")
            cycles = split_cycles(np.round(res.x))
            if len(cycles) == 1:
                return canonical_cycle(cycles[0]), float(-res.fun)
            for i, cyc in enumerate(cycles):
                self.cuts.append(_subtour_cut(cyc, cycles[(i + 1) % len(cycles)], self.B_in))


def _unit(deg: float) -> np.ndarray:
    return np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])


def _linear_rows(model: EdgeModel, obj: SpeedObjective):
    """(rows, lbs, ubs) of the relaxed per-second and spread constraints on z."""
    tau = TRANSITION_S
    one = np.ones(N_EDGES)
    P, th = model.mean[:, :2], model.mean[:, 2]
    rows, lbs, ubs = [], [], []
    if obj.kind == "translation":
        w = math.radians(obj.max_drift_deg_s) * tau          # rad per transition
        rows += [th - w * one, -th - w * one]
        c, perp = _unit(obj.heading_deg), _unit(obj.heading_deg + 90.0)
        a = math.radians(min(SECTOR_RELAX_DEG, 89.0) if obj.sector_half_deg < 89.0 else 90.0)
        rows += [P @ (math.sin(a) * c + math.cos(a) * perp), P @ (math.sin(a) * c - math.cos(a) * perp)]
        lbs += [[-np.inf], [-np.inf], [0.0], [0.0]]
        ubs += [[0.0], [0.0], [np.inf], [np.inf]]
        if obj.max_spread is not None:
            rows.append(model.cov[:, 0, 0] + model.cov[:, 1, 1])
            lbs.append([-np.inf])
            ubs.append([RELAX_SPREAD * obj.max_spread])
    else:
        v = RELAX_TRANSLATION * obj.max_translation_cm_s * tau
        for axis in (0, 1):
            rows += [P[:, axis] - v * one, -P[:, axis] - v * one]
            lbs += [[-np.inf], [-np.inf]]
            ubs += [[0.0], [0.0]]
        if obj.max_spread is not None:
            rows.append(model.cov[:, 2, 2] * math.degrees(1.0) ** 2)    # exact: theta variances add
            lbs.append([-np.inf])
            ubs.append([obj.max_spread])
    return [r[None, :] for r in rows], lbs, ubs


def synthesize_fastest(model: EdgeModel, obj: SpeedObjective, time_limit_s: float = 600.0,
                       per_solve_s: float = 10.0, node_limit: int | None = None) -> SpeedResult:
    """The simple cycle of greatest exact speed per second meeting ``obj``'s exact constraints.

    Raises SynthesisError (one line naming the bound to loosen) if no cycle meets them.
    """
    t0 = time.perf_counter()
    rows = _linear_rows(model, obj)
    bilp = _Bilp(*rows, obj, time_limit_s)
    bilp.node_limit = node_limit
    measured: dict[tuple, SpeedEvaluation] = {}

    def measure_and_exclude(states):
        key = tuple(states)
        if key not in measured:
            measured[key] = measure(model, obj, states)
            bilp.exclude(states)        # the next answer is a cycle not measured yet
        return measured[key]

    def best_feasible():
        ok = [ev for ev in measured.values() if ev.feasible]
        return max(ok, key=lambda ev: ev.speed) if ok else None

    if obj.kind == "translation":
        headings = [obj.heading_deg + off for off in GRID_OFFSETS_DEG]
        rewards = [model.mean[:, :2] @ _unit(h) / TRANSITION_S for h in headings]   # cm/s per edge
        keep = math.cos(math.radians(GRID_HALF_STEP_DEG)) / (1.0 + BAND)
    else:
        rewards = [(1.0 if obj.ccw else -1.0) * np.degrees(model.mean[:, 2]) / TRANSITION_S]  # deg/s, exact
        keep = 1.0
    band_exhausted = True
    # Enumeration by cycle length: at length n the rate is r z / n, linear, so each length is one
    # BILP (no Dinkelbach needed). Short cycles first: they are quick and give a strong incumbent.
    # Pass 1 looks at a few cycles per length to find a feasible incumbent early; pass 2 is the
    # complete band search (cycles measured in pass 1 stay cut off).
    for scout in (SCOUT_PER_LENGTH, None):
        if scout is None:
            bilp.timeouts.clear()                 # pass 2 asks every length again
        for n in range(obj.min_length, obj.max_length + 1):
            for r in rewards:
                looked = 0
                while scout is None or looked < scout:
                    best = best_feasible()
                    if scout is not None and best is not None:
                        break                     # pass 1 is over once there is an incumbent
                    thr = best.speed * keep if best is not None else None
                    if len(measured) >= MAX_CANDIDATES:
                        band_exhausted = False
                        break
                    bound = bilp.lp_bound(r, n)
                    if bound is None or (thr is not None and bound < thr * n):
                        break                     # the LP relaxation proves no length-n cycle is in the band
                    got = bilp.best(r, n, None if thr is None else thr * n, per_solve_s, upper=bound)
                    if got is None or got[0] == "unproven":
                        break                     # the BILP proves none is left (or ran out of time: gap)
                    measure_and_exclude(got[0])
                    looked += 1
    best = best_feasible()
    if best is None and bilp.timeouts:
        raise SynthesisError(f"{obj.describe()}: HiGHS stopped at its per-solve limit before finding a feasible "
                             f"cycle (lengths {sorted({n for n, _ in bilp.timeouts})}); allow it more time")
    if best is None:
        hint = ("--max-drift, --max-spread-t or the length range" if obj.kind == "translation"
                else "--max-translation, --max-spread-r or the length range")
        raise SynthesisError(f"no simple cycle satisfies {obj.describe()} ({len(measured)} cycles measured, "
                             f"{bilp.solves} MILP solves): infeasible; loosen {hint}")
    # The gap: how much faster (linear model, widened by the band) a cycle of a length HiGHS did
    # not finish could still be, relative to the answer.
    unproven = [(n, ub / n) for n, ub in bilp.timeouts]
    band_exhausted = band_exhausted and not unproven
    gap = max([0.0] + [ub / keep / best.speed - 1.0 for _, ub in unproven]) if best.speed > 0 else 0.0
    return SpeedResult(best, obj, solves=bilp.solves, cuts=len(bilp.cuts), no_goods=len(bilp.no_goods),
                       candidates=len(measured), unproven_lengths=sorted({n for n, _ in unproven}), gap=gap,
                       band_exhausted=band_exhausted, mip_gap=bilp.mip_gap,
                       solve_s=time.perf_counter() - t0)

