"""Localization and overhead-camera renderer speed, one core, with the pose error on the frames.

    .venv/bin/python bench/localize_speed.py [--frames 90]

For 1920x1080 (the paper's 9.406 px/cm) and 640x480 (4.7 px/cm, the same markers on a smaller
floor): ms per frame and fps for
  baseline   a bare cv2.cvtColor(BGR2HSV) + cv2.inRange on the full frame (the least any colour
             tracker that looks at the whole frame must do),
  tracking   Localizer.update on a moving robot with the tether (window search),
  reacquire  the same frames with the track forgotten before each one (whole-frame search that
             finds the robot from nothing),
  lost       frames without the robot (whole-frame search that finds nothing),
  render     OverheadCamera.render (tether on), and with motion blur,
each also as a ratio to the baseline measured in the same run (every figure is the best of three
passes' medians, so load from other jobs on a shared machine disturbs it less). Then the pose
error while tracking.
"""
from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np

from terresoro.localize import Localizer, load_robot
from terresoro.sim.camera import OverheadCamera


def per_frame_ms(fn, items, repeat=1):
    """Median ms per call over the items (each timed alone), best of `repeat` passes."""
    best = None
    for _ in range(repeat):
        times = []
        for it in items:
            t0 = time.perf_counter()
            fn(it)
            times.append(time.perf_counter() - t0)
        med = float(np.median(times)) * 1e3
        best = med if best is None else min(best, med)
    return best


def run(size, s, n, robot):
    w, h = size
    truths = [(0.3 * w / s + 0.1 * k, 0.4 * h / s + 0.05 * k, 10.0 + 0.5 * k) for k in range(n)]
    low, high = np.array(robot.hsv_low, np.uint8), np.array(robot.hsv_high, np.uint8)
    med = lambda v: float(np.median(v)) * 1e3
    best = {"render": math.inf, "base": math.inf, "track": math.inf}
    # Frame by frame, as a closed loop would: render, baseline, localize (each timed alone).
    # The machine is shared, so the pass is repeated and each figure's best median is kept.
    for rep in range(3):
        cam = OverheadCamera(robot, px_per_cm=s, size=size, target_cm=(0.8 * w / s, 0.8 * h / s),
                             seed=1)
        loc = Localizer(robot, s)
        loc.update(cam.render(truths[0], t_s=16.0), 0.0)     # first fix, not timed
        t_render, t_base, t_track, estimates, kept = [], [], [], [], []
        for k, p in enumerate(truths):
            t0 = time.perf_counter()
            f = cam.render(p, state=(k // 14) % 16, t_s=16.0 + 2 * k / 30)
            t1 = time.perf_counter()
            cv2.inRange(cv2.cvtColor(f, cv2.COLOR_BGR2HSV), low, high)
            t2 = time.perf_counter()
            estimates.append(loc.update(f, k / 30))
            t3 = time.perf_counter()
            t_render.append(t1 - t0)
            t_base.append(t2 - t1)
            t_track.append(t3 - t2)
            if len(kept) < 20:
                kept.append(f)      # a few frames for the whole-frame searches below
        for key, v in (("render", t_render), ("base", t_base), ("track", t_track)):
            best[key] = min(best[key], med(v))
    blur_ms = per_frame_ms(lambda p: cam.render(p, motion=(15.0, 5.0, 20.0)), truths[:30], repeat=3)
    empty = [cam.render((-100.0, -100.0, 0.0)) for _ in range(20)]
    statuses = [e.status for e in estimates]

    def reacquire(f):
        loc.reset()
        loc.update(f, 0.0)

    reacq_ms = per_frame_ms(reacquire, kept, repeat=3)
    lost_ms = per_frame_ms(lambda f: loc.update(f, 0.0), empty, repeat=3)

    dpos, dth = [], []
    for e, p in zip(estimates, truths):
        if e.pose is not None:
            dpos.append(math.hypot(e.pose[0] - p[0], e.pose[1] - p[1]))
            dth.append(abs((e.pose[2] - p[2] + 180) % 360 - 180))
    return dict(base=best["base"], track=best["track"], reacquire=reacq_ms, lost=lost_ms,
                render=best["render"], render_blur=blur_ms, statuses=statuses,
                dpos=np.array(dpos), dth=np.array(dth),
                visible=[e.markers_visible for e in estimates])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=90)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    robot = load_robot()
    print(f"OpenCV {cv2.__version__}, cv2.setNumThreads(1), {args.frames} frames per size; "
          f"ms per frame: the best of 3 passes' medians")
    for size, s in (((1920, 1080), 9.40609), ((640, 480), 4.7)):
        r = run(size, s, args.frames, robot)
        b = r["base"]
        print(f"\n{size[0]}x{size[1]} at {s} px/cm")
        print(f"  {'':24s} {'ms/frame':>9s} {'fps':>8s} {'x baseline':>11s}")
        for key, label in (("base", "baseline cvtColor+inRange"), ("track", "localize, tracking"),
                           ("reacquire", "localize, from nothing"), ("lost", "localize, lost"),
                           ("render", "render"), ("render_blur", "render, motion blur")):
            ms = r[key]
            print(f"  {label:24s} {ms:9.3f} {1000 / ms:8.0f} {ms / b:11.2f}")
        st = {k: r["statuses"].count(k) for k in ("tracking", "reacquired", "lost")}
        vis = np.bincount(r["visible"], minlength=5)
        print(f"  statuses while tracking: {st}; frames by markers used 4/3/2: "
              f"{vis[4]}/{vis[3]}/{vis[2]}")
        if len(r["dpos"]):
            print(f"  pose error: position mean {r['dpos'].mean():.3f} max {r['dpos'].max():.3f} cm;"
                  f" heading mean {r['dth'].mean():.3f} max {r['dth'].max():.3f} deg")
        budget = 1000 / 30
        print(f"  30 Hz budget {budget:.1f} ms: tracking uses {100 * r['track'] / budget:.1f}%, "
              f"a whole-frame search {100 * r['reacquire'] / budget:.1f}% of one core")


if __name__ == "__main__":
    main()
