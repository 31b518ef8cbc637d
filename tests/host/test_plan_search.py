"""The planner's plans, checked independently of its own collision checker.

The check re-derives the path from the plan's steps and the gait library with its own SE(2)
arithmetic (constant-twist arcs within each cycle, 16 points a cycle) and judges it on the raw
obstacle mask at the image's resolution (0.106 cm, six times finer than the planner's grid),
with OpenCV's exact distance transform: every point must be at least robot_radius_cm from
every obstacle pixel and from the border.
"""
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from terresoro.gaitlib import load_library, parse_library
from terresoro.plan import Planner, PlanningError, load_world
from terresoro.plan.costmap import build_costmap
from terresoro.plan.lattice import MAX_ROTATION_CYCLES

REPO = Path(__file__).resolve().parents[2]
LIB = load_library()


def world(name):
    return load_world(REPO / "worlds" / f"{name}.yaml")


# -- the independent checker --------------------------------------------------------------
def _compose(p, d):
    c, s = math.cos(p[2]), math.sin(p[2])
    return (p[0] + c * d[0] - s * d[1], p[1] + s * d[0] + c * d[1], p[2] + d[2])


def _arc(dx, dy, dth, f):
    """Fraction f of a constant-twist motion (dx, dy, dth): exp(f * log(motion))."""
    if abs(dth) < 1e-12:
        return (f * dx, f * dy, 0.0)
    # log: body velocity v with V(dth) v = (dx, dy); exp of f times it
    a, b = math.sin(dth) / dth, (1 - math.cos(dth)) / dth
    det = a * a + b * b
    vx, vy = (a * dx + b * dy) / det, (-b * dx + a * dy) / det
    t = f * dth
    a2, b2 = math.sin(t) / t, (1 - math.cos(t)) / t
    return (f * (a2 * vx - b2 * vy), f * (b2 * vx + a2 * vy), t)


def dense_path(plan, library, per_cycle=16):
    """Cycle-end poses and densely sampled points along the plan, from its steps alone."""
    pose = (plan.start[0], plan.start[1], math.radians(plan.start[2]))
    ends, points = [], [pose[:2]]
    for step in plan.steps:
        g = library[step.gait]
        m = (g.dx_cm, g.dy_cm, math.radians(g.dtheta_deg))
        for _ in range(step.cycles):
            for k in range(1, per_cycle + 1):
                points.append(_compose(pose, _arc(*m, k / per_cycle))[:2])
            pose = _compose(pose, m)
            ends.append(pose)
    return np.array(ends), np.array(points)


class Clearance:
    """Distance (cm) to the nearest obstacle pixel or the image border, at image resolution."""

    def __init__(self, w):
        free = np.pad(~w.obstacle_mask, 1, constant_values=False).astype(np.uint8)
        self.dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * w.resolution_cm
        self.w = w

    def __call__(self, xy):
        u, v = self.w.world_to_px(xy[:, 0], xy[:, 1])
        iu = np.clip(np.rint(u).astype(int) + 1, 0, self.dist.shape[1] - 1)
        iv = np.clip(np.rint(v).astype(int) + 1, 0, self.dist.shape[0] - 1)
        # the distance at a pixel centre less half a pixel's diagonal bounds any point in it
        return self.dist[iv, iu] - 0.71 * self.w.resolution_cm


def check_plan(w, plan, library):
    ends, points = dense_path(plan, library)
    # the plan's predicted poses are what its steps predict
    got = np.array([(p.x_cm, p.y_cm, math.radians(p.theta_deg)) for p in plan.poses])
    assert len(got) == len(ends) == plan.n_cycles
    assert np.allclose(got[:, :2], ends[:, :2], atol=1e-6)
    assert np.allclose(np.cos(got[:, 2] - ends[:, 2]), 1.0, atol=1e-9)
    clear = Clearance(w)(points)
    radius = w.planner["robot_radius_cm"]
    assert clear.min() >= radius, f"body within {clear.min():.2f} cm of an obstacle"
    # it ends inside the goal radius
    gap = math.hypot(ends[-1, 0] - plan.goal[0], ends[-1, 1] - plan.goal[1])
    assert gap <= plan.goal_radius_cm
    # steps alternate rotate-then-translate: never two rotation steps in a row
    kinds = [library[s.gait].kind for s in plan.steps]
    assert all(not (a == b == "rotation") for a, b in zip(kinds, kinds[1:]))
    return clear.min()


