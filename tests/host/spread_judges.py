"""Judges and worlds the spread and steering tests share: Monte Carlo of a gait sequence by
exact SE(2) composition (not the first-order formula under test), closed-loop routes steered
through such draws or through the primitives' transitions (judged by the body's footprint), and the open field with a box round the start whose right wall has a gap
of a given width; the exp2 robot's library."""
import math
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import yaml

from terresoro import se2
from terresoro.gaitlib import Transition, load_library
from terresoro.plan import load_world
from terresoro.plan.gait_covariance import cycle_covariance
from terresoro.plan.spread import compose_cov, to_rad_cov
from terresoro.primitives import edge_index, learn, read_many
from terresoro.sim.motion import interpolate

REPO = Path(__file__).resolve().parents[2]


def monte_carlo(library, steps, start, start_cov, n, rng):
    poses = np.tile(np.asarray(start, float), (n, 1))
    poses = poses + rng.multivariate_normal(np.zeros(3), start_cov, size=n)
    out = []
    for name, cycles in steps:
        g = library[name]
        q = to_rad_cov(g.covariance)
        for _ in range(cycles):
            d = rng.multivariate_normal(np.asarray(g.motion), q, size=n)
            poses = se2.compose(poses, d)
            out.append(poses.copy())
    return out


class Route(NamedTuple):
    reached: bool
    touched: bool
    time_s: float       # the periods of the cycles walked (no gait-switch time: as the value prices)


def _route(planner, library, choose, as_the_loop, max_cycles, walk) -> Route:
    """One closed-loop route from the world's start, ``choose(start, start_cov, state)`` (a
    steer.Steer) every cycle, with a perfect measurement; ``walk(pose, state, gait, choose_next)``
    walks one cycle of ``gait`` entered from ``state`` the robot's way and returns (pose,
    touched), calling ``choose_next(pose, motion, cov)`` where the loop would choose, with the
    running cycle's ``motion`` and ``cov`` still to come. ``as_the_loop``: each choice made so,
    one cycle ahead (uncertain.py's _steer_ahead), from the pose predicted at the running
    cycle's end with its spread added; otherwise from the pose at the start of the cycle
    chosen."""
    w = planner.world
    pose = np.array([w.start[0], w.start[1], math.radians(w.start[2])])
    state, touched, time_s = 0, False, 0.0
    running = choose(w.start, planner.start_cov(), 0).gait if as_the_loop else None
    for _ in range(max_cycles):
        if math.hypot(pose[0] - w.goal[0], pose[1] - w.goal[1]) <= w.goal_radius_cm:
            return Route(True, touched, time_s)
        gait = library[running if as_the_loop else choose(
            (pose[0], pose[1], math.degrees(pose[2])), planner.start_cov(), state).gait]
        chosen = []

        def choose_next(at, motion, cov):
            if as_the_loop:
                pred, pred_cov = compose_cov(at, planner.start_cov(), np.asarray(motion), to_rad_cov(cov))
                chosen.append(choose((pred[0], pred[1], math.degrees(pred[2])), pred_cov,
                                     gait.states[-1]).gait)
        pose, hit = walk(pose, state, gait, choose_next)
        touched |= hit
        running = chosen[0] if as_the_loop else None
        state, time_s = gait.states[-1], time_s + gait.period_s
    return Route(False, touched, time_s)


def steered_route(planner, library, rng, choose, as_the_loop=False, max_cycles=700,
                  left: float = 1.0) -> Route:
    """A route (``_route``) of a robot whose every cycle is a draw from the chosen gait's
    Gaussian (its first cycle's when entered from another state), chained by exact SE(2)
    composition; the body touches where the hub is closer than the touch distance at a
    cycle's end. ``left`` < 1 (with ``as_the_loop``): the choice made later, with that share of
    the running cycle still to come, the cycle split into two draws of its Gaussian scaled by
    1 - left and left (a robot moving evenly through its cycle, which the exp2 robot does not:
    its transitions move it up to 1.4 cm and 9 deg each, and largely cancel over the cycle);
    the body is then judged at the split too."""
    split = left if as_the_loop else 1.0

    def walk(pose, state, gait, choose_next):
        motion, cov = gait.cycle_from(state)
        hit = False
        if split < 1.0:
            m, q = np.asarray(motion, float), to_rad_cov(cov)
            pose = se2.compose(pose, rng.multivariate_normal(m * (1.0 - split), q * (1.0 - split)))
            hit = planner.clearance_cm(pose[0], pose[1]) < planner.touch_cm
            motion, cov = m * split, np.asarray(cov, float) * split    # the rest of the cycle
        choose_next(pose, motion, cov)
        pose = se2.compose(pose, rng.multivariate_normal(np.asarray(motion), to_rad_cov(cov)))
        return pose, hit or planner.clearance_cm(pose[0], pose[1]) < planner.touch_cm
    return _route(planner, library, choose, as_the_loop, max_cycles, walk)


