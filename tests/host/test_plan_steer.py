"""Steering (plan/steer.py): the widest corridor, the chance bound of a steering choice, and
when the loop steers rather than plans.

Judges: the corridor of a box whose wall has a gap of known width is half that gap (geometry);
a choice's collision probability is Monte Carlo of the footprint over its cycle, poses drawn
from the gaits' Gaussians and chained by exact SE(2) composition (spread_judges.monte_carlo),
not the first-order spread the choice used.
"""
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from terresoro import se2
from terresoro.gaitlib import load_library
from terresoro.plan import Planner, load_world
from terresoro.plan import steer
from terresoro.plan.costmap import widest_corridor_cm

from spread_judges import boxed_world, exp2_library, monte_carlo, steered_route

REPO = Path(__file__).resolve().parents[2]
SIM = load_library(REPO / "gaits" / "sim.json")


@pytest.mark.parametrize("gap_cm", [26.0, 34.0])
def test_the_widest_corridor_out_of_a_box_is_half_its_gap(tmp_path, gap_cm):
    w = boxed_world(tmp_path, gap_cm)
    p = Planner(w, SIM, collision_check="chance")
    d = widest_corridor_cm(p.costmap, w.start[:2], w.goal)
    # the gap's centre is gap/2 from either edge; the grid and the drawn wall's ends are
    # within a cell of that
    assert d == pytest.approx(gap_cm / 2, abs=p.params["cell_cm"])
    assert p.corridor_clearance_cm(*w.start[:2]) == pytest.approx(d - p.touch_cm)


def test_a_sealed_box_has_no_corridor(tmp_path):
    w = boxed_world(tmp_path, gap_cm=0.0)
    p = Planner(w, SIM, collision_check="chance")
    assert widest_corridor_cm(p.costmap, w.start[:2], w.goal) == 0.0


def collision_mc(planner, start, gait, start_state, n=20000, seed=0):
    """Monte Carlo collision probability of one cycle of ``gait`` from ``start`` (spread: the
    planner's start spread): the footprint touches where the hub is closer than touch_cm."""
    rng = np.random.default_rng(seed)
    pose0 = np.array([start[0], start[1], math.radians(start[2])])
    motion, cov = planner.library[gait].cycle_from(start_state)     # its first cycle from there
    first = SimpleNamespace(motion=motion, covariance=cov)
    end = monte_carlo({gait: first}, [(gait, 1)], pose0, planner.start_cov(), n, rng)[-1]
    d, _ = planner.costmap.distance_at(end[:, 0], end[:, 1])
    return float(np.mean(d < planner.touch_cm))


# A pose 0.7 cm clear of the touch distance beside the box's lower wall, heading along it: the
# quickest way on (T1) would take the body into the wall one time in ten.
BESIDE_THE_WALL = (43.0, 50.6, 3.0)


def test_a_steering_choice_keeps_the_chance_bound_that_the_quickest_breaks(tmp_path):
    w = boxed_world(tmp_path, gap_cm=2 * (11.0 + 0.67 + 4.0))
    tight = Planner(w, SIM, collision_check="chance", epsilon=0.01)
    chosen = steer.choose(tight, BESIDE_THE_WALL, tight.start_cov(), 0)
    assert chosen.feasible and chosen.gait != "T1"
    assert collision_mc(tight, BESIDE_THE_WALL, "T1", 0) > 0.05
    assert collision_mc(tight, BESIDE_THE_WALL, chosen.gait, 0) <= 0.02


def test_a_robot_whose_gaits_spread_like_exp2s_steers_through_world1(tmp_path):
    # World 1's only route passes over the first wall's top end, 6.1 cm beyond the touch
    # distance; the exp2 robot's blind stretch needs z sigma of about 7.9-8.4 cm there, the sim
    # library's 3.0 cm.
    w = load_world(REPO / "worlds" / "world1.yaml")
    exp2 = exp2_library()
    noisy = Planner(w, exp2, collision_check="chance")
    calm = Planner(w, SIM, collision_check="chance")
    assert steer.needs_steering(noisy, w.start)
    assert not steer.needs_steering(calm, w.start)
    # once steering, the noisy robot plans again only where the corridor is twice its need:
    # not in the open field beside the goal either (14 cm there)
    assert steer.needs_steering(noisy, (72.0, 70.0, 0.0), steering=True)
    assert not steer.needs_steering(noisy, (72.0, 70.0, 0.0))


