"""What one simulated camera frame costs (render + localize) at several camera scales, and the
firmware speed-up --speed auto derives from it: the ceiling on simulation speed against real
time (baseline: real time = 30 frames per wall second, measured in the same run).

    .venv/bin/python bench/loop_frame_cost.py [--frames 90]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "host"))

from terresoro.localize.localizer import Localizer  # noqa: E402
from terresoro.localize.robot import load_robot  # noqa: E402
from terresoro.plan.world import load_world  # noqa: E402
from terresoro.sim.harness import make_camera  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--world", default="worlds/world1.yaml")
    args = ap.parse_args()
    world, robot = load_world(args.world), load_robot(None)
    x, y, th = world.start
    print(f"{'scale':>5} {'size':>10} {'render ms':>9} {'localize ms':>11} {'frame ms':>8} "
          f"{'max x real time':>15} {'auto speed':>10}")
    for scale in (1.0, 0.5, 0.4):
        cam, ppc = make_camera(world, robot, seed=1, scale=scale)
        loc = Localizer(robot, ppc)
        tr = tl = 0.0
        for k in range(args.frames):
            t0 = time.process_time()
            img = cam.render((x + 0.02 * k, y, th + 0.1 * k), state=(k // 14) % 16,
                             motion=(0.6, 0.0, 2.0), t_s=k / 30)
            t1 = time.process_time()
            loc.update(img, k / 30)
            t2 = time.process_time()
            tr, tl = tr + t1 - t0, tl + t2 - t1
        per = (tr + tl) / args.frames
        print(f"{scale:5.2f} {img.shape[1]:>5}x{img.shape[0]:<4} {1e3 * tr / args.frames:9.2f} "
              f"{1e3 * tl / args.frames:11.2f} {1e3 * per:8.2f} {1 / (30 * per):15.1f} "
              f"{max(1, int(0.6 / (30 * per))):10d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
