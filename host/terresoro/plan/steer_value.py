"""Steering by value: the expected time to the goal over (x, y, heading), touches priced in.

steer.py's TimeToGo guesses the time to go from a pose by a 2-D cost-to-go and the time to turn
the best gait onto it. For the exp2 robot that guess leaves contacts: every gait turns it
counter-clockwise (3-7 deg a cycle, spread 6-13 deg) and moves it 0.2-1.1 cm a cycle in one of
three body directions, so where it can go next depends on its heading as much as on its place,
and a robot beside a wall facing the wrong way turns for dozens of cycles while its spread takes
it in. Even with a perfect model and measurement, choosing by the guess touched on 8 of 100
World 1 routes (bench/steer_routes.py --as-the-loop).

Here the question is answered on a grid: the robot is a Markov decision process on
cells of VALUE_CELL_CM and HEADING_BINS headings; each cycle of gait g costs its period and
moves the robot by a draw from the gait's Gaussian (the transition kernel, from KERNEL_SAMPLES
draws splatted trilinearly onto the grid, drawn in first so that the splat adds no variance
of its own); a state where the body touches is absorbing at
TOUCH_COST_S, the goal circle at 0. The value V = min_g (T_g + E V(next)) is found by modified
policy iteration with Gauss-Seidel sweeps (plan/value_sweep.py), warm-started from TimeToGo or
from the value of a previous library. Steering then chooses, from the predicted pose and its
spread, the gait of least T_g + E V(pose (+) cycle), the expectation over QUADRATURE draws.
From a pose where the body touches it chooses by the escape value instead: the time to leave
the touch, each pose in it costing a touch, and then V from where it left.
Where the library gives each gait's transitions (Gait.transitions), a cycle also costs the
chance that the body touches inside it, at one of its transitions' ends, at the touch's price
(WITHIN_DRAWS; V and the choice, not the escape value or W).
Solved ``ahead`` (benches only), it also solves W, the value of the loop's own timing: each
gait chosen a cycle ahead, before the running cycle ends, and chooses by it.
"""
from __future__ import annotations

import math
import time

import numpy as np

from terresoro import se2

from .spread import to_rad_cov
from .steer import COMMIT_CYCLES, Steer, TimeToGo
from .value_sweep import ahead_from_values, sweep, sweep_ahead, within_cycle_touch

VALUE_CELL_CM = 1.34         # [cm] two planner cells: a cycle moves the robot 0.2-1.1 cm
HEADING_BINS = 36            # 10 deg each: a cycle's heading spread is 6-13 deg
# A touch costs as much time as this: about four routes' time on World 1, so a policy pays up
# to 20 s of walking to lower a route's chance of a touch by one percent.
TOUCH_COST_S = 2000.0
# Once the body touches, the question is another: how to leave. In V every touching state is
# worth the one price, so steering in contact had nothing to choose by but the few draws that
# happened to land outside: mismatch_exp2 seed 102's first run pushed on World 1's left border
# for 27 s (15 contacts) running R, whose learned motion took it along the border, not off it.
# So touching states have a second value, ``escape``: every pose the robot is in while its body
# touches costs a touch, it walks on from there (as it does in the simulator and on a floor),
# and where it gets out it is worth V of that free state; steering from a touching pose
# chooses by it. Why not price the touches so in V itself, the robot walking on from every
# touch: V grew dearer beside every wall (387 -> 432 s expected from World 1's start, the exp2
# gaits), and mismatch_exp2's first runs walked slower (seed 100 849 s against 577 s) or hovered
# (seed 101 ended "no progress").
# The escape value is solved to this depth inside the touch distance [cm]; deeper states, and
# poses off the grid, are fixed at DEEP_TOUCHES touches. The deepest contact in the benches'
# runs was 4.7 cm (hub 7.0 cm from the border, seed 102 above); deeper states put the hub in or
# nearly in a wall, where no robot goes, and are 31 % of World 1's grid (the band 25 %): solving
# them as well would lengthen every solve for nothing.
TOUCH_BAND_CM = 6.0
# A pose deeper than the band is worth this many touches: more than any state of the band is
# (World 1, the exp2 gaits: at most 89, at its worst depth and heading; within a cm of the
# touch distance at the best heading, 1.6 on the median), so the band's policies lead outwards.
DEEP_TOUCHES = 100.0
KERNEL_SAMPLES = 4000        # draws per gait and heading that make its transition kernel
KERNEL_MIN_WEIGHT = 1e-4     # kernel entries lighter than this are dropped (and the rest renormalised)
KERNEL_SEED = 0              # the draws are fixed: one library gives one value
SHRINK_BISECTIONS = 20       # the splat's compensation to 1e-6 of the spread (_consistent)
EVAL_SWEEPS = 12             # policy-evaluation sweeps after each improvement sweep
CONVERGED_S = 0.05           # [s] solved when an improvement sweep changes no value by more
MAX_IMPROVEMENTS = 400       # a bound on the solve (World 1 from TimeToGo: 27)
QUADRATURE = 128             # draws of the start's spread and the cycle for a choice's expectation
QUADRATURE_SEED = 12345
# A cycle's own transitions (Gait.transitions, where the library has them) may take the body
# closer to a wall than either end of the cycle: the exp2 robot's T3 is 1.42 and 1.47 cm from
# its start after its first two transitions and 0.85 cm at its end. Judged as the simulator
# judges (each transition a draw of the exp2 primitives' edge, the footprint of the state
# entered on the world's mask, perfect measurement, choices as the loop makes them), V without
# them touched on 34 of 1200 World 1 routes (2.8 %), in 417 s a route, and with them on 23
# (1.9 %), in 441 s; a touch priced at 4000 s instead bought less (9 of 400, 433 s;
# bench/steer_routes.py --robot primitives). So each (state, gait) carries the chance that
# the hub is within the touch distance at the end of one of the cycle's transitions before its
# last, over WITHIN_DRAWS draws of them; the backup prices it as a touch. One gait without
# transitions: no gait's are used.
WITHIN_DRAWS = 64
WITHIN_SEED = 1


