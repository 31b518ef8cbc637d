"""Steering's closed-loop routes with a perfect model: how often the exp2 robot touches on World 1
when the steering knows its gaits exactly and measures its pose every cycle, by value
(plan/steer_value.py, the loop's) against the field's choice (steer.choose, its baseline) and
the value solved for choices made one cycle ahead (``value-ahead``, SteeringValue's W).

    .venv/bin/python bench/steer_routes.py [--generator-seeds 0 1 2 3 4] [--routes 25] [--as-the-loop]
                                          [--choosers value value-ahead field] [--gaits L.json [--blind-to-switches]]
                                          [--touch-cost-s S] [--choose-late F] [--robot primitives]
                                          [--blind-to-transitions]

Each route: from the world's start, a choice from the true pose every cycle; each cycle a draw
from the chosen gait's Gaussian (exact SE(2) composition); touching where the hub comes closer
than the touch distance (spread_judges.steered_route, the judge of test_plan_steer and
test_plan_steer_value). What is left is the robot's own spread, not the loop's estimates.
Printed: routes reached and touched, each route's time (its cycles' periods, as the value prices
them), and the value's expected time from the start (the prediction of a loop that knew the
robot exactly).
``--as-the-loop``: choose as the loop does, at each cycle's end for the cycle after the running
one, from the pose predicted at the running cycle's end with that cycle's spread added
(uncertain.py's _steer_ahead), rather than from the pose at the start of the cycle chosen.
Each chooser meets the same draws (one generator per seed and chooser).
``--choose-late F``: as the loop, but each choice made with F of the running cycle still to
come (a loop that chose on the last transition of a three-transition cycle: 0.34), the cycle
split evenly; what choosing later than the loop does could gain.
``--robot primitives``: each transition of a cycle drawn from the exp2 primitives' edge
(sim/motion.TruthModel, one per route) and the body judged by its footprint in the curl state
entered (sim/collision), as the simulator judges it, at spread_judges.JUDGED_AT of each
transition: the touches inside a cycle count too. ``--gaits`` is then what the choosers know
(the default: the exp2 cycles and their transitions, Gait.transitions);
``--blind-to-transitions`` takes the transitions away from the choosers (none of the touches
inside a cycle priced).
``--gaits L.json``: the robot's library (default: the exp2 primitives' cycles, without switch
cycles), e.g. ``terresoro sim-characterize --primitives data/primitives/terresoro-exp2.csv``'s,
whose switch cycles the draws then follow; ``--blind-to-switches``: the choosers are given that
library without its switch cycles (a choice's first cycle after a switch then priced as the
gait's own; the value prices the cycles after it so in any case).
"""
import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "host"))     # the tests' judge and the exp2 library

from spread_judges import exp2_library, primitive_route, steered_route   # noqa: E402
from terresoro.gaitlib import GaitLibraryError, load_library  # noqa: E402
from terresoro.localize.robot import load_robot  # noqa: E402
from terresoro.primitives import learn, read_many  # noqa: E402
from terresoro.sim.collision import CollisionChecker  # noqa: E402
from terresoro.sim.motion import TruthModel  # noqa: E402
from terresoro.plan import Planner, load_world, steer  # noqa: E402
from terresoro.plan.steer_value import TOUCH_COST_S, SteeringValue  # noqa: E402


