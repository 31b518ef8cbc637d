"""Steering: the next gait chosen from where the robot is, one cycle at a time.

A plan of dozens of cycles is worth following when the robot goes where its gaits' means say.
The exp2 robot does not: each cycle moves it 0.2-1.1 cm with a spread of 0.4-1.1 cm per axis
and turns it +3.5 to +6.9 deg with a spread of 6-12 deg, so ten cycles on its heading is known
to +-20-40 deg and a plan's later steps point elsewhere. World 1's only route passes 6.1 cm
beyond the touch distance; a plan's blind stretch (its spread horizon) spreads that robot by
z sigma = 7.9 cm, and plans made with its own library hovered below the passage (0 of 6 seeds
reached, docs/closed-loop.md).

Steering asks a shorter question, again at every cycle's end: from the pose predicted at the
end of the running cycle, which gait next? For each gait, 1 to ``LOOK_CYCLES`` cycles of it
are scored by the time they take plus a time-to-go estimate from where they end (TimeToGo:
the cost-to-go at the speed of the best-aligned gait, plus the time to turn that gait onto the
cost-to-go's descent direction, which matters for a robot whose gaits all move one way in its
own frame); the gait with the least total whose next cycle keeps the chance bound is chosen,
the least risky when none does. The spread that matters is that of the running cycle and the
chosen one, because the loop chooses again after it (COMMIT_CYCLES). The cost-to-go descended
charges each cm by the chance that this spread takes the body into an obstacle there
(``risk_weighted_ctg``), and time spent turning at that pose's rate too. Whether to steer or
to follow plans: ``needs_steering``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from terresoro import se2

from .costmap import weighted_cost_to_go
from .planner import GoalUnreachable
from .spread import propagate, to_rad_cov, z_of

LOOK_CYCLES = 3      # cycles of one gait a candidate looks ahead (the loop decides again after one)
COMMIT_CYCLES = 1    # cycles a choice is bound to: the one after the running cycle (the loop
                     # chooses again at the running cycle's end, for the cycle after that)
PROBE_CM = 1.5       # radius of the ring on which the cost-to-go's descent direction is sought
PROBE_DIRECTIONS = 16
ALIGN_RAD = math.radians(45.0)   # a gait within this of the descent direction counts as aligned


@dataclass(frozen=True)
class Steer:
    """A steering choice: run ``gait``, whose best look ahead was ``cycles`` cycles, with an
    expected time to the goal of ``time_s`` after them, at collision probability ``risk`` over
    the cycles it is bound to."""
    gait: str
    cycles: int
    time_s: float
    risk: float
    feasible: bool        # risk within the planner's epsilon


class TimeToGo:
    """An estimate of the time (s) to the goal from a pose (x, y, theta), heading included:
    for the best gait, the time to turn it onto the descent direction of the risk-weighted
    cost-to-go (at the library's fastest turn that way; weighted by that field's cost per cm
    at the pose) plus that cost-to-go at its speed."""

    def __init__(self, planner):
        self.planner = planner
        self.ctg, self.weight = risk_weighted_ctg(planner)
        gaits = planner.library.gaits
        self.beta = np.array([math.atan2(g.dy_cm, g.dx_cm) for g in gaits])
        self.speed = np.array([math.hypot(g.dx_cm, g.dy_cm) / g.period_s for g in gaits])
        turn = np.array([g.motion[2] / g.period_s for g in gaits])        # rad/s
        self.ccw = max(float(turn.max()), 0.0)
        self.cw = max(float(-turn.min()), 0.0)
        ang = np.linspace(0.0, 2 * math.pi, PROBE_DIRECTIONS, endpoint=False)
        self.ring = PROBE_CM * np.column_stack([np.cos(ang), np.sin(ang)])

    def _value(self, x, y):
        return self.planner._ctg_at(self.ctg, x, y)

    def __call__(self, poses) -> np.ndarray:
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        pl = self.planner
        v = self._value(poses[:, 0], poses[:, 1])
        px = poses[:, 0, None] + self.ring[None, :, 0]
        py = poses[:, 1, None] + self.ring[None, :, 1]
        vr = self._value(px.ravel(), py.ravel()).reshape(px.shape)          # (N, D)
        alpha = np.arctan2(self.ring[:, 1], self.ring[:, 0])[np.argmin(vr, axis=1)]
        # each gait's misalignment, and the time to turn it within ALIGN_RAD of alpha
        d = (alpha[:, None] - poses[:, 2, None] - self.beta[None, :] + math.pi) % (2 * math.pi) - math.pi
        need_ccw = np.maximum(np.where(d >= 0, d, d + 2 * math.pi) - ALIGN_RAD, 0.0)
        need_cw = np.maximum(np.where(d <= 0, -d, 2 * math.pi - d) - ALIGN_RAD, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_ccw = np.where(need_ccw == 0, 0.0, need_ccw / self.ccw if self.ccw else np.inf)
            t_cw = np.where(need_cw == 0, 0.0, need_cw / self.cw if self.cw else np.inf)
            go = np.where(self.speed > 0, v[:, None] / self.speed[None, :], np.inf)
        # turning on the spot near a wall costs as moving there does: the time times the
        # field's cost per cm at the pose (a robot beside the border facing it turns for
        # dozens of cycles while its spread takes it in; mismatch_exp2 seed 106)
        here = pl._ctg_at(self.weight, poses[:, 0], poses[:, 1])
        t = (np.minimum(t_ccw, t_cw) * here[:, None] + go).min(axis=1)
        gx, gy = pl.world.goal
        t[np.hypot(poses[:, 0] - gx, poses[:, 1] - gy) <= pl.world.goal_radius_cm] = 0.0
        return np.where(np.isfinite(v), t, np.inf)


# The steering's cost-to-go charges each cm 1/epsilon times the chance that a sample of two
# cycles' spread at that clearance touches: at the chance bound (z_epsilon sigma) a cm costs
# twice, at one sigma 17 times, in the c-space 51-101 times (epsilon 0.01). A hard band
# instead (cells within z sigma blocked, the plain cost-to-go inside) left a robot in the band
# descending along the wall: the exp2 robot walked into World 1's wall (mismatch_exp2 seed 102,
# 2nd run, 16 contacts) where this field leads away from it.
FIELD_SIGMA_STEP_CM = 0.05      # the spread is rounded to this, so that fields are shared
FIELD_CACHE = 8


def field_sigma_cm(planner) -> float:
    """The position standard deviation (cm, largest axis) two cycles of the widest gait give a
    measured start: the running cycle and the one a choice is bound to."""
    q = max((to_rad_cov(g.covariance) for g in planner.library.gaits),
            key=lambda c: float(np.linalg.eigvalsh(c[:2, :2])[-1]))
    _, covs = propagate(np.zeros(3), planner.start_cov(), [np.zeros(3)] * 2, [q] * 2)
    sigma = math.sqrt(float(np.linalg.eigvalsh(covs[-1][:2, :2])[-1]))
    return max(FIELD_SIGMA_STEP_CM, round(sigma / FIELD_SIGMA_STEP_CM) * FIELD_SIGMA_STEP_CM)


def risk_weighted_ctg(planner):
    """(the cost-to-go steering descends (cm, [iy, ix]), the cost per cm it charges): each cm
    costs 1 + cost_weight C + Phi(-clearance / sigma) / epsilon (``field_sigma_cm``;
    clearance beyond the touch distance); finite in the c-space too. Cached per goal, spread
    and epsilon in the cost map."""
    sigma, eps = field_sigma_cm(planner), float(planner.params["epsilon"])
    goal = tuple(float(v) for v in planner.world.goal)
    cm = planner.costmap
    key = (goal, sigma, eps, planner.touch_cm)
    if key not in cm.fields:
        clearance = cm.distance_cm - planner.touch_cm
        extra = ndtr(-clearance / sigma) / eps
        try:
            cm.fields[key] = (weighted_cost_to_go(cm, goal, extra),
                              1.0 + cm.cost_weight * cm.cost + extra)
        except ValueError as exc:
            raise GoalUnreachable(f"world {planner.world.name}: {exc}") from None
        while len(cm.fields) > FIELD_CACHE:
            cm.fields.pop(next(iter(cm.fields)))
    return cm.fields[key]


def choose(planner, start, start_cov, start_state: int | None, look: int = LOOK_CYCLES) -> Steer:
    """The gait to run from ``start`` (x_cm, y_cm, theta_deg; spread ``start_cov`` in cm and
    rad; curl state ``start_state``) towards the planner's world goal: the least time spent
    plus time to go after 1 to ``look`` cycles of it, among those that keep the chance bound
    over the cycles a choice is bound to; the least risky when none does."""
    eps = planner.params["epsilon"]
    ttg = TimeToGo(planner)
    pose0 = np.array([start[0], start[1], math.radians(start[2])])
    best, least = None, None
    for g in planner.library.gaits:
        first = np.asarray(g.cycle_from(start_state)[0], float)
        poses = [se2.compose(pose0, first)]
        for _ in range(look - 1):
            poses.append(se2.compose(poses[-1], np.asarray(g.motion, float)))
        t = ttg(poses) + g.period_s * np.arange(1, look + 1)
        t = np.where(np.cumprod(np.isfinite(t)).astype(bool), t, np.inf)
        n = int(np.argmin(t))
        risk = float(planner.risk(start, [(g.name, COMMIT_CYCLES)], start_cov, start_state)[2].max())
        choice = Steer(g.name, n + 1, float(t[n]), risk, risk <= eps)
        if choice.feasible and (best is None or choice.time_s < best.time_s):
            best = choice
        if least is None or risk < least.risk:
            least = choice
    return best or least


def blind_spread_cm(planner, library=None) -> float:
    """The spread (cm) a plan's blind stretch reaches: the root mean square over the gaits of
    the largest position standard deviation after ``spread_horizon_cycles`` cycles of one gait
    from a measured start (the spread the chance check gives a plan; it holds after that).
    ``library``: these gaits instead of the planner's (no planner need be made for them)."""
    h = int(planner.params["spread_horizon_cycles"])
    var = []
    for g in (library or planner.library).gaits:
        q = to_rad_cov(g.covariance)
        _, covs = propagate(np.zeros(3), planner.start_cov(), [g.motion] * h, [q] * h)
        var.append(float(np.linalg.eigvalsh(covs[-1][:2, :2])[-1]))
    return math.sqrt(sum(var) / len(var))


# A robot that steers plans again only where the corridor leaves twice the clearance its blind
# spread needs: at the threshold itself the two took turns every few cycles, and on the exp2
# truth (world1 seed 100) the run ended in plan mode, hovering 4 cm from the goal.
RESUME_FACTOR = 2.0


def needs_steering(planner, pose, steering: bool = False, library=None) -> bool:
    """Whether to steer from ``pose`` (x, y, theta_deg) rather than follow plans: when the
    widest corridor from there to the goal leaves the body less than z_epsilon times the
    spread of a plan's blind stretch (``blind_spread_cm``); ``steering`` (steering now): less
    than RESUME_FACTOR times that. A plan then cannot keep its bound through the narrowest
    point over its spread horizon, while a choice looked at again every cycle needs only a
    cycle's spread. ``library``: as for ``blind_spread_cm``."""
    need = z_of(planner.params["epsilon"]) * blind_spread_cm(planner, library)
    if steering:
        need *= RESUME_FACTOR
    return need > planner.corridor_clearance_cm(pose[0], pose[1])
