"""Steering by value (plan/steer_value.py): the transition kernels, the solve, and the choices
and routes it gives.

Judges: a kernel's moments against the gait's Gaussian turned to the heading (exact rotation
of mean and covariance, not the draws the kernel was made of); a cold solve and a warm one of
the same library must agree (the warm start must not change the answer); routes of the exp2
robot through World 1 drawn from the gaits' Gaussians and chained by exact SE(2) composition
(spread_judges.steered_route), not the grid the value was solved on.
"""
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from terresoro import se2
from terresoro.gaitlib import EntryMotion, load_library
from terresoro.plan import Planner, load_world, steer
from terresoro.plan.spread import to_rad_cov
from terresoro.plan.steer_value import (HEADING_BINS, TOUCH_COST_S, VALUE_CELL_CM, SteeringValue,
                                        transition_kernels)

from spread_judges import boxed_world, exp2_library, steered_route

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


def test_a_warm_solve_of_the_same_gaits_gives_the_cold_solves_value(world1_exp2):
    planner, _, cold = world1_exp2
    warm = SteeringValue(planner, warm=cold)
    assert warm.improvements < cold.improvements
    free = ~cold.touch
    p = cold.pad
    a = cold.values[:, p:p + cold.ny, p:p + cold.nx][:, free]
    b = warm.values[:, p:p + warm.ny, p:p + warm.nx][:, free]
    assert np.abs(a - b).max() < 1.0          # s, against values of 0-TOUCH_COST_S


def test_a_warm_start_is_taken_from_a_value_solved_with_a_wider_pad(world1_exp2):
    # exp2's kernels reach 4 cells (pad 4); at half their spread 3. Taking the previous value
    # by its padded shape dropped the warm start without a word: 22 improvements, the cold
    # solve's count, where the warm start takes 20.
    planner, exp2, wide = world1_exp2
    narrow = replace(exp2, gaits=tuple(replace(g, covariance=np.asarray(g.covariance) * 0.5)
                                       for g in exp2.gaits))
    narrow_planner = Planner(planner.world, narrow, collision_check="chance")
    cold = SteeringValue(narrow_planner)
    warm = SteeringValue(narrow_planner, warm=wide)
    assert (wide.pad, warm.pad) == (4, 3)
    assert warm.improvements < cold.improvements
    free = ~cold.touch
    a = cold.values[:, cold.pad:cold.pad + cold.ny, cold.pad:cold.pad + cold.nx][:, free]
    b = warm.values[:, warm.pad:warm.pad + warm.ny, warm.pad:warm.pad + warm.nx][:, free]
    assert np.abs(a - b).max() < 1.0


def test_the_value_prices_gaits_that_move_only_as_their_first_cycle_after_a_switch(tmp_path):
    # R moves the robot 2 cm straight ahead only when entered from rest (after a T gait), T1
    # only when entered from R's last state; in a cycle of its own R turns on the spot and T1
    # stands still; T2..T4 never move. Only R, T1, R, T1, ... gets anywhere: 4 cm in R's and T1's periods (2.25 + 1.35 s),
    # so a goal circle 47 cm ahead is 0.9 s/cm x 47 cm away. A value of the gaits' own cycles
    # alone sees a robot that cannot move.
    doc = yaml.safe_load((REPO / "worlds" / "open.yaml").read_text())
    doc.update(image=str(REPO / "worlds" / "open.png"), start={"x_cm": 40.0, "y_cm": 57.0, "theta_deg": 0.0},
               goal={"x_cm": 90.0, "y_cm": 57.0}, goal_radius_cm=3.0)
    (tmp_path / "ahead.yaml").write_text(yaml.safe_dump(doc))
    world = load_world(tmp_path / "ahead.yaml")
    still = np.diag([0.01, 0.01, 0.1])

    def ahead(state):
        return {state: EntryMotion(state, 2.0, 0.0, 0.0, still)}
    gaits = tuple(replace(g, dx_cm=0.0, dy_cm=0.0, dtheta_deg=10.0 if g.name == "R" else 0.0,
                          covariance=still,
                          entries=ahead(0) if g.name == "R" else ahead(13) if g.name == "T1" else {})
                  for g in SIM.gaits)      # (the planner wants a rotation that turns)
    assert (SIM["R"].states[-1], SIM["T1"].states[-1]) == (13, 0)
    planner = Planner(world, replace(SIM, gaits=gaits), collision_check="chance")
    value = SteeringValue(planner)
    pose = (40.0, 57.0, 0.0)
    want = (2.25 + 1.35) / 4.0 * 47.0
    assert value([pose], 0)[0] == pytest.approx(want, abs=4.0)
    assert value([pose], 13)[0] == pytest.approx(want, abs=4.0)
    cov = np.diag([0.01, 0.01, 1e-4])
    assert value.choose((40.0, 57.0, 0.0), cov, 0).gait == "R"
    assert value.choose((40.0, 57.0, 0.0), cov, 13).gait == "T1"


def test_the_value_falls_towards_the_goal_and_is_the_touch_cost_in_a_wall(world1_exp2):
    planner, _, value = world1_exp2
    w = planner.world
    th = math.radians(90.0)
    start, near = value([(w.start[0], w.start[1], th)])[0], value([(w.goal[0] - 5.0, w.goal[1], th)])[0]
    assert 0 < near < start < TOUCH_COST_S
    # inside the first wall (x 36-38 cm at y 40 cm)
    assert value([(37.0, 40.0, th)])[0] == pytest.approx(TOUCH_COST_S)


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
    assert all(reached for reached, _ in routes)
    assert sum(touched for _, touched in routes) <= 1
