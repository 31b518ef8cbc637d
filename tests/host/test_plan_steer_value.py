"""Steering by value (plan/steer_value.py): the transition kernels, the solve, and the choices
and routes it gives.

Judges: a kernel's moments against the gait's Gaussian turned to the heading (exact rotation
of mean and covariance, not the draws the kernel was made of); a cold solve and a warm one of
the same library must agree (the warm start must not change the answer); routes of the exp2
robot through World 1 drawn transition by transition from its primitives and judged by its
footprint, as the simulator judges them (spread_judges.primitive_route), not the grid the
value was solved on; the touches inside a cycle against the planner's distance field.
"""
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from terresoro import se2
from terresoro.gaitlib import Transition, load_library
from terresoro.plan import Planner, load_world
from terresoro.localize.robot import load_robot
from terresoro.plan.spread import to_rad_cov
from terresoro.plan.steer_value import (DEEP_TOUCHES, HEADING_BINS, TOUCH_COST_S, VALUE_CELL_CM,
                                        SteeringValue, transition_kernels)
from terresoro.primitives import learn, read_many
from terresoro.sim.collision import CollisionChecker
from terresoro.sim.motion import TruthModel

from spread_judges import exp2_library, primitive_route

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
    # Judge: an expected cost is monotone in the costs it sums (the same policies, each paying
    # more where it touches), so no state may become cheaper, and a start whose routes touch
    # with any chance must become dearer. A price not taken through (the constant kept
    # somewhere) fails the walls' or the off-grid value, or leaves the start's where it was.
    planner, _, cheap = world1_exp2
    dear = SteeringValue(planner, warm=cheap, touch_cost_s=2 * TOUCH_COST_S)
    p = cheap.pad
    inner = (slice(p, p + cheap.ny), slice(p, p + cheap.nx))
    free, band = ~cheap.touch, cheap.touch & ~cheap.deep
    assert np.all(dear.values[inner][cheap.touch] == 2 * TOUCH_COST_S)
    assert np.all(dear.values[inner][free] >= cheap.values[inner][free] - 1.0)   # s: solved to 0.05
    assert np.all(dear.escape[inner][band] >= cheap.escape[inner][band] - 1.0)
    assert np.all(dear.escape[inner][cheap.deep] == 2 * DEEP_TOUCHES * TOUCH_COST_S)
    x, y, theta = planner.world.start
    start = np.array([[x, y, math.radians(theta)]])
    assert dear(start)[0] > cheap(start)[0] + 5.0
    off_grid = np.array([[-1e3, -1e3, 0.0]])
    assert dear(off_grid)[0] == 2 * TOUCH_COST_S
    assert dear(off_grid, escape=True)[0] == 2 * DEEP_TOUCHES * TOUCH_COST_S


def test_a_warm_solve_of_the_same_gaits_gives_the_cold_solves_value(world1_exp2):
    planner, _, cold = world1_exp2
    warm = SteeringValue(planner, warm=cold)
    assert warm.improvements < cold.improvements
    assert warm.escape_improvements < cold.escape_improvements
    p = cold.pad
    inner = (slice(p, p + cold.ny), slice(p, p + cold.nx))
    free, band = ~cold.touch, cold.touch & ~cold.deep
    assert np.abs(cold.values[inner][free] - warm.values[inner][free]).max() < 1.0   # s, of 0-2000
    assert np.abs(cold.escape[inner][band] - warm.escape[inner][band]).max() < 1.0


def test_the_value_falls_towards_the_goal_and_is_the_touch_cost_in_a_wall(world1_exp2):
    planner, _, value = world1_exp2
    w = planner.world
    th = math.radians(90.0)
    start, near = value([(w.start[0], w.start[1], th)])[0], value([(w.goal[0] - 5.0, w.goal[1], th)])[0]
    assert 0 < near < start < TOUCH_COST_S
    # inside the first wall (x 42-47 cm at y 45 cm, by the planner's distance)
    assert planner.clearance_cm(44.0, 45.0) == 0.0
    assert value([(44.0, 45.0, th)])[0] == pytest.approx(TOUCH_COST_S)
    assert value([(44.0, 45.0, th)], escape=True)[0] == pytest.approx(DEEP_TOUCHES * TOUCH_COST_S)


def _touching_spots(planner, depth_cm):
    """Hub positions depth_cm inside the touch distance: off World 1's left border (y 70 cm)
    and off the first wall's left face (y 45 cm), by the planner's own distance."""
    spots = []
    for xs, y in [(np.linspace(2.0, 25.0, 2301), 70.0), (np.linspace(22.0, 40.0, 1801), 45.0)]:
        clear = np.array([planner.clearance_cm(x, y) for x in xs])
        spots.append((float(xs[np.argmin(np.abs(clear - (planner.touch_cm - depth_cm)))]), y))
    return spots


