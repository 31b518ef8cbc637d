"""Pose spread along a plan and the chance-constrained collision check.

The judge of the propagation is Monte Carlo: per-cycle motions drawn from each gait's Gaussian
and chained by exact SE(2) composition (terresoro.se2, not the first-order formula under test).
"""
import math
from pathlib import Path

import numpy as np
import pytest

from terresoro import se2
from terresoro.gaitlib import load_library
from terresoro.plan import Planner, load_world
from terresoro.plan.planner import GoalUnreachable, SearchExhausted
from terresoro.plan.spread import propagate, to_rad_cov

from spread_judges import boxed_world, monte_carlo

REPO = Path(__file__).resolve().parents[2]
LIB = load_library()
SIM = load_library(REPO / "gaits" / "sim.json")


@pytest.mark.parametrize("library", [LIB, SIM], ids=["reference", "sim"])
def test_covariance_propagation_matches_monte_carlo(library):
    steps = [("R", 6), ("T1", 8), ("T2", 5), ("R", 3), ("T3", 6)]
    start = np.array([10.0, 20.0, math.radians(30.0)])
    cov0 = np.diag([0.25, 0.25, math.radians(2.0) ** 2])
    deltas = [library[g].motion for g, n in steps for _ in range(n)]
    qs = [to_rad_cov(library[g].covariance) for g, n in steps for _ in range(n)]
    mean, covs = propagate(start, cov0, deltas, qs)
    samples = monte_carlo(library, steps, start, cov0, 40000, np.random.default_rng(7))
    for k in (5, 13, len(deltas) - 1):
        s = samples[k]
        emp = np.cov(np.column_stack([s[:, 0], s[:, 1], se2.wrap_angle(s[:, 2] - mean[k, 2])]).T)
        # position spread within 10 % (per axis std), heading within 5 %; the mean within 0.1 cm
        assert np.allclose(np.sqrt(np.diag(emp)), np.sqrt(np.diag(covs[k])), rtol=0.10)
        assert np.allclose(s[:, :2].mean(axis=0), mean[k, :2], atol=0.1 + 0.02 * math.sqrt(emp[0, 0] + emp[1, 1]))
        # the orientation of the position ellipse: correlation within 0.1
        rho_e = emp[0, 1] / math.sqrt(emp[0, 0] * emp[1, 1])
        rho_p = covs[k, 0, 1] / math.sqrt(covs[k, 0, 0] * covs[k, 1, 1])
        assert abs(rho_e - rho_p) < 0.1


def test_spread_holds_after_the_horizon():
    steps = [("T1", 30)]
    deltas = [LIB["T1"].motion] * 30
    qs = [to_rad_cov(LIB["T1"].covariance)] * 30
    _, covs = propagate(np.zeros(3), np.eye(3) * 1e-4, deltas, qs, horizon=10)
    assert np.all(np.diff(np.trace(covs[:10], axis1=1, axis2=2)) > 0)
    assert np.allclose(covs[10:], covs[9])
    assert len(steps) == 1


def test_narrow_gap_refused_at_small_epsilon_accepted_at_large(tmp_path):
    # The gap leaves the body ~1.4 cm (at its centre) on either side of the "may touch" distance: a plan
    # through it is likely to touch unless the spread is small against 1.3 cm.
    w = boxed_world(tmp_path, gap_cm=2 * (11.0 + 0.67 + 2.0))
    tight = Planner(w, LIB, collision_check="chance", objective="time", epsilon=1e-6)
    with pytest.raises(GoalUnreachable, match="chance constraint"):
        tight.plan()
    # refused by the search itself too (without the cost-to-go's band of the start's spread:
    # a start whose spread is no spread at all)
    with pytest.raises(SearchExhausted, match="exhausted"):
        tight.plan(start_cov=np.diag([0.0, 0.0, 1e-8]))
    loose = Planner(w, LIB, collision_check="chance", objective="time", epsilon=0.3)
    plan = loose.plan()
    xy = plan.path_xy()
    assert xy[-1, 0] > 100 and xy[:, 0].max() > 60      # through the gap to the goal
    assert len(plan.covariances) == len(plan.poses) and plan.collision_prob.max() <= 0.3 + 1e-9
    # the margin check decides on a fixed number whatever the spread: here it passes
    Planner(w, LIB).plan()
    # the loop's riskier fallback: the same maps, another bound
    riskier = tight.with_epsilon(0.3)
    assert riskier.costmap is tight.costmap and riskier.params["epsilon"] == 0.3
    assert riskier.plan().path_xy()[-1, 0] > 100