# Where along a transition the primitives' judge places the footprint (shares of its motion):
# the simulator judges every 1/30 s of a 450 ms transition; four places find the touches of
# its mid-transition excursions at a fraction of the cost.
JUDGED_AT = (0.25, 0.5, 0.75, 1.0)


def primitive_route(planner, library, truth, footprint, choose, as_the_loop=False,
                    max_cycles=700) -> Route:
    """A route (``_route``) judged as the simulator judges it: each transition of a cycle a
    draw of the truth's edge (sim.motion.TruthModel, seeded for this route), the body touching
    where the footprint of the curl state entered (sim.collision.CollisionChecker) lies on an
    obstacle of the world's mask at JUDGED_AT of the transition. ``library`` predicts the
    running cycle's end for a choice made as the loop makes it."""
    def walk(pose, state, gait, choose_next):
        choose_next(pose, *gait.cycle_from(state))
        hit = False
        for to in gait.states:
            step = truth.draw(state, to)
            hit |= any(footprint.hits(interpolate(pose, step, f), to) for f in JUDGED_AT)
            pose, state = se2.compose(pose, step), to
        return pose, hit
    return _route(planner, library, choose, as_the_loop, max_cycles, walk)


def boxed_world(tmp_path, gap_cm):
    """The open field with a box round the start whose right wall has a gap of gap_cm."""
    doc = yaml.safe_load((REPO / "worlds" / "open.yaml").read_text())
    img = cv2.imread(str(REPO / "worlds" / "open.png"), cv2.IMREAD_GRAYSCALE)
    w0 = load_world(REPO / "worlds" / "open.yaml")

    def px(x, y):
        return tuple(int(round(float(c))) for c in w0.world_to_px(x, y))
    wall = int(round(2.0 / w0.resolution_cm))
    cy = 57.0
    for a, b in [((20, 37), (60, 37)), ((20, 77), (60, 77)), ((20, 37), (20, 77)),
                 ((60, 37), (60, cy - gap_cm / 2 - 1.0)), ((60, cy + gap_cm / 2 + 1.0), (60, 77))]:
        cv2.line(img, px(*a), px(*b), 0, thickness=wall)
    cv2.imwrite(str(tmp_path / "gap.png"), img)
    doc.update(image="gap.png", start={"x_cm": 40.0, "y_cm": cy, "theta_deg": 0.0},
               goal={"x_cm": 120.0, "y_cm": cy})
    (tmp_path / "gap.yaml").write_text(yaml.safe_dump(doc))
    return load_world(tmp_path / "gap.yaml")


def exp2_library():
    """The sim library's gaits moving as the exp2 primitives say: each cycle's mean and
    first-order covariance from its transitions (plan.gait_covariance), and those transitions
    (Gait.transitions: each edge's mean and covariance)."""
    sim = load_library(REPO / "gaits" / "sim.json")
    model = learn(read_many([REPO / "data" / "primitives" / "terresoro-exp2.csv"]))
    to_deg = np.diag([1.0, 1.0, math.degrees(1.0)])
    gaits = []
    for g in sim.gaits:
        mean, cov = cycle_covariance(g.states, model)
        steps = []
        for frm, to in zip((g.states[-1],) + g.states[:-1], g.states):
            e = edge_index(frm, to)
            steps.append(Transition(to, float(model.mean[e][0]), float(model.mean[e][1]),
                                    math.degrees(float(model.mean[e][2])), to_deg @ model.cov[e] @ to_deg))
        gaits.append(replace(g, dx_cm=float(mean[0]), dy_cm=float(mean[1]),
                             dtheta_deg=math.degrees(float(mean[2])), covariance=cov, entries={},
                             transitions=tuple(steps)))
    return replace(sim, gaits=tuple(gaits))