def test_escaping_costs_a_touch_and_more_the_deeper_the_touch(world1_exp2):
    # Judge: every pose the body touches in costs a touch, and a deeper one is further from
    # the way out (the gaits move the robot 0.2-1.1 cm a cycle), so at each heading the escape
    # value rises with depth. V's touches, absorbing at their price (all steering had before
    # the fifteenth session), give every depth the same value and fail the second assertion.
    planner, _, value = world1_exp2
    for heading_deg in (0.0, 90.0, 180.0, 270.0):
        th = math.radians(heading_deg)
        for near, far in zip(_touching_spots(planner, 1.0), _touching_spots(planner, 4.0)):
            shallow, deep = value([(*near, th)], escape=True)[0], value([(*far, th)], escape=True)[0]
            assert shallow > TOUCH_COST_S
            assert deep > shallow + TOUCH_COST_S / 2


def _cycles_to_leave_contact(planner, library, value, pose, rng, most=60):
    """Cycles until the hub is at the touch distance or beyond, steering by value from the
    true pose each cycle; each cycle a draw of the chosen gait's Gaussian chained by exact SE(2)
    composition (the judge of steered_route); ``most`` if it never leaves."""
    state = 0
    for n in range(most):
        if planner.clearance_cm(pose[0], pose[1]) >= planner.touch_cm:
            return n
        g = library[value.choose((pose[0], pose[1], math.degrees(pose[2])), planner.start_cov(),
                                 state).gait]
        motion, cov = g.cycle_from(state)
        pose = se2.compose(pose, rng.multivariate_normal(np.asarray(motion), to_rad_cov(cov)))
        state = g.states[-1]
    return most


def test_steering_by_value_takes_a_touching_robot_out_of_contact(world1_exp2):
    # The exp2 robot put 2.5 cm inside the touch distance off the left border and the first
    # wall, facing four ways, five routes each. By value it left in 7.7 cycles on average
    # (the longest 30: facing the wall, every gait turns it counter-clockwise 3-7 deg a
    # cycle); with touches absorbing, in 12.8, and 5 of the 40 routes had not left in 60.
    planner, exp2, value = world1_exp2
    rng = np.random.default_rng(0)
    cycles = [_cycles_to_leave_contact(planner, exp2, value, np.array([x, y, math.radians(h)]), rng)
              for x, y in _touching_spots(planner, 2.5) for h in (0.0, 90.0, 180.0, 270.0)
              for _ in range(5)]
    assert np.mean(cycles) < 10.0
    assert max(cycles) < 45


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


@pytest.fixture(scope="module")
def exp2_truth():
    """The exp2 primitives' edges (the simulator's truth model) and the robot's footprint on
    World 1 (the simulator's collision judge)."""
    return (learn(read_many([REPO / "data" / "primitives" / "terresoro-exp2.csv"])),
            CollisionChecker(load_world(REPO / "worlds" / "world1.yaml"), load_robot().body))


@pytest.mark.parametrize("solved", ["world1_exp2", "world1_exp2_ahead"])
def test_steering_by_value_takes_the_exp2_robot_through_world1_as_the_loop_chooses(
        request, solved, exp2_truth):
    # The truth's own library, a perfect measurement, each choice one cycle ahead from the
    # predicted pose as the loop makes it; judged as the simulator judges (each transition a
    # draw of its primitives' edge, the footprint of the state entered on the world's mask:
    # spread_judges.primitive_route), each route its own truth model. By V on 1 of these 30
    # routes (1.9 % of 1200 such routes with the touches inside a cycle priced, 2.8 % without
    # them); by W (solved ahead, which does not price them) on 0.
    planner, exp2, value = request.getfixturevalue(solved)
    edges, footprint = exp2_truth
    routes = [primitive_route(planner, exp2, TruthModel(edges, seed=i), footprint, value.choose,
                              as_the_loop=True) for i in range(30)]
    assert all(r.reached for r in routes)
    assert sum(r.touched for r in routes) <= 1


@pytest.fixture(scope="module")
def world1_exp2_ahead(world1_exp2):
    # W does not price the touches inside a cycle, so neither does the V it is solved with
    planner, exp2, _ = world1_exp2
    blind = planner.with_library(_blind(exp2))
    return blind, exp2, SteeringValue(blind, ahead=True)


