"""The gait-lattice planner: the paper's greedy search and a complete (A*-like) search.

``Planner(world, library, **overrides)`` builds the cost map and the successor table once and
the cost-to-go once per goal; ``plan(start, search)`` then only searches, so a replan from a new
pose is cheap. Two collision checks (``collision_check``): ``margin``, the hub stays in the
inflated c-space; ``chance``, at every cycle the footprint clears the obstacles with probability
at least 1 - epsilon under the pose spread the gaits' covariances give (spread.py).

What the closed loop uses: ``plan``, ``risk`` (the chance check of a step sequence from a
measured pose), ``clearance_cm``, ``in_cspace``, ``with_library`` and ``Plan.head``.
"""
from __future__ import annotations

import heapq
import math
import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np

from terresoro import se2
from terresoro.gaitlib import GaitLibrary

from .costmap import CostMap, build_costmap, cost_to_go, widest_corridor_cm
from .lattice import (Lattice, LatticeError, build_lattice, child_spread, choose_gaits,
                      successors, successors_chance)
from .spread import collision_probability, directional_var, propagate, to_rad_cov, z_of
from .world import World, WorldError, check_planner_params


class PlanningError(Exception):
    """No plan: the message says why (start or goal blocked, unreachable, greedy stuck...)."""


class StartBlocked(PlanningError):
    """The start pose is in the obstacle (or the robot's body would touch one there)."""


class GoalUnreachable(PlanningError):
    """The goal is blocked, off the map, or no free corridor connects it to the start."""


class SearchExhausted(PlanningError):
    """The search ran out of successors (greedy stuck, lattice exhausted) or of expansions."""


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
    # The predicted spread after each cycle: (N, 3, 3) over (x_cm, y_cm, theta_rad), and the
    # footprint's collision probability at each cycle end under it (chance check only; else
    # empty).
    covariances: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)), repr=False)
    collision_prob: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    gait_periods_s: dict = field(default_factory=dict)   # gait name -> period (s)
    # The curl state the robot is in when the plan begins (0 from rest; the running gait's last
    # state for a plan that takes over after a cycle; None unknown): its first cycle is entered
    # from there (Gait.cycle_from).
    start_state: int | None = 0

    @property
    def expected_time_s(self) -> float:
        """The expected time to the goal: each cycle takes its gait's period (the firmware adds
        nothing at a gait switch), up to the first cycle predicted inside the goal radius (a
        chance plan runs on past it, towards the centre: Planner._run_on); the whole plan's
        duration when no cycle is."""
        if not self.poses:
            return sum(self.gait_periods_s.get(st.gait, 0.0) * st.cycles for st in self.steps)
        t = 0.0
        for p in self.poses:
            t += self.gait_periods_s.get(self.steps[p.step].gait, 0.0)
            if math.hypot(p.x_cm - self.goal[0], p.y_cm - self.goal[1]) <= self.goal_radius_cm:
                break
        return t

    def head(self, n_steps: int) -> "Plan":
        """A copy holding only the first n_steps steps (what fits the firmware's queue)."""
        keep = [i for i, p in enumerate(self.poses) if p.step < n_steps]
        return replace(self, steps=self.steps[:n_steps], poses=[self.poses[i] for i in keep],
                       covariances=self.covariances[keep] if len(self.covariances) else self.covariances,
                       collision_prob=self.collision_prob[keep] if len(self.collision_prob) else self.collision_prob)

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


class CostToGoCache:
    """Cost-to-go grids by (goal, band), the oldest forgotten past ``size``: one cache shared
    by a planner and those made from it (``with_library``, ``with_epsilon``).

    Why a lock: on hardware steering's value is solved in a thread (loop/value_solver.py) with
    the loop's planner while the loop's thread plans with it: with a plain dict a grid evicted
    by one thread between the other's insert and its read is a KeyError, and an insert during
    the other's eviction "dictionary changed size during iteration". A grid is computed
    outside the lock, so a thread never waits for the other's computation; the worst case is
    a grid computed twice."""

    def __init__(self, size: int):
        self.size = int(size)
        self._grids: dict = {}
        self._lock = threading.Lock()

    def get(self, key, make):
        """The entry for ``key``: cached, or ``make()``'s (then kept)."""
        with self._lock:
            hit = self._grids.get(key)
        if hit is not None:
            return hit
        made = make()
        with self._lock:
            made = self._grids.setdefault(key, made)
            while len(self._grids) > self.size:            # forget the oldest
                self._grids.pop(next(iter(self._grids)))
        return made


