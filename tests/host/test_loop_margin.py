"""The loop's planning margin and where it starts a plan when the measured pose strayed."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from terresoro import gaitlib
from terresoro.localize.robot import load_robot
from terresoro.loop.closed_loop import ClosedLoop
from terresoro.loop.session import SIM_LIBRARY, make_planners
from terresoro.plan.world import load_world


@pytest.fixture(scope="module")
def setup():
    world = load_world("worlds/world1.yaml")
    library = gaitlib.load_library(SIM_LIBRARY)
    planners = make_planners(world, library, 2.0)
    loop = ClosedLoop(SimpleNamespace(px_per_cm=1 / world.resolution_cm), world, library,
                      load_robot(None), planner=planners)
    return world, planners, loop


def test_margin_planner_keeps_more_clearance(setup):
    world, (margin, base), _ = setup
    assert margin.params["occupancy_threshold"] < base.params["occupancy_threshold"]
    d = lambda p: p.params["cost_decay_cm"] * math.log(1 / p.params["occupancy_threshold"])
    assert d(margin) == pytest.approx(d(base) + 2.0)
    # Every point the world's planner calls occupied, the margin planner does too, and more.
    xs, ys = np.meshgrid(np.arange(5, 200, 1.0), np.arange(5, 110, 1.0))
    occ_m = margin.costmap.occupied_at(xs.ravel(), ys.ravel())
    occ_b = base.costmap.occupied_at(xs.ravel(), ys.ravel())
    assert (occ_m | ~occ_b).all() and occ_m.sum() > occ_b.sum()


def test_free_pose_is_kept(setup):
    world, _, loop = setup
    assert loop._free_start(world.start) == tuple(world.start)


def test_pose_in_the_margin_moves_to_the_nearest_free_point(setup):
    world, (margin, base), loop = setup
    x, y, th = world.start
    # Walk right from the start until the margin planner calls the centre occupied.
    px = x
    while not margin.costmap.occupied_at(np.array([px]), np.array([y]))[0]:
        px += 0.25
    px += 0.5
    free = loop._free_start((px, y, th))
    assert free is not None and free[2] == th
    assert not margin.costmap.occupied_at(np.array([free[0]]), np.array([free[1]]))[0]
    assert 0 < math.hypot(free[0] - px, free[1] - y) <= 1.0


def test_pose_deep_in_an_obstacle_has_no_start(setup):
    world, _, loop = setup
    ys, xs = np.nonzero(world.obstacle_mask[:, :700])
    cx = (xs.mean() + 0.5) * world.resolution_cm
    cy = world.size_cm[1] - (ys.mean() + 0.5) * world.resolution_cm
    assert loop._free_start((cx, cy, 0.0)) is None


def test_a_pose_in_the_margin_is_planned_from_where_it_is(setup):
    """The planner's escape handles a start inside its margin: the loop plans from the measured
    pose, not from a projected point the robot is not at (that offset made World 2's contacts)."""
    world, (margin, base), loop = setup
    x, y, th = world.start
    px = x
    while not margin.costmap.occupied_at(np.array([px]), np.array([y]))[0]:
        px += 0.25
    px += 0.5                                     # inside the margin, body still clear
    attempts = list(loop._attempts((px, y, th)))
    assert [(p, s) for p, s in attempts[:2]] == [(margin, (px, y, th)), (base, (px, y, th))]
    assert len(attempts) == 4 and attempts[2][1] != (px, y, th)   # projected: the last resort
    plan = margin.plan(start=(px, y, th))
    assert plan.start[:2] == (px, y) and plan.steps