# -- the tests ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def planners():
    cache = {}

    def get(name, library=LIB, **kw):
        key = (name, id(library), tuple(sorted(kw.items())))
        if key not in cache:
            cache[key] = Planner(world(name), library, **kw)
        return cache[key]
    return get


@pytest.mark.parametrize("name", ["world1", "world2", "world3", "open", "deadend", "maze"])
def test_complete_plan_is_collision_free_and_reaches_goal(planners, name):
    p = planners(name)
    plan = p.plan(search="complete")
    check_plan(p.world, plan, LIB)
    assert plan.cost_to_go_at_end < plan.cost_to_go_at_start


@pytest.mark.parametrize("name", ["world1", "world2", "world3", "open"])
def test_greedy_plan_is_collision_free_and_reaches_goal(planners, name):
    p = planners(name)
    plan = p.plan(search="greedy")
    check_plan(p.world, plan, LIB)
    # greedy descent: the cost-to-go falls at every expansion
    ex = plan.expanded
    ctg = p.cost_to_go()
    iy, ix = p.costmap.cell_of(ex[:, 0], ex[:, 1])
    assert np.all(np.diff(ctg[iy, ix]) < 0)


def test_world_tasks_exercise_what_the_paper_describes(planners):
    # World 1: the detour climbs over the first wall's top (the wall ends at y = 79.5 cm)
    path = planners("world1").plan().path_xy()
    assert path[:, 1].max() > 79.5 + 11
    # World 2: under the first block (bottom at y = 36.7 cm), then over the second (top 69.8 cm)
    path = planners("world2").plan().path_xy()
    under = path[(path[:, 0] > 44) & (path[:, 0] < 69)]
    over = path[(path[:, 0] > 110) & (path[:, 0] < 128)]
    assert under[:, 1].max() < 36.7 - 11 and over[:, 1].min() > 69.8 + 11
    # World 3: between the top pair (bottom 77.0 cm) and the L (top 28.7 cm) at x = 76..82 cm
    path = planners("world3").plan().path_xy()
    mid = path[(path[:, 0] > 76) & (path[:, 0] < 82)]
    assert len(mid) and mid[:, 1].min() > 28.7 + 11 and mid[:, 1].max() < 77.0 - 11


def test_greedy_fails_on_dead_end_and_complete_solves_it(planners):
    p = planners("deadend")
    with pytest.raises(PlanningError, match="greedy search stuck .* no collision-free successor"
                                            " lowers the cost-to-go"):
        p.plan(search="greedy")
    check_plan(p.world, p.plan(search="complete"), LIB)


def test_objectives_trade_cycles_against_length(planners):
    p = planners("world3")
    by_cycles = p.plan(objective="cycles")
    by_length = p.plan(objective="length")
    check_plan(p.world, by_length, LIB)
    assert by_cycles.n_cycles <= by_length.n_cycles * 1.05
    assert by_length.length_cm <= by_cycles.length_cm * 1.05


def _mirrored(library):
    """The robot seen in a mirror: every gait turns the other way (R turns clockwise)."""
    doc = library.to_json()
    doc["name"] = "mirrored"
    for g in doc["gaits"]:
        g["motion_per_cycle"]["dy_cm"] *= -1
        g["motion_per_cycle"]["dtheta_deg"] *= -1
    return parse_library(doc)