NO_WITHIN = np.zeros(1)      # the sweep's ``within`` when no touch inside a cycle is priced


def transition_kernels(library, cell_cm: float = VALUE_CELL_CM, headings: int = HEADING_BINS):
    """Per gait and heading bin k, the cycle's transition on the grid as (offsets (n, 3) in
    cells x, y and heading bins; weights (n,) summing to 1): KERNEL_SAMPLES draws of the gait's
    Gaussian (cm, rad) from heading k, each spread over the 8 grid points round it, the draws
    first drawn in towards their mean by the variance that spreading adds (``_consistent``)."""
    rng = np.random.default_rng(KERNEL_SEED)
    dth = 2 * math.pi / headings
    out = []
    for g in library.gaits:
        draws = rng.multivariate_normal(np.asarray(g.motion, float), to_rad_cov(g.covariance),
                                        size=KERNEL_SAMPLES)
        per = []
        for k in range(headings):
            c, s = math.cos(k * dth), math.sin(k * dth)
            pos = _consistent(np.column_stack([(c * draws[:, 0] - s * draws[:, 1]) / cell_cm,
                                               (s * draws[:, 0] + c * draws[:, 1]) / cell_cm,
                                               draws[:, 2] / dth]))
            low = np.floor(pos)
            frac = pos - low
            keys, wts = [], []
            for corner in np.ndindex(2, 2, 2):
                corner = np.asarray(corner)
                keys.append(low + corner)
                wts.append(np.prod(np.where(corner, frac, 1.0 - frac), axis=1))
            keys = np.concatenate(keys).astype(np.int64)
            lo = keys.min(axis=0)
            span = keys.max(axis=0) - lo + 1
            code = ((keys[:, 0] - lo[0]) * span[1] + keys[:, 1] - lo[1]) * span[2] + keys[:, 2] - lo[2]
            w = np.bincount(code, np.concatenate(wts), minlength=int(np.prod(span))) / KERNEL_SAMPLES
            keep = np.flatnonzero(w > KERNEL_MIN_WEIGHT)
            uniq = np.column_stack(np.unravel_index(keep, tuple(span))) + lo
            w = w[keep]
            per.append((uniq, w / w.sum()))
        out.append(per)
    return out


def _iterate(step) -> int:
    """Modified policy iteration by ``step(order, improve)``, one sweep in the ``order``-th of
    the four sweep orders returning its largest change: an improvement sweep, then
    EVAL_SWEEPS sweeps of its policy, each in the next order, until an improvement changes no
    value by more than CONVERGED_S. Returns the improvement sweeps made."""
    for it in range(MAX_IMPROVEMENTS):
        delta = step(it % 4, True)
        for e in range(EVAL_SWEEPS):
            step((it + e + 1) % 4, False)
        if delta < CONVERGED_S:
            return it + 1
    return MAX_IMPROVEMENTS