def test_a_choice_made_a_cycle_ahead_is_worth_no_less_than_one_made_where_its_cycle_begins(
        world1_exp2_ahead):
    # Judge: W(s, a) (gait a's cycle begun at s, the next gait chosen from s before that cycle
    # ends) against Q(s, a) = T_a + E V(s + a's kernel), the next gait chosen from where a's
    # cycle ends, computed here from the kernels and V: a choice made with less knowledge of
    # the pose is worth no less. And the delay costs on World 1: the loop's choices one cycle
    # ahead took 399 s a route against V's 387 s from the start (bench/steer_routes.py
    # --as-the-loop, 100 routes), so W solved as Q (no delay) fails the second assertion.
    planner, exp2, value = world1_exp2_ahead
    kernels = transition_kernels(exp2)
    rng = np.random.default_rng(3)
    p = value.pad
    free = np.argwhere(~value.touch & (value.values[p:-p, p:-p, 0] > 0))   # not the goal (0)
    for iy, ix in free[rng.choice(len(free), 300, replace=False)]:
        k = int(rng.integers(value.headings))
        for a, g in enumerate(exp2.gaits):
            off, w = kernels[a][k]
            nxt = value.values[iy + p + off[:, 1], ix + p + off[:, 0], (k + off[:, 2]) % value.headings]
            q = g.period_s + float(w @ nxt)
            assert value.ahead[iy + p, ix + p, k, a] >= q - 1.0       # s: solved to 0.05
    x, y, theta = planner.world.start
    start = np.array([[x, y, math.radians(theta)]])
    ahead = min(float(value.ahead_at(start, a)[0]) for a in range(len(exp2.gaits)))
    assert ahead > value(start)[0] + 10.0
    warm = SteeringValue(planner, warm=value, ahead=True)
    assert warm.ahead_improvements < value.ahead_improvements
    assert np.abs(warm.ahead[p:-p, p:-p][~value.touch] - value.ahead[p:-p, p:-p][~value.touch]).max() < 1.0




def _out_and_back(library, name, reach_cm):
    """``library`` with transitions (Gait.transitions) that keep every gait's body still but
    gait ``name``'s, which goes ``reach_cm`` ahead (body x) in its first transition and back
    in its second; spreads of a few hundredths of a cm."""
    tiny = np.diag([1e-4, 1e-4, 1e-3])

    def steps(g):
        out = [Transition(s, 0.0, 0.0, 0.0, tiny) for s in g.states]
        if g.name == name:
            out[0], out[1] = (Transition(g.states[0], reach_cm, 0.0, 0.0, tiny),
                              Transition(g.states[1], -reach_cm, 0.0, 0.0, tiny))
        return tuple(out)
    return replace(library, gaits=tuple(replace(g, transitions=steps(g)) for g in library.gaits))


def _blind(library):
    """``library`` without transitions: no touch inside a cycle is priced."""
    return replace(library, gaits=tuple(replace(g, transitions=()) for g in library.gaits))


def test_a_touch_inside_a_cycle_is_priced_where_its_transitions_take_the_hub(world1_exp2):
    # judge: the hub's clearance at the first transition's end, from the planner's distance
    # field at the exact point (not the value's grid), far enough inside or outside the touch
    # distance that the grid's rounding cannot decide it
    planner, exp2, _ = world1_exp2
    reach = 3.0
    lib = _out_and_back(exp2, exp2.gaits[0].name, reach)
    value = SteeringValue(planner.with_library(lib))
    within = value._within_grid(0)
    rng = np.random.default_rng(4)
    p = value.pad
    checked = {True: 0, False: 0}
    for _ in range(4000):
        iy, ix, k = rng.integers(value.ny), rng.integers(value.nx), rng.integers(value.headings)
        x = value.origin[0] + (ix + 0.5) * value.h
        y = value.origin[1] + (iy + 0.5) * value.h
        if value.touch[iy, ix]:
            continue                        # a touching start: not the question
        th = k * value.dth
        c = planner.clearance_cm(x + reach * math.cos(th), y + reach * math.sin(th))
        if abs(c - planner.touch_cm) < 1.5:
            continue
        touches = c < planner.touch_cm
        assert within[iy + p, ix + p, k] == (1.0 if touches else 0.0), (x, y, k, c)
        assert value._within_grid(1)[iy + p, ix + p, k] == 0.0      # a gait kept still
        checked[touches] += 1
    assert checked[True] > 30 and checked[False] > 300, checked
    assert SteeringValue(planner.with_library(_blind(lib))).within.shape == (1,)


def test_steering_by_value_does_not_run_a_cycle_whose_transitions_touch(world1_exp2):
    # Beside World 1's left border at y 72 cm, 1.5 cm outside the touch distance, facing it:
    # the gait a value blind to transitions chooses there, given a first transition 3 cm
    # towards the border (and back in its second), is not chosen by one that knows them.
    planner, exp2, _ = world1_exp2
    xs = np.linspace(2.0, 34.0, 3201)
    d, g = planner.costmap.distance_at(xs, np.full_like(xs, 72.0))
    i = int(np.argmin(np.abs(d - planner.touch_cm - 1.5)))
    start = (float(xs[i]), 72.0, math.degrees(math.atan2(-g[i][1], -g[i][0])))
    blind = _blind(exp2)
    state = exp2.gaits[0].states[-1]
    first = SteeringValue(planner.with_library(blind)).choose(start, planner.start_cov(), state).gait
    lib = _out_and_back(blind, first, 3.0)
    assert SteeringValue(planner.with_library(lib)).choose(start, planner.start_cov(), state).gait != first
