"""The gait-lattice planner: the paper's greedy search and a complete (A*-like) search.

``Planner(world, library, **overrides)`` builds the cost map and the successor table once and
the cost-to-go once per goal; ``plan(start, search)`` then only searches, so a replan from a new
pose is cheap.
"""
from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field

import numpy as np

from terresoro import se2
from terresoro.gaitlib import GaitLibrary

from .costmap import CostMap, build_costmap, cost_to_go
from .lattice import Lattice, LatticeError, build_lattice, successors
from .world import World, WorldError, check_planner_params


class PlanningError(Exception):
    """No plan: the message says why (start or goal blocked, unreachable, greedy stuck...)."""


@dataclass(frozen=True)
class PlanStep:
    gait: str
    cycles: int


@dataclass(frozen=True)
class PlannedPose:
    """Predicted pose after one gait cycle: cycle ``cycle`` (1-based) of step ``step`` (0-based)."""
    step: int
    cycle: int
    x_cm: float
    y_cm: float
    theta_deg: float


@dataclass
class Plan:
    world: str
    start: tuple[float, float, float]        # x_cm, y_cm, theta_deg
    goal: tuple[float, float]
    goal_radius_cm: float
    library_name: str
    library_hash: int
    search: str
    objective: str
    steps: list[PlanStep]
    poses: list[PlannedPose]
    cost_to_go_at_start: float
    cost_to_go_at_end: float
    expansions: int
    expanded: np.ndarray = field(repr=False)   # (E, 3) expansion poses x_cm, y_cm, theta_rad
    explored: np.ndarray = field(repr=False)   # (M, 3) free successor ends x_cm, y_cm, T index
    timings_s: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)    # the planner parameters it was made with

    @property
    def n_cycles(self) -> int:
        return sum(s.cycles for s in self.steps)

    @property
    def end(self) -> tuple[float, float, float]:
        p = self.poses[-1] if self.poses else None
        return (p.x_cm, p.y_cm, p.theta_deg) if p else self.start

    def path_xy(self) -> np.ndarray:
        """(N+1, 2) start and every predicted cycle pose."""
        pts = [self.start[:2]] + [(p.x_cm, p.y_cm) for p in self.poses]
        return np.asarray(pts, dtype=float)

    @property
    def length_cm(self) -> float:
        return float(np.hypot(*np.diff(self.path_xy(), axis=0).T).sum())

    def duration_s(self, library: GaitLibrary) -> float:
        return sum(library[s.gait].period_s * s.cycles for s in self.steps)