def _consistent(pos: np.ndarray) -> np.ndarray:
    """Draws (n, 3) in grid units, each axis's spread about the mean shrunk by the factor s that
    gives the kernel the draws' own variance after the trilinear splat. Splatting a point
    whose fractional part along an axis is f onto the two grid points either side keeps its
    mean and adds f (1 - f), so the kernel's variance is s^2 var + mean(f (1 - f)) exactly
    (total variance; the splat is separable by axis); s is found by bisection. The chain's
    step is then locally consistent with the gait (Kushner and Dupuis, Numerical Methods for
    Stochastic Control Problems in Continuous Time, ch. 4). Why: unshrunk, the kernels of the
    exp2 robot's gaits had 1.2-5 times their gaits' variance (about 1/6 cell^2 added per
    axis), so the value believed the robot noisier than it is, the more so the better its
    gaits were learned (mismatch_exp2 seeds 101 and 112 hovered before the passage over World
    1's wall in their second runs). Where even s = 0 leaves more than the draws' variance (a
    gait narrower than about sd 0.55 cm or 4 deg a cycle along that axis) s is 0: the kernel
    keeps the splat's spread of the mean."""
    mean, var = pos.mean(axis=0), pos.var(axis=0)
    dev = pos - mean

    def kernel_var(shrink):
        p = mean + dev * shrink
        f = p - np.floor(p)
        return shrink ** 2 * var + (f * (1.0 - f)).mean(axis=0)

    lo, hi = np.zeros(3), np.ones(3)
    for _ in range(SHRINK_BISECTIONS):
        mid = 0.5 * (lo + hi)
        over = kernel_var(mid) > var
        hi, lo = np.where(over, mid, hi), np.where(over, lo, mid)
    return mean + dev * lo