def chooser(name, planner, touch_cost_s):
    if name == "field":
        return lambda start, cov, state: steer.choose(planner, start, cov, state)
    t0 = time.perf_counter()
    ahead = name == "value-ahead"
    value = SteeringValue(planner, touch_cost_s=touch_cost_s, ahead=ahead)
    sweeps = f"{value.improvements} improvement sweeps" + (
        f", W {value.ahead_improvements}" if ahead else "")
    print(f"{name} solved in {time.perf_counter() - t0:.1f} s ({sweeps})")
    x, y, theta_deg = planner.world.start
    # What a loop that knew this robot exactly would predict from the start: the bound under
    # a run's time over its first plan's prediction when that plan was made with another library.
    start = np.array([[x, y, math.radians(theta_deg)]])
    expected = (min(float(value.ahead_at(start, a)[0]) for a in range(len(value.period_s)))
                if ahead else float(value(start)[0]))
    print(f"{name}: expected time from the start {expected:.0f} s")
    return value.choose


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generator-seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--routes", type=int, default=25, help="routes per generator seed")
    ap.add_argument("--as-the-loop", action="store_true",
                    help="choose one cycle ahead, from the pose predicted at the running"
                         " cycle's end")
    ap.add_argument("--choose-late", type=float, default=1.0, metavar="F",
                    help="with --as-the-loop: choose with this share of the running cycle still"
                         " to come (default 1: at its start, as the loop does), the cycle split"
                         " evenly (spread_judges.steered_route's ``left``)")
    ap.add_argument("--choosers", nargs="+", choices=("value", "value-ahead", "field"),
                    default=["value", "field"])
    ap.add_argument("--gaits", metavar="L.json", help="the robot's gait library (default: the exp2"
                    " primitives' cycles, without switch cycles)")
    ap.add_argument("--touch-cost-s", type=float, default=TOUCH_COST_S, metavar="S",
                    help="the value's price of a touch (default: the loop's, %(default)s s)")
    ap.add_argument("--blind-to-switches", action="store_true",
                    help="the choosers get the library without its switch cycles")
    ap.add_argument("--blind-to-transitions", action="store_true",
                    help="the choosers get the library without its transitions (no touch inside"
                         " a cycle priced)")
    ap.add_argument("--robot", choices=("gaussian", "primitives"), default="gaussian",
                    help="gaussian: each cycle a draw of the gait's Gaussian, touching where the"
                         " hub is within the touch distance at a cycle's end; primitives: each"
                         " transition a draw of the exp2 primitives' edge, touching where the"
                         " footprint of its state is on an obstacle (as the simulator judges)")
    args = ap.parse_args()
    if args.routes < 1:
        ap.error(f"--routes must be at least 1, not {args.routes}")
    if not args.touch_cost_s > 0:
        ap.error(f"--touch-cost-s must be a positive number of seconds, not {args.touch_cost_s}")
    if not 0.0 < args.choose_late <= 1.0:
        ap.error(f"--choose-late must be a share of a cycle in (0, 1], not {args.choose_late}")
    if args.choose_late < 1.0 and not args.as_the_loop:
        ap.error("--choose-late is when the loop chooses; it needs --as-the-loop")
    if args.choose_late < 1.0 and args.robot == "primitives":
        ap.error("--choose-late splits a cycle's Gaussian; with --robot primitives a cycle is"
                 " its transitions")
    if args.blind_to_switches and not args.gaits:
        ap.error("--blind-to-switches takes the switch cycles of --gaits L.json away; the default"
                 " library has none")
    try:
        exp2 = load_library(args.gaits) if args.gaits else exp2_library()
    except GaitLibraryError as exc:
        ap.error(str(exc))
    world = load_world(REPO / "worlds" / "world1.yaml")
    planner = Planner(world, exp2, collision_check="chance")
    told = exp2
    if args.blind_to_switches:
        told = replace(told, gaits=tuple(replace(g, entries={}) for g in told.gaits))
    if args.blind_to_transitions:
        told = replace(told, gaits=tuple(replace(g, transitions=()) for g in told.gaits))
    told_planner = Planner(world, told, collision_check="chance")
    if args.robot == "primitives":
        edges = learn(read_many([REPO / "data" / "primitives" / "terresoro-exp2.csv"]))
        footprint = CollisionChecker(world, load_robot().body)
    for name in args.choosers:
        choose = chooser(name, told_planner, args.touch_cost_s)
        total = reached = touched = 0
        times = []
        for seed in args.generator_seeds:
            rng = np.random.default_rng(seed)
            if args.robot == "primitives":
                rows = [primitive_route(planner, exp2, TruthModel(edges, seed=seed * 100_000 + k),
                                        footprint, choose, args.as_the_loop)
                        for k in range(args.routes)]
            else:
                rows = [steered_route(planner, exp2, rng, choose, args.as_the_loop,
                                      left=args.choose_late) for _ in range(args.routes)]
            r, t = sum(row.reached for row in rows), sum(row.touched for row in rows)
            print(f"{name}: generator seed {seed}: {r}/{len(rows)} reached, {t} touched", flush=True)
            total, reached, touched = total + len(rows), reached + r, touched + t
            times += [row.time_s for row in rows if row.reached]
        print(f"{name}: all: {reached}/{total} reached, {touched} touched"
              f" ({100.0 * touched / total:.1f} %); time a route (reached) mean {np.mean(times):.0f} s,"
              f" median {np.median(times):.0f} s")


if __name__ == "__main__":
    main()