class Planner:
    """Cost map, successor table and cost-to-go of one world and one gait library.

    ``overrides`` replace the world file's planner parameters (see PLANNER_DEFAULTS). The
    cost-to-go is computed per goal and kept for the last few goals.
    """

    CTG_CACHE = 8   # (goal, band) cost-to-go grids kept

    def __init__(self, world: World, library: GaitLibrary, *, costmap: CostMap | None = None,
                 ctg_cache: CostToGoCache | None = None, **overrides):
        where = f"{world.path or world.name}: planner overrides"
        try:
            self.params = check_planner_params({**world.planner, **overrides}, where)
        except WorldError as exc:
            raise PlanningError(str(exc)) from None
        self.world = world
        self.library = library
        self.chance = self.params["collision_check"] == "chance"
        t0 = time.perf_counter()
        self.costmap: CostMap = costmap or build_costmap(world, self.params)
        self.costmap_time_s = time.perf_counter() - t0
        # Every successor but a plan's first starts where a translation gait ended: in their
        # common last state (state 0, released, for the reference gaits), else unknown.
        try:
            _, trans = choose_gaits(library)
            ends = {g.states[-1] for g in trans}
            self.node_state = ends.pop() if len(ends) == 1 else None
            self._lattices: dict = {}
            self.lattice: Lattice = self._lattice_from(self.node_state)
        except LatticeError as exc:
            raise PlanningError(str(exc)) from None
        # the footprint may touch when the hub is closer than this (the grid's error included)
        self.touch_cm = self.params["robot_radius_cm"] + self.params["cell_cm"]
        self._z = z_of(self.params["epsilon"])
        self._ctg = ctg_cache if ctg_cache is not None else CostToGoCache(self.CTG_CACHE)
        try:
            self.cost_to_go(world.goal)
        except PlanningError:
            pass    # a blocked world goal is reported by plan(), which may be given another goal

    def _lattice_from(self, state: int | None) -> Lattice:
        """The lattice of successors entered from curl state ``state`` (built once per state)."""
        if state not in self._lattices:
            self._lattices[state] = build_lattice(
                self.library, self.params["max_translation_cycles"], sample_cm=0.5 * self.params["cell_cm"],
                spread_horizon=self.params["spread_horizon_cycles"] if self.chance else None,
                prev_state=state)
        return self._lattices[state]

    def cycle_motions(self, steps, start_state: int | None = 0):
        """Per cycle of steps [(gait, cycles)]: (N, 3) mean motions (cm, cm, rad) and (N, 3, 3)
        covariances (cm, rad): each step's first cycle entered from the last state before it
        (``start_state`` for the first), the others from the gait's own last state."""
        deltas, qs, prev = [], [], start_state
        for name, n in steps:
            g = self.library[name]
            for c in range(int(n)):
                m, cov = g.cycle_from(prev if c == 0 else g.states[-1])
                deltas.append(m)
                qs.append(to_rad_cov(cov))
            prev = g.states[-1] if int(n) > 0 else prev
        return np.asarray(deltas, dtype=float).reshape(-1, 3), np.asarray(qs, dtype=float).reshape(-1, 3, 3)

    def with_library(self, library: GaitLibrary) -> "Planner":
        """The same world, cost map and cost-to-go with other gait motions (learned online)."""
        return Planner(self.world, library, costmap=self.costmap, ctg_cache=self._ctg,
                       **self._own_params())

    def with_epsilon(self, epsilon: float) -> "Planner":
        """The same planner with another chance bound (the loop's riskier fallback)."""
        return Planner(self.world, self.library, costmap=self.costmap, ctg_cache=self._ctg,
                       **{**self._own_params(), "epsilon": float(epsilon)})

    def _own_params(self) -> dict:
        """The parameters this planner was given over the world's (its overrides)."""
        return {k: v for k, v in self.params.items() if self.world.planner.get(k) != v}

    # -- maps ---------------------------------------------------------------------------------
    def cost_to_go(self, goal=None, band_cm: float = 0.0) -> np.ndarray:
        """The cost-to-go grid [iy, ix] for a goal (cached per goal and band).

        ``band_cm`` > 0 (the chance search): cells whose clearance (distance less the touch
        distance) is below it are blocked as well: no plan can pass there (``_band_cm``)."""
        goal = tuple(float(v) for v in (goal if goal is not None else self.world.goal))
        return self._cost_to_go_timed(goal, float(band_cm))[0]

    def _cost_to_go_timed(self, goal: tuple, band_cm: float):
        """(grid, seconds it took to compute) of ``cost_to_go``, from the shared cache."""
        def make():
            t0 = time.perf_counter()
            blocked = (self.costmap.distance_cm < self.touch_cm + band_cm) if band_cm > 0 else None
            try:
                ctg = cost_to_go(self.costmap, goal, blocked=blocked)
            except ValueError as exc:
                raise GoalUnreachable(f"world {self.world.name}: {exc}") from None
            return ctg, time.perf_counter() - t0
        return self._ctg.get((goal, band_cm), make)

    def cost_to_go_time_s(self, goal=None) -> float:
        goal = tuple(float(v) for v in (goal if goal is not None else self.world.goal))
        return self._cost_to_go_timed(goal, 0.0)[1]

    def _band_cm(self, cov0) -> float:
        """Clearance below which no node of a plan from a start with spread cov0 can be.

        To first order every pose of the plan is x0 + u theta0 + (independent gait noise), so
        along any unit direction n its position variance is at least that of n.x0 given
        theta0: the smallest eigenvalue of the Schur complement S_xy - S_xt S_tt^-1 S_tx. A
        sample closer than z times its square root breaks the chance constraint whatever the
        plan (spread.py), so the cost-to-go may treat that band as occupied: without it, it
        leads the search into passages the constraint then refuses (World 2's long route:
        7300 expansions, and replans out of expansions). Rounded down to 0.05 cm so replans
        share the cost-to-go; a starting node that is itself inside escapes (_start_escapes).
        """
        c = np.asarray(cov0, dtype=float)
        sxy = c[:2, :2]
        if c[2, 2] > 0:
            sxy = sxy - np.outer(c[:2, 2], c[:2, 2]) / c[2, 2]
        lam = float(np.linalg.eigvalsh(0.5 * (sxy + sxy.T))[0])
        band = self._z * math.sqrt(max(lam, 0.0))
        return math.floor(band / self.BAND_STEP_CM) * self.BAND_STEP_CM

    BAND_STEP_CM = 0.05

    def cost_to_go_at(self, x_cm: float, y_cm: float, goal=None) -> float:
        """The cost-to-go (cm) at one point; inf in the c-space or where unreachable."""
        return float(self._ctg_at(self.cost_to_go(goal), np.array([x_cm]), np.array([y_cm]))[0])

    def progress_cost_at(self, x_cm: float, y_cm: float, goal=None) -> float:
        """The cost-to-go (cm) plans from a measured pose follow, at one point: the chance
        search's is without the band a measured start's spread rules out (``_band_cm``), so a
        detour round a passage that band closes is progress; near an obstacle (inside the
        band) the least value within a few cm."""
        if not self.chance:
            return self.cost_to_go_at(x_cm, y_cm, goal)
        band = self._band_cm(self.start_cov())
        try:
            ctg = self.cost_to_go(goal, band)
        except GoalUnreachable:
            return self.cost_to_go_at(x_cm, y_cm, goal)
        c = float(self._ctg_at(ctg, np.array([x_cm]), np.array([y_cm]))[0])
        if not math.isfinite(c):
            c = self._escape_ctg(ctg, x_cm, y_cm, band)
        return c

    def _ctg_at(self, ctg: np.ndarray, x, y):
        iy, ix = self.costmap.cell_of(x, y)
        h, w = ctg.shape
        inside = (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w)
        out = np.full(np.shape(iy), np.inf)
        out[inside] = ctg[iy[inside], ix[inside]]
        return out

    # -- what the loop asks ------------------------------------------------------------------
    def clearance_cm(self, x_cm: float, y_cm: float) -> float:
        """Distance (cm) from a point to the nearest obstacle or border (the planner's grid)."""
        d, _ = self.costmap.distance_at(np.array([x_cm]), np.array([y_cm]))
        return float(d[0])

    # Cells within this of the robot count as free in corridor_clearance_cm: a robot beside a
    # wall is not asked to be as far from it as the corridor it is about to take.
    CORRIDOR_NEAR_CM = 3.0

    def corridor_clearance_cm(self, x_cm: float, y_cm: float, goal=None) -> float:
        """The clearance (cm beyond the touch distance) at the narrowest point of the widest
        corridor from (x, y) to the goal (costmap.widest_corridor_cm, cached per cell and goal
        in the cost map, which the planners of one world share)."""
        goal = tuple(float(v) for v in (goal if goal is not None else self.world.goal))
        iy, ix = self.costmap.cell_of(x_cm, y_cm)
        key = (int(iy), int(ix), goal, self.CORRIDOR_NEAR_CM)
        cache = self.costmap.corridors
        if key not in cache:
            cache[key] = widest_corridor_cm(self.costmap, (x_cm, y_cm), goal, near_cm=self.CORRIDOR_NEAR_CM)
        return cache[key] - self.touch_cm

    def in_cspace(self, x_cm, y_cm):
        """True where the hub is in this planner's c-space obstacle (vectorised)."""
        return self.costmap.occupied_at(np.asarray(x_cm, dtype=float), np.asarray(y_cm, dtype=float))

    def start_cov(self) -> np.ndarray:
        """The spread of a measured start pose (cm, rad): the planner's start_sigma_* params."""
        sc, sd = self.params["start_sigma_cm"], math.radians(self.params["start_sigma_deg"])
        return np.diag([sc * sc, sc * sc, sd * sd])

    def _clearance_at(self, x, y):
        """(clearance of the footprint = d - touch distance, unit gradient) at points."""
        d, g = self.costmap.distance_at(x, y)
        return d - self.touch_cm, g

    def risk(self, start, steps, start_cov=None, start_state: int | None = 0):
        """The chance check of a step sequence [(gait, cycles)] from a pose (x, y, theta_deg),
        the robot in curl state ``start_state`` there (``cycle_motions``).

        Returns (poses (N, 3) x, y, theta_rad; covariances (N, 3, 3); the collision probability
        at each cycle's end). The spread grows for spread_horizon_cycles cycles, then holds."""
        deltas, qs = self.cycle_motions(steps, start_state)
        pose0 = np.array([start[0], start[1], math.radians(start[2])])
        cov0 = self.start_cov() if start_cov is None else np.asarray(start_cov, dtype=float)
        poses, covs = propagate(pose0, cov0, deltas, qs, horizon=self.params["spread_horizon_cycles"])
        if not len(poses):
            return poses, covs, np.zeros(0)
        clear, grad = self._clearance_at(poses[:, 0], poses[:, 1])
        sigma = np.sqrt(directional_var(covs[:, :2, :2], grad))
        return poses, covs, collision_probability(clear, sigma)

    # -- search -------------------------------------------------------------------------------
    def plan(self, start=None, search: str | None = None, goal=None,
             objective: str | None = None, goal_radius_cm: float | None = None,
             start_cov=None, start_state: int | None = 0) -> Plan:
        """Plan from start (x_cm, y_cm, theta_deg) to the goal; ``start_state``: the curl state
        the robot is in there (0: at rest; the running gait's last state when the plan takes
        over after a cycle; None: unknown), the state its first cycle is entered from.

        Raises StartBlocked, GoalUnreachable or SearchExhausted (all PlanningError)."""
        # 1. The task: start, goal, search and objective.
        start = tuple(float(v) for v in (start if start is not None else self.world.start))
        goal = tuple(float(v) for v in (goal if goal is not None else self.world.goal))
        search = search or self.params["search"]
        objective = objective or self.params["objective"]
        radius = float(goal_radius_cm if goal_radius_cm is not None else self.world.goal_radius_cm)
        if search not in ("greedy", "complete"):
            raise PlanningError(f"unknown search {search!r} (greedy or complete)")
        if objective not in ("cycles", "length", "time"):
            raise PlanningError(f"unknown objective {objective!r} (cycles, length or time)")
        cov0 = self.start_cov() if start_cov is None else np.asarray(start_cov, dtype=float)
        # 2. The goal: its cost-to-go (GoalUnreachable when the goal itself is blocked); the
        #    chance search's without the band no plan can enter (unless the goal is in it).
        ctg = self.cost_to_go(goal)
        self._band = self._band_cm(cov0) if self.chance else 0.0
        if self._band > 0:
            try:
                ctg = self.cost_to_go(goal, self._band)
            except GoalUnreachable:
                self._band = 0.0
        # 3. The start: not in the obstacle; may it escape a thin margin?
        x0, y0 = start[0], start[1]
        self._escape = self._start_escapes(x0, y0)
        # 4. Connected: a finite cost-to-go at the start.
        c0 = (self._escape_ctg(ctg, x0, y0, self._band) if self._escape
              else float(self._ctg_at(ctg, np.array([x0]), np.array([y0]))[0]))
        if not math.isfinite(c0) and self._band > 0 and math.isfinite(self.cost_to_go_at(x0, y0, goal)):
            raise GoalUnreachable(
                f"the goal ({goal[0]:.1f}, {goal[1]:.1f}) cm cannot be reached from the start"
                f" ({x0:.1f}, {y0:.1f}) cm within the chance constraint: every corridor leaves the"
                f" body less than {self._band:.2f} cm (z sigma of the start's spread, epsilon"
                f" {self.params['epsilon']:g})")
        if not math.isfinite(c0):
            raise GoalUnreachable(f"the goal ({goal[0]:.1f}, {goal[1]:.1f}) cm cannot be reached from"
                                  f" the start ({x0:.1f}, {y0:.1f}) cm: no free corridor wide enough"
                                  " for the robot connects them")
        # 5. Search the lattice (SearchExhausted when it fails).
        pose0 = np.array([x0, y0, math.radians(start[2])])
        t0 = time.perf_counter()
        root = self._lattice_from(start_state)
        if search == "greedy":
            chain, expanded, explored = self._greedy(pose0, cov0, goal, radius, ctg, root)
        else:
            chain, expanded, explored = self._complete(pose0, cov0, goal, radius, ctg, objective, root)
        t_search = time.perf_counter() - t0
        # 6. The plan: steps, the predicted pose and spread after every cycle; a chance plan
        #    runs on towards the goal's centre.
        steps = self._steps_of(chain)
        if self.chance and steps:
            steps = self._run_on(start, cov0, steps, goal, start_state)
        return self._plan_of(start, steps, cov0, start_state, goal, radius, search, objective,
                             c0=c0, expanded=expanded, explored=explored, t_search=t_search)

    def plan_of_steps(self, start, steps, start_cov=None, start_state: int | None = 0,
                      search: str = "steer") -> Plan:
        """The Plan of given steps [(gait, cycles)] from ``start`` (no search): their predicted
        poses, spread and collision probability, as ``plan`` gives them (the one-gait commands
        of the loop's steering: plan/steer.py, loop/uncertain.py)."""
        start = tuple(float(v) for v in start)
        cov0 = self.start_cov() if start_cov is None else np.asarray(start_cov, dtype=float)
        goal = tuple(float(v) for v in self.world.goal)
        return self._plan_of(start, [PlanStep(g, int(n)) for g, n in steps], cov0, start_state,
                             goal, float(self.world.goal_radius_cm), search, self.params["objective"],
                             c0=self.cost_to_go_at(start[0], start[1], goal))

    def _plan_of(self, start, steps, cov0, start_state, goal, radius, search, objective, *, c0,
                 expanded=(), explored=(), t_search=0.0) -> Plan:
        pose0 = np.array([start[0], start[1], math.radians(start[2])])
        poses = self._poses_of(pose0, steps, start_state)
        end_xy = (poses[-1].x_cm, poses[-1].y_cm) if poses else (start[0], start[1])
        c_end = self.cost_to_go_at(end_xy[0], end_xy[1], goal)
        if self.chance:
            _, covs, prob = self.risk(start, [(st.gait, st.cycles) for st in steps], cov0, start_state)
        else:
            covs, prob = np.zeros((0, 3, 3)), np.zeros(0)
        return Plan(world=self.world.name, start=start, goal=goal, goal_radius_cm=radius,
                    library_name=self.library.name, library_hash=self.library.hash,
                    search=search, objective=objective, steps=steps, poses=poses,
                    cost_to_go_at_start=c0, cost_to_go_at_end=c_end, expansions=len(expanded),
                    expanded=np.asarray(expanded).reshape(-1, 3),
                    explored=np.concatenate(explored) if len(explored) else np.zeros((0, 3)),
                    timings_s={"costmap": self.costmap_time_s,
                               "cost_to_go": self.cost_to_go_time_s(goal), "search": t_search},
                    params=dict(self.params), covariances=covs, collision_prob=prob,
                    gait_periods_s={g.name: g.period_s for g in self.library.gaits},
                    start_state=start_state)

    def _start_escapes(self, x0: float, y0: float) -> bool:
        """Whether the start is inside the margin but clear (it escapes); StartBlocked if the
        body would touch an obstacle there.

        Margin check: a start inside the c-space's inflation margin (after a tracking error, say)
        where the body still clears every obstacle may escape: its first rotate-translate pair
        is checked against the thinner "body may touch" grid and must end in free c-space.
        Chance check: the c-space is the "body may touch" grid itself; a start whose own spread
        breaks the chance constraint is let out by successors that do not come closer."""
        xy = (np.array([x0]), np.array([y0]))
        if not self.costmap.on_grid(x0, y0):     # (--start 1e300,5,0 printed 300 digits)
            raise StartBlocked(f"start ({x0:.6g}, {y0:.6g}) cm is off the map")
        if self.chance:
            # The body touches only closer than its radius; between that and radius + 1 cell
            # (the cost-to-go's c-space) a start escapes like a thin-margin one.
            if self.clearance_cm(x0, y0) < self.params["robot_radius_cm"]:
                raise StartBlocked(
                    f"start ({x0:.1f}, {y0:.1f}) cm is in the c-space obstacle: the robot's body"
                    f" (radius {self.params['robot_radius_cm']} cm) touches an obstacle or the border")
            return bool(self.clearance_cm(x0, y0) < self.touch_cm + self._band)
        if self.costmap.touching_at(*xy)[0]:
            raise StartBlocked(
                f"start ({x0:.1f}, {y0:.1f}) cm is in the c-space obstacle: the robot's body"
                f" (radius {self.params['robot_radius_cm']} cm) would touch an obstacle or the border")
        return bool(self.costmap.occupied_at(*xy)[0])

    def _escape_ctg(self, ctg, x0, y0, band_cm: float = 0.0) -> float:
        """Cost-to-go of the nearest free cell within a few cm (3 + band_cm) of an escaping
        start, or inf."""
        cm = self.costmap
        iy, ix = cm.cell_of(x0, y0)
        r = int(math.ceil((3.0 + band_cm) / cm.cell_cm))
        window = ctg[max(iy - r, 0):iy + r + 1, max(ix - r, 0):ix + r + 1]
        return float(window.min()) if window.size else math.inf

    def _expand(self, pose, cov, budget, ctg, root: bool = False, lattice: Lattice | None = None):
        """Successor ends, which are free, and their cost-to-go. ``budget``: cycles the spread
        may still grow (chance check; the plan's spread_horizon_cycles less the node's age).
        ``lattice``: the successors entered from the node's state (default: self.lattice's)."""
        lat = lattice or self.lattice
        if self.chance:
            clear, grad = self._clearance_at(np.array([pose[0]]), np.array([pose[1]]))
            own = math.sqrt(float(directional_var(cov[None, :2, :2], grad)[0]))
            floor = None
            if clear[0] < self._z * own:
                # the node itself breaks the constraint (a measured start, or a plan's escape
                # from one): let it out by successors that come no closer than it is
                floor = float(clear[0]) - 0.5 * self.params["cell_cm"]
            end, ok = successors_chance(lat, pose, cov, budget, self.costmap,
                                        self.touch_cm, self._z, floor)
            if root and floor is None and not ok.any():
                # a start that keeps the constraint itself, so close that its spread grows past
                # it within any first cycle (world2 seed 102: 1.29 cm clear, the search
                # exhausted at its root): it escapes like one that breaks it
                floor = float(clear[0]) - 0.5 * self.params["cell_cm"]
                end, ok = successors_chance(lat, pose, cov, budget, self.costmap,
                                            self.touch_cm, self._z, floor)
        else:
            # the root of an escaping start is checked against the "body may touch" grid
            test = self.costmap.touching_at if (root and self._escape) else self.costmap.occupied_at
            end, ok = successors(lat, pose, test)
        c = self._ctg_at(ctg, end[..., 0], end[..., 1])
        ok &= np.isfinite(c)
        return end, ok, c

    def _child_cov(self, pose, cov, budget, idx, lattice: Lattice | None = None):
        """World-frame spread at the ends of the successors idx = (k, i, m) arrays."""
        if not self.chance:
            return np.broadcast_to(cov, (len(idx[0]), 3, 3))
        return child_spread(lattice or self.lattice, pose, cov, budget, idx)

    @staticmethod
    def _explored_rows(end, ok):
        k, i, m = np.nonzero(ok)
        return np.column_stack([end[k, i, m, 0], end[k, i, m, 1], i]).astype(np.float32)

    def _greedy(self, pose, cov, goal, radius, ctg, root_lattice: Lattice | None = None):
        """The paper's search: always take the free successor of least cost-to-go."""
        chain, expanded, explored = [], [], []
        horizon, age = self.params["spread_horizon_cycles"], 0
        current = float(self._ctg_at(ctg, np.array([pose[0]]), np.array([pose[1]]))[0])
        if self._escape:
            current = math.inf       # any step into free c-space is progress
        self.last_search = (expanded, explored)   # what a failed search did (plan.plot.plot_failure)
        while math.hypot(pose[0] - goal[0], pose[1] - goal[1]) > radius:
            budget = horizon - age
            lat = root_lattice if not expanded else None
            end, ok, c = self._expand(pose, cov, budget, ctg, root=not expanded, lattice=lat)
            expanded.append(pose)
            explored.append(self._explored_rows(end, ok))
            if not ok.any():
                raise SearchExhausted(self._stuck(pose, "no rotate-translate pair is collision-free"))
            c = np.where(ok, c, np.inf)
            best = np.unravel_index(np.argmin(c), c.shape)
            # Strict progress on the cost-to-go: the search can never revisit a value, so it
            # can never loop; when no successor improves it is stuck in a dead end.
            if not c[best] < current - 1e-9:
                raise SearchExhausted(self._stuck(
                    pose, f"no collision-free successor lowers the cost-to-go below"
                          f" {current:.1f} (greedy descent is trapped; try --search complete)"))
            current = float(c[best])
            chain.append(tuple(int(v) for v in best))
            cov = self._child_cov(pose, cov, budget, tuple(np.array([v]) for v in best), lat)[0]
            age += int(self.lattice.cycles[best])
            pose = end[best]
        return chain, expanded, explored

    def _stuck(self, pose, why: str) -> str:
        return (f"greedy search stuck at ({pose[0]:.1f}, {pose[1]:.1f}) cm,"
                f" {math.degrees(pose[2]):.0f} deg: {why}")

    def _step_costs(self, objective, lat: Lattice):
        """(cost of each successor in the objective's unit, the cost-to-go's cm -> that unit)."""
        if objective == "cycles":
            # cost-to-go (cm) -> cycles: the most cm any cycle can cover
            return lat.cycles.astype(float), 1.0 / lat.max_step_cm
        if objective == "length":
            return lat.length_cm, 1.0
        speed = max(math.hypot(g.dx_cm, g.dy_cm) / g.period_s for g in [lat.rot, *lat.trans])
        return lat.duration_s + self.params["gait_switch_s"] * lat.switches, 1.0 / speed

    def _complete(self, pose, cov, goal, radius, ctg, objective, root_lattice: Lattice | None = None):
        """A* over the lattice with a closed set on an (x, y, theta) grid.

        g counts gait cycles, path length or expected time (gait periods plus gait_switch_s at
        every switch); h is the cost-to-go at the node (a cost-weighted geodesic distance)
        converted to the same unit, times heuristic_weight. The cost-to-go weighting makes h
        inflated near obstacles, so the result is near-optimal, not proven optimal; it is
        complete on the closed-set grid (every bin is expanded at most once).
        """
        lat, p = self.lattice, self.params
        root_lattice = root_lattice or lat
        step_cost, to_units = self._step_costs(objective, lat)
        switch_s = p["gait_switch_s"] if objective == "time" else 0.0
        horizon = p["spread_horizon_cycles"]
        hw = p["heuristic_weight"] * to_units
        # 1. Closed set and best g on a dense (y, x, theta) bin grid: vectorised look-ups.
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

        # 2. The root: the start with its spread.
        c0 = float(self._ctg_at(ctg, np.array([pose[0]]), np.array([pose[1]]))[0])
        if not math.isfinite(c0):
            c0 = 0.0                 # an escaping start: it is expanded first anyway
        # Node store: growable arrays (pose, spread, cycles from the start, bin, parent,
        # move (k, i, m)), id = row.
        cap = 4096
        poses, bins = np.empty((cap, 3)), np.empty(cap, dtype=np.intp)
        covs, ages = np.empty((cap, 3, 3)), np.empty(cap, dtype=np.intp)
        parents, moves = np.empty(cap, dtype=np.intp), np.empty((cap, 3), dtype=np.intp)
        poses[0], bins[0], parents[0], count = pose, keys(np.asarray(pose)), -1, 1
        covs[0], ages[0], moves[0] = cov, 0, (-1, -1, -1)
        best_g[bins[0]] = 0.0
        heap = [(hw * c0, 0.0, 0)]
        expanded, explored = [], []
        self.last_search = (expanded, explored)
        while heap:
            # 3. The open node of least f, unless its bin is closed.
            _, g, n = heapq.heappop(heap)
            if closed[bins[n]]:
                continue
            closed[bins[n]] = True
            q = poses[n].copy()
            # 4. Inside the goal radius: the chain of moves back to the root is the plan.
            if math.hypot(q[0] - goal[0], q[1] - goal[1]) <= radius:
                chain = []
                while parents[n] >= 0:
                    chain.append(tuple(int(v) for v in moves[n]))
                    n = parents[n]
                return chain[::-1], expanded, explored
            if len(expanded) >= p["max_expansions"]:
                raise SearchExhausted(
                    f"complete search gave up after {len(expanded)} expansions"
                    f" (max_expansions) without reaching the goal")
            # 5. Expand: every successor, checked (margin or chance), with its cost.
            budget = horizon - int(ages[n])
            here = root_lattice if not expanded else lat       # the root is entered from the start's state
            end, ok, c = self._expand(q, covs[n], budget, ctg, root=not expanded, lattice=here)
            expanded.append(q)
            explored.append(self._explored_rows(end, ok))
            k, i, m = np.nonzero(ok)
            kb = keys(end[k, i, m])
            g2 = g + (step_cost if here is lat else self._step_costs(objective, here)[0])[k, i, m]
            if switch_s and moves[n][1] >= 0:
                # a switch into the successor's first gait (R, or a different T)
                g2 = g2 + switch_s * ((k > 0) | (i != moves[n][1]))
            # 6. Keep the successors that improve an open bin, the cheapest per bin, and push them.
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
                covs, ages = np.resize(covs, (cap, 3, 3)), np.resize(ages, cap)
                parents, moves = np.resize(parents, cap), np.resize(moves, (cap, 3))
            ids = np.arange(count, count + new)
            ks, is_, ms = k[sel], i[sel], m[sel]
            poses[ids] = end[ks, is_, ms]
            covs[ids] = self._child_cov(q, covs[n], budget, (ks, is_, ms), here)
            ages[ids] = ages[n] + lat.cycles[ks, is_, ms]
            bins[ids], parents[ids] = kb[sel], n
            moves[ids] = np.column_stack([ks, is_, ms])
            count += new
            f = g2[sel] + hw * c[ks, is_, ms]
            for item in zip(f.tolist(), g2[sel].tolist(), ids.tolist()):
                heapq.heappush(heap, item)
        # 7. Nothing left open: no sequence of gaits on this lattice reaches the goal.
        raise SearchExhausted(f"complete search exhausted the gait lattice ({len(expanded)}"
                              " expansions): no sequence of gaits reaches the goal")

    def _run_on(self, start, cov0, steps, goal, start_state):
        """The steps with the last one run on while its predicted position comes closer to the
        goal's centre and each added cycle keeps the chance bound (at most
        max_translation_cycles more).

        Why: the search stops at the first node inside the goal radius, which lies on its rim,
        and a robot off its plan by its spread then ended the plan just outside the goal: the
        loop stopped it, let it settle and planned from rest (``plan_ended``, 0.4 of World 2's
        6.35 replans a run at 2f44ef2). The loop stops the robot as soon as it is measured
        inside the radius, so the extra cycles cost nothing when it is on its plan, and the
        plan's expected time counts to its first cycle inside (Plan.expected_time_s)."""
        last, most = steps[-1], int(self.params["max_translation_cycles"])
        # the predicted poses of a prefix do not depend on what follows: one check of the
        # longest run-on gives every shorter one
        run = [(st.gait, st.cycles) for st in steps[:-1]] + [(last.gait, last.cycles + most)]
        poses, _, prob = self.risk(start, run, cov0, start_state)
        n0 = len(poses) - most                   # the cycles of the plan as searched
        d = np.hypot(poses[n0 - 1:, 0] - goal[0], poses[n0 - 1:, 1] - goal[1])
        extra = 0
        while extra < most and d[extra + 1] < d[extra] and prob[n0 + extra] <= self.params["epsilon"]:
            extra += 1
        return steps[:-1] + [PlanStep(last.gait, last.cycles + extra)] if extra else steps

    def _steps_of(self, chain) -> list[PlanStep]:
        """The search's chain of lattice moves as steps: consecutive runs of one gait merged."""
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
        return [PlanStep(gait.name, int(n)) for gait, n in merged]

    def _poses_of(self, pose0, steps, start_state: int | None = 0) -> list[PlannedPose]:
        """The predicted pose after every cycle of the steps (exact SE(2)), each step's first
        cycle entered from the state before it (``cycle_motions``)."""
        deltas, _ = self.cycle_motions([(st.gait, st.cycles) for st in steps], start_state)
        poses, pose, j = [], np.asarray(pose0, dtype=float), 0
        for si, st in enumerate(steps):
            for c in range(st.cycles):
                pose = se2.compose(pose, deltas[j])
                j += 1
                poses.append(PlannedPose(si, c + 1, float(pose[0]), float(pose[1]), float(math.degrees(pose[2]))))
        return poses
