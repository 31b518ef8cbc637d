"""Property test: on random worlds, every plan the planner returns is collision-free.

The worlds are random rectangles (and a few discs) in a 120 x 90 cm arena at 0.4 cm per pixel,
with a random start and goal where the robot's body fits. The checker is independent of the
planner and of the checker in test_plan_search.py: it re-derives the path from the plan's steps
and the gait library (constant-twist arcs, 32 points per cycle) and measures, with a k-d tree
over the obstacle pixels' centres, the true distance from every point to every obstacle pixel
and to the arena's edge. A plan passes if the body (robot_radius_cm) clears all of them.

A PlanningError is an allowed answer (a goal may be walled off; greedy may get stuck) but must
say why; hypothesis' filter health check fails the test if almost no example yields a plan.
"""
import math

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from terresoro.gaitlib import load_library
from terresoro.plan import Planner, PlanningError
from terresoro.plan.world import parse_world

LIB = load_library()
RES_CM = 0.4
W_PX, H_PX = 300, 225          # 120 x 90 cm
RADIUS_CM = 11.0
PLANNER = dict(robot_radius_cm=RADIUS_CM, cost_decay_cm=10.0, occupancy_threshold=0.30,
               cell_cm=0.67, cost_weight=1.0, max_translation_cycles=10,
               border_is_obstacle=True, search="complete", objective="cycles")


def _image(rects, discs):
    img = np.full((H_PX, W_PX), 255, np.uint8)
    for x, y, w, h in rects:
        img[y:y + h, x:x + w] = 0
    yy, xx = np.mgrid[0:H_PX, 0:W_PX]
    for x, y, r in discs:
        img[(xx - x) ** 2 + (yy - y) ** 2 <= r * r] = 0
    return img


class Obstacles:
    """Exact distance (cm) from points to the nearest obstacle pixel or the arena's edge."""

    def __init__(self, img):
        v, u = np.nonzero(img < 128)
        # pixel centres in world cm (row 0 is the top of the image, y grows upwards)
        self.xy = np.column_stack([(u + 0.5) * RES_CM, (H_PX - v - 0.5) * RES_CM])
        self.tree = cKDTree(self.xy) if len(self.xy) else None

    def clearance(self, pts):
        w_cm, h_cm = W_PX * RES_CM, H_PX * RES_CM
        edge = np.minimum.reduce([pts[:, 0], pts[:, 1], w_cm - pts[:, 0], h_cm - pts[:, 1]])
        if self.tree is None:
            return edge
        d, _ = self.tree.query(pts)
        # a point's distance to a pixel square is at least that to its centre less half its diagonal
        return np.minimum(edge, d - RES_CM * math.sqrt(0.5))


def _se2(p, m, f):
    """Pose p moved by fraction f of the constant-twist motion m = (dx, dy, dtheta)."""
    dx, dy, dth = m
    if abs(dth) < 1e-12:
        lx, ly, lt = f * dx, f * dy, 0.0
    else:
        # body velocity of the arc that ends at (dx, dy, dth), integrated for fraction f
        a, b = math.sin(dth) / dth, (1 - math.cos(dth)) / dth
        det = a * a + b * b
        vx, vy = (a * dx + b * dy) / det, (-b * dx + a * dy) / det
        lt = f * dth
        a2, b2 = math.sin(lt) / lt, (1 - math.cos(lt)) / lt
        lx, ly = f * (a2 * vx - b2 * vy), f * (b2 * vx + a2 * vy)
    c, s = math.cos(p[2]), math.sin(p[2])
    return (p[0] + c * lx - s * ly, p[1] + s * lx + c * ly, p[2] + lt)


def swept_points(plan, per_cycle=32):
    pose = (plan.start[0], plan.start[1], math.radians(plan.start[2]))
    pts = [pose[:2]]
    for step in plan.steps:
        g = LIB[step.gait]
        m = (g.dx_cm, g.dy_cm, math.radians(g.dtheta_deg))
        for _ in range(step.cycles):
            pts += [_se2(pose, m, k / per_cycle)[:2] for k in range(1, per_cycle + 1)]
            pose = _se2(pose, m, 1.0)
    return np.array(pts), pose


rect = st.tuples(st.integers(0, W_PX - 10), st.integers(0, H_PX - 10),
                 st.integers(8, 90), st.integers(8, 90))
disc = st.tuples(st.integers(0, W_PX), st.integers(0, H_PX), st.integers(5, 25))
spot = st.tuples(st.floats(14, 106), st.floats(14, 76))


@settings(max_examples=40, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(rect, max_size=5), st.lists(disc, max_size=2), spot, spot,
       st.floats(-180, 180), st.sampled_from(["complete", "greedy"]))
def test_plans_on_random_worlds_are_collision_free(rects, discs, start, goal, theta, search):
    img = _image(rects, discs)
    obstacles = Obstacles(img)
    ends = np.array([start, goal])
    # the task must be posed where the body fits, with a margin for the c-space rule
    assume(obstacles.clearance(ends).min() > 13.0)
    assume(math.dist(start, goal) > 5.0)
    doc = dict(image="random.png", resolution=RES_CM / 100, origin=[0.0, 0.0, 0.0],
               negate=0, occupied_thresh=0.65, free_thresh=0.196,
               start=dict(x_cm=start[0], y_cm=start[1], theta_deg=theta),
               goal=dict(x_cm=goal[0], y_cm=goal[1]), goal_radius_cm=3.0, planner=PLANNER)
    world = parse_world(doc, "random.yaml", image=img)
    try:
        plan = Planner(world, LIB).plan(search=search)
    except PlanningError as exc:
        assert str(exc), "a PlanningError must say why"
        assume(False)
        return
    pts, end = swept_points(plan)
    clear = obstacles.clearance(pts)
    worst = int(np.argmin(clear))
    assert clear[worst] >= RADIUS_CM, (
        f"body within {clear[worst]:.2f} cm of an obstacle at ({pts[worst, 0]:.1f},"
        f" {pts[worst, 1]:.1f}) cm; rects={rects} discs={discs}")
    assert math.dist(end[:2], goal) <= plan.goal_radius_cm + 1e-6