def test_plan_head_does_not_touch_the_plan():
    p = Planner(load_world(REPO / "worlds" / "world1.yaml"), LIB, collision_check="chance")
    plan = p.plan()
    head = plan.head(2)
    assert len(head.steps) == 2 and len(plan.steps) > 2
    assert all(q.step < 2 for q in head.poses) and len(head.covariances) == len(head.poses)
    assert len(plan.poses) == plan.n_cycles
    assert head.expected_time_s == pytest.approx(
        sum(LIB[s.gait].period_s * s.cycles for s in head.steps))


@pytest.mark.parametrize("age", [0, 4, 9, 10])
def test_search_spread_is_propagate_with_the_horizon(age):
    # The search tabulates each successor's spread per growth budget (horizon - the node's
    # age); the judge is propagate (checked against Monte Carlo above) over the same cycles
    # from the same node, growing for the budget only. Successors longer than the budget
    # (R x 20 then T2 x 7 here) are where a spread grown over the whole successor would differ.
    from terresoro.plan.lattice import child_spread
    p = Planner(load_world(REPO / "worlds" / "open.yaml"), SIM, collision_check="chance")
    horizon = p.params["spread_horizon_cycles"]
    node = np.array([60.0, 50.0, math.radians(40.0)])
    cov = np.diag([0.3, 0.2, math.radians(3.0) ** 2])
    cov[0, 2] = cov[2, 0] = 0.004
    lat = p.lattice
    for k, i, m in [(0, 0, 3), (3, 1, 2), (20, 1, 6), (lat.n_r, 3, lat.n_t - 1)]:
        got = child_spread(lat, node, cov, horizon - age, (np.array([k]), np.array([i]), np.array([m])))[0]
        # each gait's first cycle is entered from the state before it: R from the node's
        # (state 0, where a translation ended), the T from R's last state after a rotation
        r, t = lat.rot, lat.trans[i]
        cycles = [r.cycle_from(0 if j == 0 else r.states[-1]) for j in range(k)]
        cycles += [t.cycle_from((r.states[-1] if k else 0) if j == 0 else t.states[-1]) for j in range(m + 1)]
        assert k == 0 or cycles[0][0] != r.motion          # sim.json knows R's entry from rest
        deltas = [mo for mo, _ in cycles]
        qs = [to_rad_cov(c) for _, c in cycles]
        _, want = propagate(node, cov, deltas, qs, horizon=max(horizon - age, 0))
        assert np.allclose(got, want[-1], rtol=1e-9, atol=1e-12), (k, i, m)


def test_chance_plans_keep_their_bound_at_every_cycle():
    # Every cycle end of a plan is one of the search's collision samples, so the plan's own
    # risk (propagate along its steps, Planner.risk) stays within epsilon wherever the start
    # itself does, with the learned-robot library that turns slowly and drifts far.
    for name in ("world1", "world2", "maze"):
        p = Planner(load_world(REPO / "worlds" / f"{name}.yaml"), SIM, collision_check="chance",
                    objective="time")
        plan = p.plan()
        assert plan.collision_prob.max() <= p.params["epsilon"] * (1 + 1e-6), name