@pytest.mark.parametrize("name, search", [("open", "greedy"), ("world1", "complete")])
def test_clockwise_rotation_gait(planners, name, search):
    mirrored = _mirrored(LIB)   # greedy is trapped on the mirrored world1: it runs on open
    p = planners(name, mirrored)
    assert p.lattice.rot.dtheta_deg < 0 and p.lattice.n_r == 9   # 9 * 9.5 deg < 90 deg
    plan = p.plan(search=search)
    check_plan(p.world, plan, mirrored)
    # every rotation cycle turns clockwise
    theta = np.radians([p0.theta_deg for p0 in plan.poses])
    prev = np.concatenate([[math.radians(plan.start[2])], theta[:-1]])
    rot = np.array([plan.steps[q.step].gait == "R" for q in plan.poses])
    turn = np.angle(np.exp(1j * (theta - prev)))
    assert rot.any() and np.allclose(turn[rot], math.radians(-9.5))


def test_rotation_gait_of_largest_omega_is_chosen():
    doc = LIB.to_json()
    slow = dict(doc["gaits"][0], name="Rslow")
    slow["motion_per_cycle"] = dict(slow["motion_per_cycle"], dtheta_deg=4.0)
    doc["gaits"].append(slow)
    p = Planner(world("open"), parse_library(doc))
    assert p.lattice.rot.name == "R"


def test_a_rotation_gait_that_barely_turns_gives_a_bounded_lattice_that_still_plans():
    # A learned R of a robot whose limbs barely turn it (a robot that cannot move learns
    # 0.025 deg a cycle) would make N_R = 90 / |dtheta| cycles: its spread tables grow as N_R^2
    # (3.5 GB for one at N_R = 3600). At 0.5 deg a cycle N_R would be 179; it is bounded.
    doc = LIB.to_json()
    for g in doc["gaits"]:
        if g["name"] == "R":
            g["motion_per_cycle"] = dict(g["motion_per_cycle"], dtheta_deg=0.5)
    slow = parse_library(doc)
    p = Planner(world("open"), slow, collision_check="chance", objective="time")
    assert p.lattice.n_r == MAX_ROTATION_CYCLES < 179
    plan = p.plan(start=(20.0, 20.0, 180.0), search="complete")   # facing away from the goal
    check_plan(p.world, plan, slow)
    assert any(s.gait == "R" for s in plan.steps)