class SteeringValue:
    """The value (s) of every (x, y, heading) for the planner's gaits, world and goal, and the
    steering choice it gives. ``warm``: a value of the same world and goal to start from (the
    previous library's); otherwise TimeToGo. ``touch_cost_s``: the price of a touch (benches
    measure others). ``values`` and ``escape``: the padded (y, x, heading) grids of V and of
    the escape value. ``ahead``: solve W too (``ahead``, the padded (y, x, heading, gait)
    grid; None otherwise), the value of a loop that chooses each gait one cycle ahead, and
    choose by it (bench/steer_routes.py's ``value-ahead``; the loop does not, yet: a solve
    takes 3-4 times as long). ``within``: price the touches inside a cycle where the library
    gives the gaits' transitions (WITHIN_DRAWS); False: only at the cycles' ends."""

    def __init__(self, planner, warm: "SteeringValue | None" = None,
                 touch_cost_s: float = TOUCH_COST_S, ahead: bool = False, within: bool = True):
        t0 = time.perf_counter()
        self.planner, self.library = planner, planner.library
        self.touch_cost_s = touch_cost_s
        self.deep_cost_s = DEEP_TOUCHES * touch_cost_s
        self.h, self.headings = VALUE_CELL_CM, HEADING_BINS
        self.dth = 2 * math.pi / self.headings
        cm, world = planner.costmap, planner.world
        rows, cols = cm.shape
        self.ny = int(math.ceil(rows * cm.cell_cm / self.h))
        self.nx = int(math.ceil(cols * cm.cell_cm / self.h))
        self.origin = cm.origin_cm
        kernels = transition_kernels(self.library, self.h, self.headings)
        self.pad = 1 + max(int(np.abs(off[:, :2]).max()) for per in kernels for off, _ in per)
        xs, ys = self._centres()
        d, _ = cm.distance_at(xs.ravel(), ys.ravel())
        d = d.reshape(xs.shape)
        touch = d < planner.touch_cm
        goal = np.hypot(xs - world.goal[0], ys - world.goal[1]) <= world.goal_radius_cm
        gy, gx = self._index(*world.goal)
        goal[int(gy), int(gx)] = True              # the goal's own cell, whatever the radius
        self.touch = touch & ~goal
        self.deep = self.touch & (d < planner.touch_cm - TOUCH_BAND_CM)
        self.period_s = np.array([g.period_s for g in self.library.gaits])
        packed = self._packed(kernels)
        self.values = self._start_values(warm, goal, xs, ys)
        free = ~(self.touch | goal)
        self.within = self._within_cycle() if within else NO_WITHIN
        self.improvements = self._solve(packed, self.values, free, 0.0, self.within)
        self.escape = self._start_escape(warm)
        self.escape_improvements = self._solve(packed, self.escape, self.touch & ~self.deep,
                                               touch_cost_s, NO_WITHIN)
        self.ahead, self.ahead_improvements = (self._solve_ahead(packed, warm, goal) if ahead
                                               else (None, 0))
        self.solve_s = time.perf_counter() - t0
        zr = np.random.default_rng(QUADRATURE_SEED)
        self._z = (zr.standard_normal((QUADRATURE, 3)), zr.standard_normal((QUADRATURE, 3)))

    # ---- the grid ------------------------------------------------------------------------
    def _centres(self):
        xs = self.origin[0] + (np.arange(self.nx) + 0.5) * self.h
        ys = self.origin[1] + (np.arange(self.ny) + 0.5) * self.h
        return np.meshgrid(xs, ys)

    def _index(self, x, y):
        """Fractional grid coordinates (iy, ix) of points: cell centres at integers."""
        return ((np.asarray(y, float) - self.origin[1]) / self.h - 0.5,
                (np.asarray(x, float) - self.origin[0]) / self.h - 0.5)

    def _padded(self):
        """(rows, cols) of the padded grid: ``pad`` cells round it, valued as touching."""
        return self.ny + 2 * self.pad, self.nx + 2 * self.pad

    def _start_values(self, warm, goal, xs, ys):
        rows, cols = self._padded()
        p = self.pad
        v = np.full((rows, cols, self.headings), self.touch_cost_s)
        if warm is not None and warm.values.shape == v.shape and warm.origin == self.origin:
            inner = warm.values[p:p + self.ny, p:p + self.nx].copy()
        else:
            th = np.arange(self.headings) * self.dth
            poses = np.column_stack([np.repeat(xs.ravel(), self.headings),
                                     np.repeat(ys.ravel(), self.headings),
                                     np.tile(th, xs.size)])
            with np.errstate(invalid="ignore"):
                guess = TimeToGo(self.planner)(poses).reshape(self.ny, self.nx, self.headings)
            inner = np.where(np.isfinite(guess), np.minimum(guess, self.touch_cost_s),
                             self.touch_cost_s)
        inner[self.touch] = self.touch_cost_s
        inner[goal] = 0.0
        v[p:p + self.ny, p:p + self.nx] = inner
        return v

    def _start_escape(self, warm):
        """The escape value's start: V's free states and goal, which it leaves to (fixed); the
        band's touching states from ``warm``'s escape or at two touches; deeper ones and the
        padding at DEEP_TOUCHES."""
        p = self.pad
        e = np.full(self.values.shape, self.deep_cost_s)
        inner = self.values[p:p + self.ny, p:p + self.nx].copy()
        band = self.touch & ~self.deep
        if warm is not None and warm.escape.shape == e.shape and warm.origin == self.origin:
            inner[band] = warm.escape[p:p + self.ny, p:p + self.nx][band]
        else:
            inner[band] = 2.0 * self.touch_cost_s
        inner[self.deep] = self.deep_cost_s
        e[p:p + self.ny, p:p + self.nx] = inner
        return e

    # ---- the solve -----------------------------------------------------------------------
    def _packed(self, kernels):
        """The kernels as the sweep reads them: (offsets in the flat padded grid, weights,
        entries) per gait and heading bin."""
        rows, cols = self._padded()
        nth = self.headings
        n = max(len(w) for per in kernels for _, w in per)
        offsets = np.zeros((len(kernels), nth, n), np.int64)
        weights = np.zeros((len(kernels), nth, n))
        counts = np.zeros((len(kernels), nth), np.int64)
        for g, per in enumerate(kernels):
            for k, (off, w) in enumerate(per):
                counts[g, k] = len(w)
                offsets[g, k, :len(w)] = (off[:, 1] * cols + off[:, 0]) * nth + (k + off[:, 2]) % nth - k
                weights[g, k, :len(w)] = w
        return offsets, weights, counts

    def _solve(self, packed, values, solved, cost_s: float, within) -> int:
        """Modified policy iteration (``_iterate``) of ``values`` (a padded grid, in place) over
        the states of the ``solved`` cells (a mask of the grid), each costing ``cost_s``
        besides its cycle's period and ``within`` its touches inside the cycle (NO_WITHIN:
        none). Returns the improvement sweeps made."""
        offsets, weights, counts = packed
        orders = self._orders(self._padded_mask(solved))
        flat = values.reshape(-1)
        policy = np.zeros(flat.size, np.int64)
        return _iterate(lambda order, improve: sweep(
            flat, orders[order], self.headings, self.period_s, cost_s, offsets, weights, counts,
            policy, improve, within, self.touch_cost_s))

    def _within_cycle(self):
        """Per state of the grid and gait, flat (padded y, x, heading, gait; 0 in the padding),
        the chance of a touch inside the gait's cycle (WITHIN_DRAWS); NO_WITHIN when a gait has
        no transitions. Touching cells too: a choice reads it between cell centres. The cycle is the gait's own: a switch's first transition is another
        edge, priced here as the gait's own first."""
        gaits = self.library.gaits
        if not all(g.transitions for g in gaits):
            return NO_WITHIN
        rows, cols = self._padded()
        rng = np.random.default_rng(WITHIN_SEED)
        m = max(len(g.transitions) for g in gaits) - 1
        offsets = np.zeros((len(gaits), self.headings, WITHIN_DRAWS * m), np.int64)
        for gi, g in enumerate(gaits):
            ends = np.zeros((WITHIN_DRAWS, m, 3))
            pose = np.zeros((WITHIN_DRAWS, 3))
            for i in range(m):
                if i < len(g.transitions) - 1:          # a shorter cycle repeats its last end
                    t = g.transitions[i]
                    pose = se2.compose(pose, rng.multivariate_normal(
                        np.asarray(t.motion, float), to_rad_cov(t.covariance), size=WITHIN_DRAWS))
                ends[:, i] = pose
            for k in range(self.headings):
                c, s = math.cos(k * self.dth), math.sin(k * self.dth)
                dx = np.rint((c * ends[..., 0] - s * ends[..., 1]) / self.h).astype(np.int64)
                dy = np.rint((s * ends[..., 0] + c * ends[..., 1]) / self.h).astype(np.int64)
                offsets[gi, k] = (dy * cols + dx).reshape(-1)
        touch = ~self._padded_mask(~self.touch)                  # the padding touches
        out = np.zeros(rows * cols * self.headings * len(gaits))
        every = np.flatnonzero(self._padded_mask(np.ones_like(self.touch)))     # flat (y, x)
        within_cycle_touch(touch.reshape(-1), every, self.headings, offsets, WITHIN_DRAWS, out)
        return out

    def _solve_ahead(self, packed, warm, goal):
        """W, the value chosen one cycle ahead (``ahead``): from ``warm``'s, or from V; the
        touching, goal and padding states at V's (the touch's price, 0), whatever the gait.
        Modified policy iteration (``_iterate``). Returns (W, improvement sweeps)."""
        offsets, weights, counts = packed
        ahead = np.repeat(self.values[..., None], len(self.period_s), axis=-1)
        mask = self._padded_mask(~(self.touch | goal))
        orders = self._orders(mask)
        flat = ahead.reshape(-1)
        if (warm is not None and warm.ahead is not None and warm.ahead.shape == ahead.shape
                and warm.origin == self.origin):
            ahead[mask] = warm.ahead[mask]
        else:
            ahead_from_values(flat, self.values.reshape(-1), orders[0], self.headings,
                              self.period_s, offsets, weights, counts)
        policy = np.zeros(flat.size, np.int64)
        improvements = _iterate(lambda order, improve: sweep_ahead(
            flat, orders[order], self.headings, self.period_s, offsets, weights, counts, policy,
            improve))
        return ahead, improvements

    def _padded_mask(self, cells):
        """``cells`` (a mask of the grid) as a mask of the padded grid."""
        p = self.pad
        mask = np.zeros(self._padded(), bool)
        mask[p:p + self.ny, p:p + self.nx] = cells
        return mask

    def _orders(self, mask):
        """The flat (y, x) indices of ``mask``'s cells (padded grid) in the four sweep orders
        (x and y up or down)."""
        iy, ix = np.nonzero(mask)
        cols = mask.shape[1]
        orders = []
        for sx in (1, -1):
            for sy in (1, -1):
                o = np.lexsort((sx * ix, sy * iy))
                orders.append(np.ascontiguousarray(iy[o] * cols + ix[o]))
        return orders

    # ---- what steering asks --------------------------------------------------------------
    def __call__(self, poses, escape: bool = False) -> np.ndarray:
        """The value (s) at poses (N, 3) x_cm, y_cm, theta_rad: trilinear in the grid; a
        pose off the grid counts as touching. ``escape``: the escape value (a pose off the
        grid is a deep touch)."""
        grid, off_grid = (self.escape, self.deep_cost_s) if escape else (self.values, self.touch_cost_s)
        return self._interpolated(grid, poses, off_grid)

    def ahead_at(self, poses, gait: int) -> np.ndarray:
        """W (s) at poses (N, 3) x_cm, y_cm, theta_rad with the ``gait``-th gait's cycle begun
        there: trilinear in the grid; a pose off the grid counts as touching."""
        return self._interpolated(self.ahead[..., gait], poses, self.touch_cost_s)

    def _interpolated(self, grid, poses, off_grid: float) -> np.ndarray:
        """``grid`` (padded y, x, heading) at poses (N, 3), trilinear; ``off_grid`` outside."""
        poses = np.asarray(poses, float).reshape(-1, 3)
        fy, fx = self._index(poses[:, 0], poses[:, 1])
        fy, fx = fy + self.pad, fx + self.pad
        ft = (poses[:, 2] % (2 * math.pi)) / self.dth
        rows, cols = self._padded()
        out = np.zeros(len(poses))
        for dy, dx, dt in np.ndindex(2, 2, 2):
            iy, ix, it = np.floor(fy) + dy, np.floor(fx) + dx, np.floor(ft) + dt
            w = ((1 - abs(fy - iy)) * (1 - abs(fx - ix)) * (1 - abs(ft - it)))
            inside = (iy >= 0) & (iy < rows) & (ix >= 0) & (ix < cols)
            v = np.full(len(poses), off_grid)
            v[inside] = grid[iy[inside].astype(int), ix[inside].astype(int),
                             it[inside].astype(int) % self.headings]
            out += w * v
        return out

    def choose(self, start, start_cov, start_state: int | None, planner=None) -> Steer:
        """The gait to run from ``start`` (x_cm, y_cm, theta_deg; spread ``start_cov`` in cm and
        rad; curl state ``start_state``): the least period + expected value after its cycle
        (its first cycle's motion from that state); by the escape value where the body at
        ``start`` touches. ``planner``: that cycle by this planner's gaits (the loop's latest
        estimates) instead of those the value was solved for, which then only prices what
        follows. Solved ``ahead``, from a pose that does not touch: the least W over the
        start's spread (``ahead_at``; the cycle by the gaits solved for). ``risk`` is the
        planner's chance check of that cycle, for the record; the choice has priced touches in
        already."""
        planner = planner or self.planner
        touching = self.planner.clearance_cm(start[0], start[1]) < self.planner.touch_cm
        pose0 = np.array([start[0], start[1], math.radians(start[2])])
        lz = np.linalg.cholesky(np.asarray(start_cov, float) + 1e-12 * np.eye(3))
        starts = pose0[None, :] + self._z[0] @ lz.T
        if self.ahead is None or touching:
            t, name = self._cycle_choice(starts, start_state, planner, touching)
        else:
            ahead = [float(self.ahead_at(starts, a).mean()) for a in range(len(self.period_s))]
            a = int(np.argmin(ahead))
            t, name = ahead[a], self.library.gaits[a].name
        risk = float(planner.risk(start, [(name, COMMIT_CYCLES)], start_cov, start_state)[2].max())
        return Steer(name, 1, t, risk, risk <= planner.params["epsilon"])

    def _cycle_choice(self, starts, start_state, planner, escape: bool):
        """(time, gait name) of least period + mean value (``escape``: escape value) after the
        gait's cycle from the draws ``starts``, by ``planner``'s gaits."""
        best = None
        names = self.library.names()
        for g in planner.library.gaits:
            motion, q = g.cycle_from(start_state)
            lq = np.linalg.cholesky(to_rad_cov(q) + 1e-12 * np.eye(3))
            ends = se2.compose(starts, np.asarray(motion, float)[None, :] + self._z[1] @ lq.T)
            after = self(ends, escape=escape)
            if not escape and self.within.shape[0] > 1:
                p = self._interpolated(self._within_grid(names.index(g.name)), starts, 1.0)
                after = p * self.touch_cost_s + (1.0 - p) * after
            t = g.period_s + float(after.mean())
            if best is None or t < best[0]:
                best = (t, g.name)
        return best

    def _within_grid(self, gait: int):
        """The chance of a touch inside the ``gait``-th gait's cycle, as a padded (y, x,
        heading) grid (a view of ``within``)."""
        return self.within.reshape(self._padded() + (self.headings, len(self.period_s)))[..., gait]
