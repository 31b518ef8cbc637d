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


def test_margin_planners_step_down_to_the_worlds_own(setup):
    _, planners, _ = setup
    d = lambda p: p.params["cost_decay_cm"] * math.log(1 / p.params["occupancy_threshold"])
    margins = [d(p) - d(planners[-1]) for p in planners]
    assert margins == pytest.approx([2.0, 1.5, 1.0, 0.5, 0.0])


def test_margin_planner_keeps_more_clearance(setup):
    world, planners, _ = setup
    margin, base = planners[0], planners[-1]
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
    world, planners, loop = setup
    margin = planners[0]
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


def test_a_pose_in_the_margin_is_planned_from_where_it_is_with_the_margin_it_has(setup):
    """A pose that strayed into the full margin is planned from where it is, first by the
    largest margin it is still outside of (its path keeps that clearance); the planners' escape
    from inside a margin comes next, a projected start (the robot is not there) last."""
    world, planners, loop = setup
    x, y, th = world.start
    px = x
    while not planners[0].costmap.occupied_at(np.array([px]), np.array([y]))[0]:
        px += 0.25
    px += 0.5                                     # 0.5 cm inside the 2 cm margin
    pose = (px, y, th)
    attempts = list(loop._attempts(pose))
    first_planner, first_start = attempts[0]
    assert first_start == pose
    assert first_planner is not planners[0]
    assert not first_planner.costmap.occupied_at(np.array([px]), np.array([y]))[0]
    assert planners.index(first_planner) <= 2       # the 1.5 or 1 cm margin, not the world's own
    n = len(planners)
    assert all(s == pose for _, s in attempts[:n])  # every planner from the measured pose first
    assert attempts[n - 1][0] is planners[0]        # the escapes (here: the 2 cm one) after
    assert attempts[-1][1] != pose                  # projected: the last resort
    plan = first_planner.plan(start=pose)
    assert plan.start[:2] == (px, y) and plan.steps


def test_clearance_guard_trips_near_an_obstacle_only_when_closer_than_the_plan_began(setup):
    world, planners, loop = setup
    x, y, th = world.start
    p = planners[-1].params
    limit = p["robot_radius_cm"] + p["cell_cm"] + loop.cfg.guard_cm
    # Walk right from the start until the centre is just inside the guard's distance.
    px = x
    while loop._clearance((px, y)) >= limit - 0.2:
        px += 0.1
    near = (px, y, th)
    d = loop._clearance(near)
    assert d < limit
    loop.s.last_pose = near
    loop.s.plan_clearance_cm = 18.0          # the plan began well clear: the robot strayed in
    assert loop._guard_tripped() == pytest.approx(d)
    loop.s.plan_clearance_cm = d + 0.2       # the plan began about as close: no replan loop
    assert loop._guard_tripped() is None
    loop.s.last_pose = world.start           # far from everything
    loop.s.plan_clearance_cm = 18.0
    assert loop._guard_tripped() is None