def test_replan_reuses_maps(planners):
    p = planners("world2")
    plan = p.plan()
    ctg = p.cost_to_go()
    mid = plan.poses[len(plan.poses) // 3]
    # off the predicted path by 2 cm and 20 degrees, as after a tracking error
    again = p.plan(start=(mid.x_cm + 2.0, mid.y_cm - 1.0, mid.theta_deg + 20.0))
    assert p.cost_to_go() is ctg
    check_plan(p.world, again, LIB)


def test_new_goal_gets_its_own_cost_to_go(planners):
    p = planners("open")
    plan = p.plan(goal=(60.0, 70.0))
    check_plan(p.world, plan, LIB)
    assert p.cost_to_go((60.0, 70.0)) is not p.cost_to_go()


def test_unreachable_and_blocked(planners):
    p = planners("world1")
    # goal beyond the third wall's far side is reachable; a goal right on a wall is not free
    with pytest.raises(PlanningError, match="c-space obstacle"):
        p.plan(goal=(44.0, 40.0))
    with pytest.raises(PlanningError, match="start .* is in the c-space obstacle"):
        p.plan(start=(5.0, 50.0, 0.0))


def test_unreachable_goal_is_inf_and_explained(tmp_path):
    # the open world with a closed box round the goal
    import yaml
    doc = yaml.safe_load((REPO / "worlds" / "open.yaml").read_text())
    img = cv2.imread(str(REPO / "worlds" / "open.png"), cv2.IMREAD_GRAYSCALE)
    w0 = world("open")
    u0, v0 = (int(round(c)) for c in w0.world_to_px(90, 90))
    u1, v1 = (int(round(c)) for c in w0.world_to_px(150, 50))
    cv2.rectangle(img, (u0, v0), (u1, v1), 0, thickness=20)
    cv2.imwrite(str(tmp_path / "boxed.png"), img)
    doc.update(image="boxed.png", goal={"x_cm": 120.0, "y_cm": 70.0})
    (tmp_path / "boxed.yaml").write_text(yaml.safe_dump(doc))
    p = Planner(load_world(tmp_path / "boxed.yaml"), LIB)
    assert np.isinf(p.cost_to_go()[p.costmap.cell_of(30.0, 30.0)])
    for search in ("greedy", "complete"):
        with pytest.raises(PlanningError, match="cannot be reached"):
            p.plan(search=search)


@pytest.mark.parametrize("cell_cm", [0.67, 0.1])
def test_free_cells_clear_the_body(cell_cm):
    # the c-space rule: the centre of every free cell is at least the robot radius away from
    # every obstacle pixel, judged on the raw mask by OpenCV at the image's resolution
    w = world("world3")
    params = dict(w.planner, cell_cm=cell_cm)
    cm = build_costmap(w, params)
    xs, ys = cm.centres()
    free = ~cm.occupied
    clear = Clearance(w)(np.column_stack([xs[free], ys[free]]))
    assert clear.min() >= params["robot_radius_cm"]
    # and the c-space is not needlessly fat: some free cell comes within 2 cells of the rule
    assert clear.min() < params["robot_radius_cm"] + 1.0 + 2 * cell_cm


def test_lattice_without_gaits_of_a_kind_is_refused():
    doc = LIB.to_json()
    doc["gaits"] = [g for g in doc["gaits"] if g["kind"] == "translation"]
    with pytest.raises(PlanningError, match="needs a rotation gait"):
        Planner(world("open"), parse_library(doc))


def test_minimal_library_one_rotation_one_translation(planners):
    # any library with a rotation gait and a translation gait: here only R and T1
    doc = LIB.to_json()
    doc["gaits"] = [g for g in doc["gaits"] if g["name"] in ("R", "T1")]
    minimal = parse_library(doc)
    p = Planner(world("world3"), minimal)
    plan = p.plan(search="complete")
    check_plan(p.world, plan, minimal)
    assert {s.gait for s in plan.steps} == {"R", "T1"}
    # the greedy search cannot aim with these two gaits and says so instead of looping
    with pytest.raises(PlanningError, match="greedy search stuck"):
        p.plan(search="greedy")


@pytest.mark.parametrize("search", ["greedy", "complete"])
def test_start_inside_the_margin_escapes(planners, search):
    # after a tracking error the measured pose may sit in the inflation margin, where the body
    # still clears the obstacles: the first pair may cross the margin, the rest stays free
    p = planners("world1")
    cm, params = p.costmap, p.params
    band = (cm.distance_cm >= params["robot_radius_cm"] + params["cell_cm"] + 0.05) & cm.occupied
    band &= ~cm.obstacle
    xs, ys = cm.centres()
    # a margin cell right of the first wall, at mid height
    pick = band & (xs > 50) & (xs < 70) & (ys > 30) & (ys < 50)
    iy, ix = np.argwhere(pick)[0]
    start = (float(xs[iy, ix]), float(ys[iy, ix]), 0.0)
    assert p.costmap.occupied_at(np.array([start[0]]), np.array([start[1]]))[0]
    plan = p.plan(start=start, search=search)
    check_plan(p.world, plan, LIB)
    # closer than radius + one cell: refused, naming the reason
    near = (cm.distance_cm < params["robot_radius_cm"]) & ~cm.obstacle
    iy, ix = np.argwhere(near & (xs > 50) & (xs < 70) & (ys > 30) & (ys < 50))[0]
    with pytest.raises(PlanningError, match="in the c-space obstacle"):
        p.plan(start=(float(xs[iy, ix]), float(ys[iy, ix]), 0.0), search=search)


def test_blocked_world_goal_is_reported_by_plan_not_the_constructor():
    w = world("open").with_task(goal=(5.0, 50.0))       # 5 cm from the border: in the c-space
    p = Planner(w, LIB)
    with pytest.raises(PlanningError, match=r"goal \(5.0, 50.0\) cm lies in the c-space obstacle"):
        p.plan()
    check_plan(p.world, p.plan(goal=(60.0, 60.0)), LIB)


# -- a gait that jumps: the collision check inside a cycle ----------------------------------
# A small body keeps the lattice small (its samples are spaced for the longest cycle): radius
# 4 cm, c-space margin 4 * ln(1 / 0.3) = 4.82 cm, so a 1 cm wall's c-space band is 10.6 cm wide.
SMALL_BODY = dict(robot_radius_cm=4.0, cost_decay_cm=4.0)
JUMP_CM = 16.0       # [cm] per cycle: more than the thin wall's c-space band


def _jumping_library():
    """The reference library plus "J", a translation gait that moves JUMP_CM straight ahead per
    cycle: its cycle ends can lie on both sides of a thin wall's c-space obstacle, so only the
    poses inside the cycle tell that it walks through the wall."""
    doc = LIB.to_json()
    doc["name"] = "jumping"
    j = dict(next(g for g in doc["gaits"] if g["name"] == "T1"), name="J", states=[3, 12, 0])
    j["motion_per_cycle"] = {"dx_cm": JUMP_CM, "dy_cm": 0.0, "dtheta_deg": 0.0}
    doc["gaits"].append(j)
    return parse_library(doc)


def _thin_wall_world(tmp_path):
    """The open field with a 1 cm wall at x = 100 cm from the bottom edge up to y = 60 cm; the
    way round is the corridor above it. Start left of the wall, goal right of it."""
    import yaml
    doc = yaml.safe_load((REPO / "worlds" / "open.yaml").read_text())
    img = cv2.imread(str(REPO / "worlds" / "open.png"), cv2.IMREAD_GRAYSCALE)
    w0 = world("open")
    u0, v0 = (int(round(float(c))) for c in w0.world_to_px(99.5, 0.0))
    u1, v1 = (int(round(float(c))) for c in w0.world_to_px(100.5, 60.0))
    cv2.rectangle(img, (u0, v0), (u1, v1), 0, thickness=-1)
    cv2.imwrite(str(tmp_path / "thin.png"), img)
    doc.update(image="thin.png", name="thin_wall", start={"x_cm": 60.0, "y_cm": 30.0, "theta_deg": 0.0},
               goal={"x_cm": 140.0, "y_cm": 30.0}, goal_radius_cm=3.0)
    doc["planner"].update(SMALL_BODY)
    (tmp_path / "thin.yaml").write_text(yaml.safe_dump(doc))
    return load_world(tmp_path / "thin.yaml")


@pytest.mark.parametrize("check", ["margin", "chance"])
@pytest.mark.parametrize("search", ["complete", "greedy"])
def test_a_cycle_that_jumps_a_thin_wall_is_refused(tmp_path, search, check):
    # The planner must check the poses inside each cycle, not only its end: J jumps the wall's
    # c-space in one cycle. The judge is the dense checker above (16 points a cycle, 1 cm
    # apart for J); the plan must go round the wall's top end (y = 60 cm + the body).
    lib = _jumping_library()
    w = _thin_wall_world(tmp_path)
    p = Planner(w, lib, collision_check=check)
    plan = p.plan(search=search, objective="length")
    assert "J" in {s.gait for s in plan.steps}          # the jump gait is used, just not through
    check_plan(w, plan, lib)
    path = plan.path_xy()
    assert path[:, 1].max() > 60.0 + SMALL_BODY["robot_radius_cm"]