class Planner:
    """Cost map, successor table and cost-to-go of one world and one gait library.

    ``overrides`` replace the world file's planner parameters (see PLANNER_DEFAULTS). The
    cost-to-go is computed per goal and kept for the last few goals.
    """

    CTG_CACHE = 4   # goals whose cost-to-go is kept

    def __init__(self, world: World, library: GaitLibrary, **overrides):
        where = f"{world.path or world.name}: planner overrides"
        try:
            self.params = check_planner_params({**world.planner, **overrides}, where)
        except WorldError as exc:
            raise PlanningError(str(exc)) from None
        self.world = world
        self.library = library
        t0 = time.perf_counter()
        self.costmap: CostMap = build_costmap(world, self.params)
        self.costmap_time_s = time.perf_counter() - t0
        try:
            self.lattice: Lattice = build_lattice(library, self.params["max_translation_cycles"],
                                                  sample_cm=0.5 * self.params["cell_cm"])
        except LatticeError as exc:
            raise PlanningError(str(exc)) from None
        self._ctg: dict[tuple[float, float], tuple[np.ndarray, float]] = {}
        try:
            self.cost_to_go(world.goal)
        except PlanningError:
            pass    # a blocked world goal is reported by plan(), which may be given another goal

    # -- maps ---------------------------------------------------------------------------------
    def cost_to_go(self, goal=None) -> np.ndarray:
        """The cost-to-go grid [iy, ix] for a goal (cached per goal)."""
        goal = tuple(float(v) for v in (goal if goal is not None else self.world.goal))
        if goal not in self._ctg:
            t0 = time.perf_counter()
            try:
                ctg = cost_to_go(self.costmap, goal)
            except ValueError as exc:
                raise PlanningError(f"world {self.world.name}: {exc}") from None
            self._ctg[goal] = (ctg, time.perf_counter() - t0)
            while len(self._ctg) > self.CTG_CACHE:            # forget the oldest goal
                self._ctg.pop(next(iter(self._ctg)))
        return self._ctg[goal][0]

    def cost_to_go_time_s(self, goal=None) -> float:
        goal = tuple(float(v) for v in (goal if goal is not None else self.world.goal))
        self.cost_to_go(goal)
        return self._ctg[goal][1]

    def _ctg_at(self, ctg: np.ndarray, x, y):
        iy, ix = self.costmap.cell_of(x, y)
        h, w = ctg.shape
        inside = (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w)
        out = np.full(np.shape(iy), np.inf)
        out[inside] = ctg[iy[inside], ix[inside]]
        return out

    # -- search -------------------------------------------------------------------------------
    def plan(self, start=None, search: str | None = None, goal=None,
             objective: str | None = None, goal_radius_cm: float | None = None) -> Plan:
        """Plan from start (x_cm, y_cm, theta_deg) to the goal; raises PlanningError."""
        start = tuple(float(v) for v in (start if start is not None else self.world.start))
        goal = tuple(float(v) for v in (goal if goal is not None else self.world.goal))
        search = search or self.params["search"]
        objective = objective or self.params["objective"]
        radius = float(goal_radius_cm if goal_radius_cm is not None else self.world.goal_radius_cm)
        if search not in ("greedy", "complete"):
            raise PlanningError(f"unknown search {search!r} (greedy or complete)")
        if objective not in ("cycles", "length"):
            raise PlanningError(f"unknown objective {objective!r} (cycles or length)")
        ctg = self.cost_to_go(goal)
        x0, y0 = start[0], start[1]
        # A start inside the c-space's inflation margin (after a tracking error, say) where the
        # body still clears every obstacle may escape: its first rotate-translate pair is checked
        # against the thinner "body may touch" grid and must end in free c-space.
        escape = bool(self.costmap.occupied_at(np.array([x0]), np.array([y0]))[0])
        if escape and self.costmap.touching_at(np.array([x0]), np.array([y0]))[0]:
            raise PlanningError(
                f"start ({x0:.1f}, {y0:.1f}) cm is in the c-space obstacle: the robot's body"
                f" (radius {self.params['robot_radius_cm']} cm) would touch an obstacle or the border")
        c0 = float(self._ctg_at(ctg, np.array([x0]), np.array([y0]))[0])
        if escape:
            c0 = self._escape_ctg(ctg, x0, y0)
        if not math.isfinite(c0):
            raise PlanningError(f"the goal ({goal[0]:.1f}, {goal[1]:.1f}) cm cannot be reached from"
                                f" the start ({x0:.1f}, {y0:.1f}) cm: no free corridor wide enough"
                                " for the robot connects them")
        pose0 = np.array([x0, y0, math.radians(start[2])])
        t0 = time.perf_counter()
        self._escape = escape
        if search == "greedy":
            chain, expanded, explored = self._greedy(pose0, goal, radius, ctg)
        else:
            chain, expanded, explored = self._complete(pose0, goal, radius, ctg, objective)
        t_search = time.perf_counter() - t0
        steps, poses = self._unroll(pose0, chain)
        end_xy = (poses[-1].x_cm, poses[-1].y_cm) if poses else (x0, y0)
        c_end = float(self._ctg_at(ctg, np.array([end_xy[0]]), np.array([end_xy[1]]))[0])
        return Plan(world=self.world.name, start=start, goal=goal, goal_radius_cm=radius,
                    library_name=self.library.name, library_hash=self.library.hash,
                    search=search, objective=objective, steps=steps, poses=poses,
                    cost_to_go_at_start=c0, cost_to_go_at_end=c_end, expansions=len(expanded),
                    expanded=np.asarray(expanded).reshape(-1, 3),
                    explored=np.concatenate(explored) if explored else np.zeros((0, 3)),
                    timings_s={"costmap": self.costmap_time_s,
                               "cost_to_go": self.cost_to_go_time_s(goal), "search": t_search},
                    params=dict(self.params))

    def _escape_ctg(self, ctg, x0, y0) -> float:
        """Cost-to-go of the nearest free cell within a few cm of an escaping start, or inf."""
        cm = self.costmap
        iy, ix = cm.cell_of(x0, y0)
        r = int(math.ceil(3.0 / cm.cell_cm))
        window = ctg[max(iy - r, 0):iy + r + 1, max(ix - r, 0):ix + r + 1]
        return float(window.min()) if window.size else math.inf

    def _expand(self, pose, ctg, root: bool = False):
        # the root of an escaping start is checked against the "body may touch" grid
        test = self.costmap.touching_at if (root and self._escape) else self.costmap.occupied_at
        end, ok = successors(self.lattice, pose, test)
        c = self._ctg_at(ctg, end[..., 0], end[..., 1])
        ok &= np.isfinite(c)
        return end, ok, c

    @staticmethod
    def _explored_rows(end, ok):
        k, i, m = np.nonzero(ok)
        return np.column_stack([end[k, i, m, 0], end[k, i, m, 1], i]).astype(np.float32)

    def _greedy(self, pose, goal, radius, ctg):
        """The paper's search: always take the free successor of least cost-to-go."""
        chain, expanded, explored = [], [], []
        current = float(self._ctg_at(ctg, np.array([pose[0]]), np.array([pose[1]]))[0])
        if self._escape:
            current = math.inf       # any step into free c-space is progress
        self.last_search = (expanded, explored)   # what a failed search did (plan.plot.plot_failure)
        while math.hypot(pose[0] - goal[0], pose[1] - goal[1]) > radius:
            end, ok, c = self._expand(pose, ctg, root=not expanded)
            expanded.append(pose)
            explored.append(self._explored_rows(end, ok))
            if not ok.any():
                raise PlanningError(self._stuck(pose, "no rotate-translate pair is collision-free"))
            c = np.where(ok, c, np.inf)
            best = np.unravel_index(np.argmin(c), c.shape)
            # Strict progress on the cost-to-go: the search can never revisit a value, so it
            # can never loop; when no successor improves it is stuck in a dead end.
            if not c[best] < current - 1e-9:
                raise PlanningError(self._stuck(
                    pose, f"no collision-free successor lowers the cost-to-go below"
                          f" {current:.1f} (greedy descent is trapped; try --search complete)"))
            current = float(c[best])
            chain.append(tuple(int(v) for v in best))
            pose = end[best]
        return chain, expanded, explored

    def _stuck(self, pose, why: str) -> str:
        return (f"greedy search stuck at ({pose[0]:.1f}, {pose[1]:.1f}) cm,"
                f" {math.degrees(pose[2]):.0f} deg: {why}")

    def _complete(self, pose, goal, radius, ctg, objective):
        """A* over the lattice with a closed set on an (x, y, theta) grid.

        g counts gait cycles or path length; h is the cost-to-go at the node (a cost-weighted
        geodesic distance) converted to the same unit, times heuristic_weight. The cost-to-go
        weighting makes h inflated near obstacles, so the result is near-optimal, not proven
        optimal; it is complete on the closed-set grid (every bin is expanded at most once).
        """
        lat, p = self.lattice, self.params
        step_cost = lat.cycles.astype(float) if objective == "cycles" else lat.length_cm
        # cost-to-go (cm) -> objective units: cycles need the most cm any cycle can cover
        to_units = 1.0 / lat.max_step_cm if objective == "cycles" else 1.0
        hw = p["heuristic_weight"] * to_units
        # Closed set and best g on a dense (y, x, theta) bin grid: vectorised look-ups.
        bxy, bth = p["closed_xy_cm"], math.radians(p["closed_theta_deg"])
        h_cm, w_cm = (n * self.costmap.cell_cm for n in self.costmap.shape)
        ox, oy = self.costmap.origin_cm
        nx, ny = int(math.ceil(w_cm / bxy)) + 1, int(math.ceil(h_cm / bxy)) + 1
        nt = int(math.ceil(2 * math.pi / bth))
        closed = np.zeros(nx * ny * nt, dtype=bool)
        best_g = np.full(nx * ny * nt, np.inf)

        def keys(q):
            bx = np.clip(((q[..., 0] - ox) // bxy).astype(np.intp), 0, nx - 1)
            by = np.clip(((q[..., 1] - oy) // bxy).astype(np.intp), 0, ny - 1)
            bt = ((q[..., 2] % (2 * math.pi)) // bth).astype(np.intp) % nt
            return (by * nx + bx) * nt + bt

        c0 = float(self._ctg_at(ctg, np.array([pose[0]]), np.array([pose[1]]))[0])
        if not math.isfinite(c0):
            c0 = 0.0                 # an escaping start: it is expanded first anyway
        # Node store: growable arrays (pose, bin, parent, move (k, i, m)), id = row.
        cap = 4096
        poses, bins = np.empty((cap, 3)), np.empty(cap, dtype=np.intp)
        parents, moves = np.empty(cap, dtype=np.intp), np.empty((cap, 3), dtype=np.intp)
        poses[0], bins[0], parents[0], count = pose, keys(np.asarray(pose)), -1, 1
        best_g[bins[0]] = 0.0
        heap = [(hw * c0, 0.0, 0)]
        expanded, explored = [], []
        self.last_search = (expanded, explored)
        while heap:
            _, g, n = heapq.heappop(heap)
            if closed[bins[n]]:
                continue
            closed[bins[n]] = True
            q = poses[n].copy()
            if math.hypot(q[0] - goal[0], q[1] - goal[1]) <= radius:
                chain = []
                while parents[n] >= 0:
                    chain.append(tuple(int(v) for v in moves[n]))
                    n = parents[n]
                return chain[::-1], expanded, explored
            if len(expanded) >= p["max_expansions"]:
                raise PlanningError(
                    f"complete search gave up after {len(expanded)} expansions"
                    f" (max_expansions) without reaching the goal")
            end, ok, c = self._expand(q, ctg, root=not expanded)
            expanded.append(q)
            explored.append(self._explored_rows(end, ok))
            k, i, m = np.nonzero(ok)
            kb = keys(end[k, i, m])
            g2 = g + step_cost[k, i, m]
            sel = np.flatnonzero(~closed[kb] & (g2 < best_g[kb]))
            if not len(sel):
                continue
            # several successors may share a bin: keep the cheapest of each
            sel = sel[np.argsort(g2[sel], kind="stable")]
            _, first = np.unique(kb[sel], return_index=True)
            sel = sel[first]
            best_g[kb[sel]] = g2[sel]
            new = len(sel)
            if count + new > cap:
                cap = 2 * (count + new)
                poses, bins = np.resize(poses, (cap, 3)), np.resize(bins, cap)
                parents, moves = np.resize(parents, cap), np.resize(moves, (cap, 3))
            ids = np.arange(count, count + new)
            ks, is_, ms = k[sel], i[sel], m[sel]
            poses[ids] = end[ks, is_, ms]
            bins[ids], parents[ids] = kb[sel], n
            moves[ids] = np.column_stack([ks, is_, ms])
            count += new
            f = g2[sel] + hw * c[ks, is_, ms]
            for item in zip(f.tolist(), g2[sel].tolist(), ids.tolist()):
                heapq.heappush(heap, item)
        raise PlanningError(f"complete search exhausted the gait lattice ({len(expanded)}"
                            " expansions): no sequence of gaits reaches the goal")

    def _unroll(self, pose0, chain):
        """Steps [(gait, cycles)] and the predicted pose after every cycle (exact SE(2))."""
        lat = self.lattice
        raw = []
        for k, i, m in chain:            # m indexes n_T - 1
            if k > 0:
                raw.append((lat.rot, k))
            raw.append((lat.trans[i], m + 1))
        merged: list[list] = []
        for gait, n in raw:           # consecutive runs of one gait are one step
            if merged and merged[-1][0].name == gait.name:
                merged[-1][1] += n
            else:
                merged.append([gait, n])
        steps, poses = [], []
        pose = np.asarray(pose0, dtype=float)
        for si, (gait, n) in enumerate(merged):
            steps.append(PlanStep(gait.name, int(n)))
            run = se2.compose(pose, se2.powers(gait.motion, n))      # (n, 3): after each cycle
            poses += [PlannedPose(si, c + 1, float(x), float(y), float(math.degrees(t)))
                      for c, (x, y, t) in enumerate(run.tolist())]
            pose = run[-1]
        return steps, poses