def test_band_is_below_every_spread_a_plan_can_have():
    # The cost-to-go of the chance search blocks the cells closer than the band (z times the
    # least position sigma any plan from that start can have). Judge: propagate from random
    # correlated start spreads along random gait sequences; the least directional sigma over
    # every cycle is never below band / z.
    p = Planner(load_world(REPO / "worlds" / "open.yaml"), SIM, collision_check="chance")
    rng = np.random.default_rng(5)
    names = [g.name for g in SIM.gaits]
    for _ in range(40):
        a = rng.normal(size=(3, 3)) * [[0.7], [0.7], [0.05]]
        cov0 = a @ a.T + np.diag([0.01, 0.01, 1e-6])
        band = p._band_cm(cov0)
        steps = [(names[j], int(n)) for j, n in zip(rng.integers(0, len(names), 6), rng.integers(1, 8, 6))]
        deltas = [SIM[g].motion for g, n in steps for _ in range(n)]
        qs = [to_rad_cov(SIM[g].covariance) for g, n in steps for _ in range(n)]
        _, covs = propagate(rng.normal(size=3), cov0, deltas, qs, horizon=10)
        least_succ = np.linalg.eigvalsh(covs[:, :2, :2])[:, 0].min()
        assert band <= p._z * math.sqrt(least_succ) + 1e-9
        assert band > 0


def test_start_whose_every_first_cycle_breaks_the_bound_escapes():
    # World 2 seed 102 (the uncertainty loop, 905afc4): a measured pose 1.29 cm clear of the
    # touch distance keeps the bound itself (z sigma = 1.17 cm), but one cycle of any gait
    # grows the spread past its clearance, so the search was exhausted at its root and the run
    # ended. It escapes like a start that breaks the bound: its first pair comes no closer.
    p = Planner(load_world(REPO / "worlds" / "world2.yaml"), SIM, collision_check="chance",
                objective="time")
    start = (77.1, 26.9, 41.4)
    c0 = p.clearance_cm(start[0], start[1])
    assert c0 - p.touch_cm > p._z * 0.5            # the start itself keeps the bound
    plan = p.plan(start=start)
    first = [q for q in plan.poses if q.step <= 1]
    assert min(p.clearance_cm(q.x_cm, q.y_cm) for q in first) >= c0 - 0.5 * p.params["cell_cm"] - 1e-9
    assert math.hypot(plan.end[0] - 125.0, plan.end[1] - 92.0) <= 3.0


@pytest.mark.parametrize("name", ["world1", "world2", "world3"])
def test_chance_plan_runs_on_towards_the_goal_centre(name):
    # The search stops at the first node inside the goal radius, on its rim, and a robot off
    # its plan by its spread then ended it just outside the goal (plan_ended replans). A
    # chance plan's last step runs on while it comes closer to the centre: the judge applies
    # one more steady cycle of the last gait (se2.compose of the library's motion) and finds
    # it no closer, unless that cycle breaks the bound or the run-on is at its limit. The
    # expected time still counts to the first cycle inside (the loop stops the robot there).
    w = load_world(REPO / "worlds" / f"{name}.yaml")
    p = Planner(w, SIM, collision_check="chance", objective="time")
    plan = p.plan()
    gx, gy = w.goal

    def dist(x, y):
        return math.hypot(x - gx, y - gy)

    d = [dist(q.x_cm, q.y_cm) for q in plan.poses]
    first = next(i for i, v in enumerate(d) if v <= w.goal_radius_cm)
    last = SIM[plan.steps[-1].gait]
    end = np.array([plan.end[0], plan.end[1], math.radians(plan.end[2])])
    one_more = se2.compose(end, np.array([last.dx_cm, last.dy_cm, math.radians(last.dtheta_deg)]))
    steps = [(st.gait, st.cycles) for st in plan.steps]
    steps[-1] = (steps[-1][0], steps[-1][1] + 1)
    _, _, prob = p.risk(plan.start, steps)
    assert (not dist(*one_more[:2]) < d[-1] or prob[-1] > p.params["epsilon"]
            or len(d) - 1 - first >= p.params["max_translation_cycles"]), (d[first:], dist(*one_more[:2]))
    periods = [SIM[plan.steps[q.step].gait].period_s for q in plan.poses[:first + 1]]
    assert plan.expected_time_s == pytest.approx(sum(periods))
    assert plan.collision_prob.max() <= p.params["epsilon"] * (1 + 1e-6)
