"""What one simulated camera frame costs (render + localize) at several camera scales: CPU ms per
frame, each as a ratio to a baseline measured in the same run, and the ceiling it puts on a
lockstep simulation (nothing else waits: 1 / (30 x frame cost) times real time, one core).

    .venv/bin/python bench/loop_frame_cost.py [--frames 200]

baseline  a bare cv2.cvtColor(BGR2HSV) + cv2.inRange of the full frame (the least any colour
          segmentation of that frame costs), as bench/localize_speed.py uses.
render    OverheadCamera.render as the simulator calls it (reuse_buffers): the last frame's
          tether and robot region put back, tether, robot (motion blur), noise.
localize  Localizer.update on that frame, tracking.

CPU time (time.process_time), not wall time: on a shared machine wall figures say more about
the other jobs than about this code. Every figure is the best of --repeats passes.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "host"))

from terresoro.localize.localizer import Localizer  # noqa: E402
from terresoro.localize.robot import load_robot  # noqa: E402
from terresoro.plan.world import load_world  # noqa: E402
from terresoro.sim.harness import make_camera  # noqa: E402


def one_pass(world, robot, scale, frames, motion):
    """CPU seconds per frame: (baseline, render, localize)."""
    x, y, th = world.start
    cam, ppc = make_camera(world, robot, seed=1, scale=scale, reuse_buffers=True)   # as SimRig
    loc = Localizer(robot, ppc)
    low, high = robot.hsv_low, robot.hsv_high
    tb = tr = tl = 0.0
    for k in range(frames):
        t0 = time.process_time()
        img = cam.render((x + 0.02 * k, y, th + 0.1 * k), state=(k // 14) % 16,
                         motion=motion, t_s=k / 30)
        t1 = time.process_time()
        loc.update(img, k / 30)
        t2 = time.process_time()
        cv2.inRange(cv2.cvtColor(img, cv2.COLOR_BGR2HSV), low, high)
        t3 = time.process_time()
        tr, tl, tb = tr + t1 - t0, tl + t2 - t1, tb + t3 - t2
    return tb / frames, tr / frames, tl / frames, img.shape


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--world", default="worlds/world1.yaml")
    ap.add_argument("--scales", type=float, nargs="+", default=[1.0, 0.5, 0.4])
    ap.add_argument("--motion", type=float, nargs=3, default=[0.6, 0.0, 2.0],
                    metavar=("VX_CM_S", "VY_CM_S", "OMEGA_DEG_S"),
                    help="robot velocity for motion blur (default: a slow gait's)")
    args = ap.parse_args()
    if args.frames < 1 or args.repeats < 1:
        print("loop_frame_cost: --frames and --repeats must be at least 1", file=sys.stderr)
        return 2
    world, robot = load_world(args.world), load_robot(None)
    cv2.setNumThreads(1)     # one core, as the target is stated
    print(f"{'scale':>5} {'size':>10} {'baseline ms':>11} {'render ms':>9} {'x base':>6} "
          f"{'localize ms':>11} {'x base':>6} {'frame ms':>8} {'x base':>6} {'max x real time':>15}")
    for scale in args.scales:
        runs = [one_pass(world, robot, scale, args.frames, tuple(args.motion))
                for _ in range(args.repeats)]
        base = min(r[0] for r in runs)
        rend = min(r[1] for r in runs)
        loca = min(r[2] for r in runs)
        frame = min(r[1] + r[2] for r in runs)
        shape = runs[0][3]
        print(f"{scale:5.2f} {shape[1]:>5}x{shape[0]:<4} {1e3 * base:11.2f} {1e3 * rend:9.2f} "
              f"{rend / base:6.2f} {1e3 * loca:11.2f} {loca / base:6.2f} {1e3 * frame:8.2f} "
              f"{frame / base:6.2f} {1 / (30 * frame):15.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