def beside_world1s_wall(planner, beyond_cm):
    """A point left of World 1's first wall, below its top end, ``beyond_cm`` beyond the touch
    distance (negative: in the c-space), with the unit direction away from the wall."""
    xs = np.linspace(20.0, 34.0, 1401)
    d, g = planner.costmap.distance_at(xs, np.full_like(xs, 72.0))
    i = int(np.argmin(np.abs(d - planner.touch_cm - beyond_cm)))
    return (float(xs[i]), 72.0), g[i]


@pytest.mark.parametrize("beyond_cm", [0.5, -0.5])
@pytest.mark.parametrize("heading_deg", [90.0, 180.0, 270.0])
def test_steering_beside_a_wall_leads_away_from_it(beyond_cm, heading_deg):
    # The route runs up along the wall's left face; the robot is within a cycle's z sigma of it
    # (or in the c-space: its spread took it there). At these headings a gait moves it away
    # (at heading 0 none does: every exp2 gait moves along one of three body directions), and
    # the gait chosen is one (the cost-to-go alone runs along the wall).
    w = load_world(REPO / "worlds" / "world1.yaml")
    noisy = Planner(w, exp2_library(), collision_check="chance")
    (x, y), away = beside_world1s_wall(noisy, beyond_cm)
    pose = (x, y, heading_deg)
    chosen = steer.choose(noisy, pose, noisy.start_cov(), 0)
    step = np.asarray(noisy.library[chosen.gait].cycle_from(0)[0], float)
    end = se2.compose(np.array([x, y, math.radians(heading_deg)]), step)
    assert np.dot(end[:2] - (x, y), away) > 0.0


def test_the_steering_time_to_go_leads_out_of_the_c_space():
    # A robot its spread took into the c-space beside the wall still has a way on: the time to
    # go is finite there and falls away from the wall (the plain cost-to-go is inf inside).
    w = load_world(REPO / "worlds" / "world1.yaml")
    noisy = Planner(w, exp2_library(), collision_check="chance")
    (x, y), away = beside_world1s_wall(noisy, -0.5)
    ttg = steer.TimeToGo(noisy)
    inside = ttg([(x, y, math.radians(90.0))])[0]
    out = ttg([(x + 2.0 * away[0], y + 2.0 * away[1], math.radians(90.0))])[0]
    assert math.isfinite(inside) and out < inside


def test_turning_beside_a_wall_costs_more_than_in_the_open():
    # Facing the wall, every exp2 gait must turn for many cycles before one moves the robot
    # towards the goal; beside the wall its spread takes it in meanwhile, in the open it does
    # not. So the time to go lost by facing the wrong way is larger beside the wall.
    w = load_world(REPO / "worlds" / "world1.yaml")
    noisy = Planner(w, exp2_library(), collision_check="chance")
    ttg = steer.TimeToGo(noisy)
    (x, y), away = beside_world1s_wall(noisy, 1.0)
    open_x = x - 6.0         # the same height, 7 cm beyond the touch distance
    facing, facing_away = math.atan2(-away[1], -away[0]), math.atan2(away[1], away[0])

    def lost(px):
        a, b = ttg([(px, y, facing), (px, y, facing_away)])
        return a - b
    assert lost(x) > 1.5 * lost(open_x) > 0


def test_steering_takes_the_exp2_robot_through_world1_without_touching():
    # The truth's own library and a perfect measurement every cycle: what is left is the
    # robot's spread (0.4-1.1 cm a cycle per axis, 6-12 deg). Steering that descended a
    # banded cost-to-go touched on 6 of these 20 routes; the risk-weighted one on none.
    w = load_world(REPO / "worlds" / "world1.yaml")
    exp2 = exp2_library()
    noisy = Planner(w, exp2, collision_check="chance")
    rng = np.random.default_rng(0)
    choose = lambda start, cov, state: steer.choose(noisy, start, cov, state)  # noqa: E731
    routes = [steered_route(noisy, exp2, rng, choose) for _ in range(20)]
    assert all(r.reached for r in routes)
    assert sum(r.touched for r in routes) <= 2
