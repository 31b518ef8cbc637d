"""Replan time of the chance-constrained search against the margin search, in the same run.

    .venv/bin/python bench/plan_replan.py [--gaits gaits/sim.json] [--every 8] [--repeats 3]
        [--clock cpu|wall]

For each world (the paper's three and the maze), with the loop's library (gaits/sim.json by
default): the first plan's predicted poses, every ``--every`` cycles, perturbed as a tracking
error would (1 cm, 5 deg, fixed seed), are the replan starts. Each start is planned by

  - *margin*: the classic loop's planner (the world's c-space grown by the loop's 3.5 cm margin,
    objective cycles) -- the current search, the baseline;
  - *chance*: the uncertainty loop's planner (chance check at the world's epsilon, objective
    time).

Both reuse their cost-to-go (a replan to the same goal only searches). Printed: p50 / p95 /
max of the replan time (``Planner.plan``: the search and the plan's own risk) in ms, the
expansions, and p95 chance / p95 margin. Target: chance p95 at most 100 ms on one core. Starts
where a planner finds no plan are counted, not timed.

Each start is timed ``--repeats`` times and the least kept. ``--clock cpu`` (the default)
times with the process's CPU clock: on the shared machine the wall clock also counts the time
slices other jobs take (with a load average of 6-7 on 2 cores the same run's p95 varied 2x
from one run to the next), while "one core" is what the target asks. ``--clock wall`` for the
wall clock.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from terresoro.gaitlib import load_library  # noqa: E402
from terresoro.loop.session import DEFAULT_MARGIN_CM  # noqa: E402
from terresoro.plan import Planner, PlanningError, load_world  # noqa: E402

WORLDS = ["world1", "world2", "world3", "maze"]


def starts(planner, every, rng):
    plan = planner.plan()
    out = [planner.world.start]
    for p in plan.poses[every::every]:
        out.append((p.x_cm + rng.normal(0, 1.0), p.y_cm + rng.normal(0, 1.0),
                    p.theta_deg + rng.normal(0, 5.0)))
    return out


def timed(planner, pts, repeats=1, clock=time.process_time):
    times, exp, fails = [], [], 0
    for s in pts:
        best = None
        for _ in range(repeats):
            t0 = clock()
            try:
                plan = planner.plan(start=s)
            except PlanningError:
                plan = None
                break
            dt = clock() - t0
            best = dt if best is None else min(best, dt)
        if plan is None:
            fails += 1
            continue
        times.append(best)
        exp.append(plan.expansions)
    return np.array(times) * 1000.0, np.array(exp), fails


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gaits", default=str(REPO / "gaits" / "sim.json"))
    ap.add_argument("--every", type=int, default=8, help="a replan start every N cycles of the first plan")
    ap.add_argument("--worlds", nargs="+", default=WORLDS)
    ap.add_argument("--repeats", type=int, default=3, help="time each start this often, keep the least")
    ap.add_argument("--clock", choices=["cpu", "wall"], default="cpu")
    args = ap.parse_args()
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    library = load_library(args.gaits)
    print(f"gaits {library.name}; replan ms ({args.clock} clock, least of {args.repeats}) p50/p95/max"
          f" (expansions p95); ratio = chance p95 / margin p95")
    print(f"{'world':8} {'starts':>6}  {'margin p50/p95/max':>22} {'exp':>5} {'fail':>4}  "
          f"{'chance p50/p95/max':>22} {'exp':>5} {'fail':>4}  {'ratio':>5}")
    for name in args.worlds:
        world = load_world(REPO / "worlds" / f"{name}.yaml")
        d0 = world.planner["cost_decay_cm"] * math.log(1.0 / world.planner["occupancy_threshold"])
        margin = Planner(world, library, occupancy_threshold=math.exp(
            -(d0 + DEFAULT_MARGIN_CM) / world.planner["cost_decay_cm"]))
        chance = Planner(world, library, collision_check="chance", objective="time")
        pts = starts(chance, args.every, np.random.default_rng(1))
        tm, em, fm = timed(margin, pts, args.repeats, clock)
        tc, ec, fc = timed(chance, pts, args.repeats, clock)

        def fmt(t):
            return (f"{np.percentile(t, 50):6.1f}/{np.percentile(t, 95):6.1f}/{t.max():7.1f}"
                    if len(t) else f"{'-':>22}")
        ratio = np.percentile(tc, 95) / np.percentile(tm, 95) if len(tc) and len(tm) else float("nan")
        print(f"{name:8} {len(pts):6d}  {fmt(tm):>22} {np.percentile(em, 95) if len(em) else 0:5.0f} {fm:4d}  "
              f"{fmt(tc):>22} {np.percentile(ec, 95) if len(ec) else 0:5.0f} {fc:4d}  {ratio:5.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
