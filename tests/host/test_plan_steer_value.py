"""Steering by value (plan/steer_value.py): the transition kernels, the solve, and the choices
and routes it gives.

Judges: a kernel's moments against the gait's Gaussian turned to the heading (exact rotation
of mean and covariance, not the draws the kernel was made of); a cold solve and a warm one of
the same library must agree (the warm start must not change the answer); routes of the exp2
robot through World 1 drawn from the gaits' Gaussians and chained by exact SE(2) composition
(spread_judges.steered_route), not the grid the value was solved on.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from terresoro import se2
from terresoro.gaitlib import load_library
from terresoro.plan import Planner, load_world
from terresoro.plan.spread import to_rad_cov
from terresoro.plan.steer_value import (HEADING_BINS, TOUCH_COST_S, VALUE_CELL_CM, SteeringValue,
                                        transition_kernels)

from spread_judges import exp2_library, steered_route

REPO = Path(__file__).resolve().parents[2]
SIM = load_library(REPO / "gaits" / "sim.json")


@pytest.fixture(scope="module")
def world1_exp2():
    w = load_world(REPO / "worlds" / "world1.yaml")
    exp2 = exp2_library()
    planner = Planner(w, exp2, collision_check="chance")
    return planner, exp2, SteeringValue(planner)


@pytest.mark.parametrize("k", [0, 9, 23])
def test_a_transition_kernel_has_the_moments_of_its_gait_turned_to_the_heading(k):
    exp2 = exp2_library()
    kernels = transition_kernels(exp2)
    dth = 2 * math.pi / HEADING_BINS
    c, s = math.cos(k * dth), math.sin(k * dth)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    scale = np.diag([1 / VALUE_CELL_CM, 1 / VALUE_CELL_CM, 1 / dth])
    for g, per in zip(exp2.gaits, kernels):
        off, w = per[k]
        assert w.sum() == pytest.approx(1.0)
        mean = scale @ rot @ np.asarray(g.motion, float)
        cov = scale @ rot @ to_rad_cov(g.covariance) @ rot.T @ scale
        got = w @ off
        # the draws' sampling error (4000 of them) bounds the difference; the splat's own
        # variance (about 1/6 cell^2 an axis: 17-190 % of these gaits') is compensated, and
        # an axis narrower than the splat's worst (1/4 cell^2) keeps at most that
        assert np.allclose(got, mean, atol=4 * np.sqrt(np.diag(cov) / 4000) + 0.01)
        got_var, want = np.diag((off - got).T @ ((off - got) * w[:, None])), np.diag(cov)
        wide = want > 0.25
        assert np.allclose(got_var[wide], want[wide], rtol=0.1)
        assert np.all(got_var[~wide] <= 0.25 * 1.1)


def test_a_dearer_touch_raises_the_value_everywhere_and_prices_the_walls_at_it(world1_exp2):
    # Judge: an expected cost is monotone in its terminal costs (the same policies, each
    # paying more where it touches), so no state may become cheaper, and a start whose routes
    # touch with any chance must become dearer. A price not taken through (the constant kept
    # somewhere) fails the walls' or the off-grid value, or leaves the start's where it was.
    planner, _, cheap = world1_exp2
    dear = SteeringValue(planner, warm=cheap, touch_cost_s=2 * TOUCH_COST_S)
    p = cheap.pad
    inner = (slice(p, p + cheap.ny), slice(p, p + cheap.nx))
    free = ~cheap.touch
    assert np.all(dear.values[inner][cheap.touch] == 2 * TOUCH_COST_S)
    assert np.all(dear.values[inner][free] >= cheap.values[inner][free] - 1.0)   # s: solved to 0.05
    x, y, theta = planner.world.start
    start = np.array([[x, y, math.radians(theta)]])
    assert dear(start)[0] > cheap(start)[0] + 5.0
    assert dear(np.array([[-1e3, -1e3, 0.0]]))[0] == 2 * TOUCH_COST_S

def test_a_warm_solve_of_the_same_gaits_gives_the_cold_solves_value(world1_exp2):
    planner, _, cold = world1_exp2
    warm = SteeringValue(planner, warm=cold)
    assert warm.improvements < cold.improvements
    free = ~cold.touch
    p = cold.pad
    a = cold.values[p:p + cold.ny, p:p + cold.nx][free]
    b = warm.values[p:p + warm.ny, p:p + warm.nx][free]
    assert np.abs(a - b).max() < 1.0          # s, against values of 0-2000


def test_the_value_falls_towards_the_goal_and_is_the_touch_cost_in_a_wall(world1_exp2):
    planner, _, value = world1_exp2
    w = planner.world
    th = math.radians(90.0)
    start, near = value([(w.start[0], w.start[1], th)])[0], value([(w.goal[0] - 5.0, w.goal[1], th)])[0]
    assert 0 < near < start < 2000.0
    # inside the first wall (x 36-38 cm at y 40 cm)
    assert value([(37.0, 40.0, th)])[0] == pytest.approx(2000.0)


@pytest.mark.parametrize("heading_deg", [90.0, 180.0, 270.0])
def test_steering_by_value_beside_a_wall_leads_away_from_it(world1_exp2, heading_deg):
    # as test_plan_steer's test of the field: within a cycle's z sigma of the wall's left face
    planner, exp2, value = world1_exp2
    xs = np.linspace(20.0, 34.0, 1401)
    d, g = planner.costmap.distance_at(xs, np.full_like(xs, 72.0))
    i = int(np.argmin(np.abs(d - planner.touch_cm - 0.5)))
    x, y, away = float(xs[i]), 72.0, g[i]
    chosen = value.choose((x, y, heading_deg), planner.start_cov(), 0)
    step = np.asarray(exp2[chosen.gait].cycle_from(0)[0], float)
    end = se2.compose(np.array([x, y, math.radians(heading_deg)]), step)
    assert np.dot(end[:2] - (x, y), away) > 0.0


def test_steering_by_value_takes_the_exp2_robot_through_world1_as_the_loop_chooses(world1_exp2):
    # The truth's own library, a perfect measurement, each choice one cycle ahead from the
    # predicted pose as the loop makes it. steer.choose (the field and the turning charge)
    # touched on 3 of these 25 routes (8 of 100 over five generator seeds); by value on none.
    planner, exp2, value = world1_exp2
    rng = np.random.default_rng(0)
    routes = [steered_route(planner, exp2, rng, value.choose, as_the_loop=True) for _ in range(25)]
    assert all(r.reached for r in routes)
    assert sum(r.touched for r in routes) <= 1
