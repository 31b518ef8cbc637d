"""The planner's grid: obstacle cost, c-space occupancy and the cost-to-go from a goal.

Grid arrays are indexed [iy, ix] with iy counting *up* from the world's bottom edge (unlike the
image, whose rows go down), so cell (iy, ix) has its centre at
x = origin_x + (ix + 0.5) * cell_cm, y = origin_y + (iy + 0.5) * cell_cm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import skfmm
from scipy.ndimage import distance_transform_edt, label
from scipy.sparse.csgraph import dijkstra

from .world import World, inflation_cm

# 8-connected neighbourhood, each undirected edge once: (d_iy, d_ix, length in cells)
_EDGES = ((0, 1, 1.0), (1, 0, 1.0), (1, 1, math.sqrt(2.0)), (1, -1, math.sqrt(2.0)))


@dataclass
class CostMap:
    cell_cm: float
    origin_cm: tuple[float, float]
    obstacle: np.ndarray      # bool [iy, ix]: the cell holds an obstacle pixel
    distance_cm: np.ndarray   # distance from the cell to the nearest obstacle (or the border)
    cost: np.ndarray          # C = exp(-d / decay), 1 on obstacles
    occupied: np.ndarray      # bool: the c-space for a point robot (see build_costmap)
    touching: np.ndarray      # bool: the body may touch an obstacle (d < robot radius + 1 cell)
    cost_weight: float        # cost-to-go speed 1 / (1 + cost_weight * C)
    gradient: np.ndarray      # [iy, ix, 2] unit gradient of distance_cm (0 on a ridge / inside)
    _graph: sp.csr_matrix | None = None
    corridors: dict = field(default_factory=dict, repr=False)   # widest_corridor_cm, per cells
    fields: dict = field(default_factory=dict, repr=False)      # steering's cost-to-go, per spread

    @property
    def graph(self) -> sp.csr_matrix:
        """8-connected free cells, edge weight length * (1 + w * C): the Dijkstra reference."""
        if self._graph is None:
            self._graph = _free_space_graph(self.occupied, self.cost, self.cell_cm, self.cost_weight)
        return self._graph

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    def cell_of(self, x_cm, y_cm):
        """(iy, ix) integer indices of the cells holding points (x, y); may be off the grid.
        A point far off the map (or not finite) gets an index far off it, not an overflowed
        cast (--goal 1e308,5 warned "invalid value encountered in cast")."""
        return (_index(y_cm, self.origin_cm[1], self.cell_cm),
                _index(x_cm, self.origin_cm[0], self.cell_cm))

    def on_grid(self, x_cm, y_cm):
        """Vectorised: whether the points lie on the grid."""
        iy, ix = self.cell_of(x_cm, y_cm)
        h, w = self.shape
        return (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w)

    def _read(self, grid: np.ndarray, x_cm, y_cm):
        """``grid`` (bool, the grid's shape) at the points; points off the grid count as True."""
        iy, ix = self.cell_of(x_cm, y_cm)
        inside = self.on_grid(x_cm, y_cm)
        flat = np.where(inside, iy * self.shape[1] + ix, 0)
        return ~inside | grid.ravel()[flat]

    def occupied_at(self, x_cm, y_cm):
        """Vectorised c-space test; points off the grid count as occupied."""
        return self._read(self.occupied, x_cm, y_cm)

    def touching_at(self, x_cm, y_cm):
        """Like occupied_at, for the thinner 'body may touch' grid (the start's escape test)."""
        return self._read(self.touching, x_cm, y_cm)

    def flat_index(self, x_cm, y_cm):
        """Row of each point in the padded flat tables (distance_flat, gradient_flat); points
        off the grid read the pad (distance 0, no gradient)."""
        h, w = self.shape
        fx = np.floor((np.asarray(x_cm) - self.origin_cm[0]) / self.cell_cm)
        fy = np.floor((np.asarray(y_cm) - self.origin_cm[1]) / self.cell_cm)
        inside = (fx >= 0) & (fx < w) & (fy >= 0) & (fy < h)
        return np.where(inside, fy * w + fx, h * w).astype(np.intp)

    def _flat_tables(self):
        self._dflat = np.append(self.distance_cm.ravel(), 0.0)
        self._gflat = np.vstack([self.gradient.reshape(-1, 2), np.zeros((1, 2))])

    @property
    def distance_flat(self) -> np.ndarray:
        """distance_cm as one flat array, one pad entry (0) at the end."""
        if not hasattr(self, "_dflat"):
            self._flat_tables()
        return self._dflat

    @property
    def gradient_flat(self) -> np.ndarray:
        """gradient as one (h w + 1, 2) array, one pad row (0, 0) at the end."""
        if not hasattr(self, "_gflat"):
            self._flat_tables()
        return self._gflat

    def distance_at(self, x_cm, y_cm):
        """(clearance d in cm, unit gradient (..., 2)) at points; 0 and (0, 0) off the grid."""
        flat = self.flat_index(x_cm, y_cm)
        return self.distance_flat[flat], self.gradient_flat[flat]

    def centres(self):
        """World coordinates of the cell centres, as two [iy, ix] arrays."""
        h, w = self.shape
        xs = self.origin_cm[0] + (np.arange(w) + 0.5) * self.cell_cm
        ys = self.origin_cm[1] + (np.arange(h) + 0.5) * self.cell_cm
        return np.meshgrid(xs, ys)


def rasterise_obstacles(world: World, cell_cm: float) -> np.ndarray:
    """Grid cells [iy, ix] that contain at least one obstacle pixel (exact, any resolution)."""
    r = world.resolution_cm
    w_cm, h_cm = world.size_cm
    shape = (int(math.ceil(h_cm / cell_cm - 1e-9)), int(math.ceil(w_cm / cell_cm - 1e-9)))
    grid = np.zeros(shape, dtype=bool)
    v, u = np.nonzero(world.obstacle_mask)
    # A pixel covers [u*r, (u+1)*r) x [(H-v-1)*r, (H-v)*r) in map coordinates (origin excluded);
    # mark every cell its square touches, so thin walls never slip between cell centres.
    h_px = world.height_px
    for du in (0.0, 1.0 - 1e-9):
        for dv in (0.0, 1.0 - 1e-9):
            ix = np.floor((u + du) * r / cell_cm).astype(np.intp)
            iy = np.floor((h_px - v - 1 + dv) * r / cell_cm).astype(np.intp)
            ok = (ix < shape[1]) & (iy < shape[0])
            grid[iy[ok], ix[ok]] = True
    return grid


def build_costmap(world: World, params: dict) -> CostMap:
    """Cost falling off radially from obstacles; cells above the threshold are occupied."""
    cell = params["cell_cm"]
    obstacle = rasterise_obstacles(world, cell)
    # Distance from a free cell's centre to the nearest obstacle cell's edge: the centre-to-centre
    # distance less half a cell. The image border counts as an obstacle when the robot must
    # stay in view: pad with a ring of obstacle cells (just outside the map) before the transform.
    if params["border_is_obstacle"]:
        padded = np.pad(~obstacle, 1, constant_values=False)
        dist = distance_transform_edt(padded)[1:-1, 1:-1]
    else:
        dist = distance_transform_edt(~obstacle) if obstacle.any() else np.full(obstacle.shape, np.inf)
    distance_cm = np.maximum(dist * cell - 0.5 * cell, 0.0)
    distance_cm[obstacle] = 0.0
    cost = np.exp(-distance_cm / params["cost_decay_cm"])
    # A point anywhere in a cell is within ~0.91 cell of the cell's distance_cm (half a diagonal
    # to the centre, plus the centre-to-edge approximation), so d >= radius + 1 cell is clear.
    touching = obstacle | (distance_cm < params["robot_radius_cm"] + cell)
    if params["collision_check"] == "chance":
        # The chance constraint decides how close a plan may pass; the cost-to-go only needs
        # the cells the hub may be in at all.
        occupied = touching
    else:
        occupied = obstacle | (distance_cm < inflation_cm(params))
    gy, gx = np.gradient(distance_cm, cell)
    norm = np.hypot(gx, gy)
    unit = norm > 0.5           # on a medial ridge or inside an obstacle the gradient is no direction
    grad = np.zeros(distance_cm.shape + (2,))
    grad[unit, 0] = gx[unit] / norm[unit]
    grad[unit, 1] = gy[unit] / norm[unit]
    return CostMap(cell, world.origin_cm, obstacle, distance_cm, cost, occupied, touching,
                   params["cost_weight"], grad)


# Cell indices beyond this many cells are clamped to it: off every grid by far more than any
# window a caller reads around a cell, and well inside the range of np.intp.
FAR_OFF_CELLS = 2 ** 40


def _index(v_cm, origin_cm: float, cell_cm: float):
    """The cell index of coordinates ``v_cm`` along an axis (FAR_OFF_CELLS bounds it; NaN is
    taken as far off below)."""
    q = np.floor((np.asarray(v_cm, dtype=float) - origin_cm) / cell_cm)
    q = np.clip(np.nan_to_num(q, nan=-FAR_OFF_CELLS), -FAR_OFF_CELLS, FAR_OFF_CELLS)
    return q.astype(np.intp)


def _free_space_graph(occupied: np.ndarray, cost: np.ndarray, cell: float, weight: float):
    """Symmetric sparse graph over free cells, 8-connected; goal-independent, built once."""
    h, w = occupied.shape
    free = ~occupied
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, vals = [], [], []
    for dy, dx, length in _EDGES:
        ya, yb = slice(0, h - dy), slice(dy, h)
        xa, xb = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
        ok = free[ya, xa] & free[yb, xb]
        a, b = idx[ya, xa][ok], idx[yb, xb][ok]
        c = 0.5 * (cost[ya, xa][ok] + cost[yb, xb][ok])
        wts = length * cell * (1.0 + weight * c)
        rows += [a, b]
        cols += [b, a]
        vals += [wts, wts]
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(h * w, h * w))


