"""Steering's closed-loop routes with a perfect model: how often the exp2 robot touches on World 1
when the steering knows its gaits exactly and measures its pose every cycle.

    .venv/bin/python bench/steer_routes.py [--generator-seeds 0 1 2 3 4] [--routes 25] [--as-the-loop]

Each route: from the world's start, ``steer.choose`` from the true pose every cycle; each cycle a
draw from the chosen gait's Gaussian (exact SE(2) composition); touching where the hub comes
closer than the touch distance (spread_judges.steered_route, the judge of test_plan_steer's
test_steering_takes_the_exp2_robot_through_world1_without_touching, whose 20 routes are
generator seed 0's). What is left is the robot's own spread, not the loop's estimates.
``--as-the-loop``: choose as the loop does, at each cycle's end for the cycle after the running
one, from the pose predicted at the running cycle's end with that cycle's spread added
(uncertain.py's _steer_ahead), rather than from the pose at the start of the cycle chosen.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "host"))     # the tests' judge and the exp2 library

from spread_judges import exp2_library, steered_route   # noqa: E402
from terresoro.plan import Planner, load_world        # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generator-seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--routes", type=int, default=25, help="routes per generator seed")
    ap.add_argument("--as-the-loop", action="store_true",
                    help="choose one cycle ahead, from the pose predicted at the running"
                         " cycle's end")
    args = ap.parse_args()
    if args.routes < 1:
        ap.error(f"--routes must be at least 1, not {args.routes}")
    world = load_world(REPO / "worlds" / "world1.yaml")
    exp2 = exp2_library()
    planner = Planner(world, exp2, collision_check="chance")
    total = reached = touched = 0
    for seed in args.generator_seeds:
        rng = np.random.default_rng(seed)
        rows = [steered_route(planner, exp2, rng, args.as_the_loop) for _ in range(args.routes)]
        r, t = sum(a for a, _ in rows), sum(b for _, b in rows)
        print(f"generator seed {seed}: {r}/{len(rows)} reached, {t} touched")
        total, reached, touched = total + len(rows), reached + r, touched + t
    print(f"all: {reached}/{total} reached, {touched} touched ({100.0 * touched / total:.1f} %)")


if __name__ == "__main__":
    main()
