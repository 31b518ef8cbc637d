"""Cost-to-go error and time: fast marching (scikit-fmm) against the 8-connected Dijkstra.

    .venv/bin/python bench/ctg_error.py

Exact reference: the open field with cost_weight 0, where the geodesic from the goal to every
free cell is the straight-line distance (the c-space there is the border's inflation only, and
the open field's free region is convex). Printed: median / 95th percentile / max of
(value - exact) / exact over the free cells more than 5 cm from the goal, for both methods, and
their times as a ratio against the Dijkstra measured in the same run (best of 5 each).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from terresoro.plan import load_world  # noqa: E402
from terresoro.plan.costmap import build_costmap, cost_to_go  # noqa: E402
from terresoro.plan.world import check_planner_params  # noqa: E402


def best(fn, n=5):
    out, times = None, []
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> int:
    world = load_world(REPO / "worlds" / "open.yaml")
    params = check_planner_params({**world.planner, "cost_weight": 1e-12}, "bench")
    cm = build_costmap(world, params)
    gx, gy = world.goal
    xs, ys = cm.centres()
    exact = np.hypot(xs - gx, ys - gy)
    far = ~cm.occupied & (exact > 5.0)
    print(f"open field, {cm.shape[1]}x{cm.shape[0]} cells of {cm.cell_cm} cm, goal ({gx}, {gy}),"
          f" {far.sum()} free cells > 5 cm from it")
    t_d, dij = best(lambda: cost_to_go(cm, world.goal, method="dijkstra"))
    for name in ("dijkstra", "fmm"):
        t, v = best(lambda: cost_to_go(cm, world.goal, method=name))
        err = (v[far] - exact[far]) / exact[far]
        print(f"{name:9} error median {np.median(err) * 100:+6.2f} %  p95 {np.percentile(err, 95) * 100:+6.2f} %"
              f"  max {err.max() * 100:+6.2f} %  min {err.min() * 100:+6.2f} %   time {t * 1000:6.1f} ms"
              f" = {t / t_d:4.2f}x dijkstra")
    return 0


if __name__ == "__main__":
    sys.exit(main())