def cost_to_go(costmap: CostMap, goal_xy, method: str = "fmm", blocked=None) -> np.ndarray:
    """Cost-weighted distance (cm) from every free cell to the goal; inf where unreachable or
    occupied. Raises ValueError when the goal is off the map or its cell is occupied.
    ``blocked``: more cells [iy, ix] that count as occupied (the chance search's band no plan
    can enter, Planner.cost_to_go).

    ``fmm`` (default): the eikonal equation |grad T| = 1 + cost_weight * C solved by fast
    marching (scikit-fmm, second order) from a circle of half a cell around the goal. Its error
    against the exact geodesic is in docs/planner.md; the 8-connected Dijkstra (``dijkstra``,
    kept as the reference of the timing bench) overestimates by its metrication error (5-8 %
    median: it can only move in 45-degree steps).
    """
    occupied = costmap.occupied if blocked is None else costmap.occupied | blocked
    iy, ix = _goal_cell(costmap, goal_xy, occupied)
    if method == "dijkstra":
        if blocked is not None:
            raise ValueError("the Dijkstra reference has no blocked cells")
        h, w = costmap.shape
        d = dijkstra(costmap.graph, directed=True, indices=int(iy * w + ix)).reshape(h, w)
        d[occupied | ~np.isfinite(d)] = np.inf
        return d
    if method != "fmm":
        raise ValueError(f"unknown cost-to-go method {method!r} (fmm or dijkstra)")
    return _travel_cm(costmap, goal_xy, (iy, ix), occupied, costmap.cost_weight * costmap.cost)


def weighted_cost_to_go(costmap: CostMap, goal_xy, extra: np.ndarray) -> np.ndarray:
    """Like ``cost_to_go`` (fast marching) with a cost per cm of 1 + cost_weight * C + extra
    [iy, ix], over every cell that holds no obstacle: the c-space counts as free, so that the
    field leads out of it too (steering's risk-weighted cost-to-go, steer.py)."""
    iy, ix = _goal_cell(costmap, goal_xy, costmap.obstacle, "an obstacle")
    return _travel_cm(costmap, goal_xy, (iy, ix), costmap.obstacle,
                      costmap.cost_weight * costmap.cost + extra)


def _goal_cell(costmap: CostMap, goal_xy, occupied,
               what: str = "the c-space obstacle (closer than the inflation distance to an obstacle)"):
    """The goal's cell (iy, ix); ValueError when it is off the map or in ``occupied`` (``what``)."""
    if not costmap.on_grid(goal_xy[0], goal_xy[1]):
        raise ValueError(f"goal ({goal_xy[0]:.6g}, {goal_xy[1]:.6g}) cm is off the map")
    iy, ix = costmap.cell_of(goal_xy[0], goal_xy[1])
    if occupied[iy, ix]:
        raise ValueError(f"goal ({goal_xy[0]:.1f}, {goal_xy[1]:.1f}) cm lies in {what}")
    return iy, ix


def _travel_cm(costmap: CostMap, goal_xy, goal_cell, occupied, cost_per_cm) -> np.ndarray:
    """Fast marching (scikit-fmm, second order) from a circle of half a cell round the goal:
    the eikonal |grad T| = 1 + cost_per_cm; inf where occupied or unreachable."""
    iy, ix = goal_cell
    xs, ys = costmap.centres()
    r0 = 0.5 * costmap.cell_cm
    phi = np.hypot(xs - goal_xy[0], ys - goal_xy[1]) - r0
    phi[iy, ix] = min(phi[iy, ix], -1e-6)       # the goal's own cell is always inside
    t = skfmm.travel_time(np.ma.MaskedArray(phi, occupied), 1.0 / (1.0 + cost_per_cm),
                          dx=costmap.cell_cm, order=2)
    d = np.ma.filled(t, np.inf).astype(float) + r0
    d[phi <= 0] = np.maximum(phi[phi <= 0] + r0, 0.0)
    d[occupied | ~np.isfinite(d)] = np.inf
    return d


def widest_corridor_cm(costmap: CostMap, start_xy, goal_xy, near_cm: float = 0.0,
                       tol_cm: float = 0.05) -> float:
    """The distance to the nearest obstacle at the narrowest point of the widest corridor
    from start to goal: the largest d for which cells at least d from every obstacle connect
    them (8-connected); cells within ``near_cm`` of either end count as free (a robot beside a
    wall is not asked to be as far from it as the corridor). 0 when nothing connects them.
    Bisection on d, one connected-component labelling (scipy.ndimage.label) a step."""
    h, w = costmap.shape
    ends = []
    for x, y in (start_xy, goal_xy):
        iy, ix = costmap.cell_of(x, y)
        if not (0 <= iy < h and 0 <= ix < w):
            return 0.0
        ends.append((int(iy), int(ix)))
    yy, xx = np.mgrid[0:h, 0:w]
    near = np.zeros((h, w), bool)
    r = near_cm / costmap.cell_cm
    for iy, ix in ends:
        near |= (yy - iy) ** 2 + (xx - ix) ** 2 <= r * r
    inside = ~costmap.obstacle

    def connected(d: float) -> bool:
        lab, _ = label(((costmap.distance_cm >= d) | near) & inside, structure=np.ones((3, 3)))
        a, b = lab[ends[0]], lab[ends[1]]
        return bool(a) and a == b

    lo, hi = 0.0, float(costmap.distance_cm.max())
    if not connected(lo):
        return 0.0
    while hi - lo > tol_cm:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if connected(mid) else (lo, mid)
    return lo
