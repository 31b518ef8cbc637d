#!/usr/bin/env python3
"""Latency of the hardware path, end to end, measured through the digital twin.

    .venv/bin/python bench/twin_latency.py [--seconds 30] [--camera-size 1920x1080] [--avr]

The twin (`terresoro twin --stamp-frames`, its own process) is the bench; this script is the
host and runs the hardware path's own pieces: the camera source on the twin's MJPEG URL with
the newest-frame grabber, the Localizer through the calibration the twin's camera has, and a
RobotLink on the twin's serial port. Both processes stamp with CLOCK_MONOTONIC, one clock for
the whole machine. The twin draws each frame's number into the frame, so the host knows which
capture it is looking at.

1. Frame -> command: the robot walks a plan; for every frame it processes the host sends one
   command (a GetStatus, standing in for the Stop or the new plan the loop would send). From
   the frame's capture instant (the twin's /truth) to the first byte of that command on the
   serial line (the twin's relay, /commands). Split into transport (capture -> the grabber has
   the decoded frame) and host (grabbed -> first byte: localize, decide, encode, write).
2. Pins -> pose: from a state change of the board's limb outputs (the twin's /transitions:
   the trace's firmware time through the firmware-clock tie) to the end of the first pose
   update on the host computed from a frame captured after it.

Baseline, measured in the same run: the camera's frame interval (1 / fps): the latency any
frame-based pipeline has at least half of on average, here as the unit the figures are given in.
"""
from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from terresoro.link import RobotLink                                   # noqa: E402
from terresoro.localize import Localizer, load_robot                     # noqa: E402
from terresoro.localize.capture import LatestFrameGrabber, open_camera  # noqa: E402
from terresoro.localize.plane import CameraModel, HomographyMapping      # noqa: E402
from terresoro.twin.twin import read_stamp                               # noqa: E402

TERRESORO = str(Path(sys.executable).with_name("terresoro"))


def get(url, path):
    with urllib.request.urlopen(url + path, timeout=10) as r:
        return json.loads(r.read())


def stats(values_s):
    v = np.asarray(values_s) * 1000.0
    return float(np.median(v)), float(np.percentile(v, 99)), len(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="how long the robot walks")
    ap.add_argument("--camera-size", default="1920x1080")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--avr", action="store_true", help="the uno image under simavr as the board")
    ap.add_argument("--world", default=str(REPO / "worlds" / "open.yaml"))
    args = ap.parse_args()

    cmd = [TERRESORO, "twin", "--world", args.world, "--stamp-frames", "--camera-size",
           args.camera_size, "--fps", str(args.fps)] + (["--avr"] if args.avr else [])
    twin = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = twin.stdout.readline().split()[1]
        url = twin.stdout.readline().split()[1]
        cam = get(url, "camera")
        camera = None if cam["matrix"] is None else CameraModel(np.array(cam["matrix"]), np.array(cam["dist"]))
        localizer = Localizer(load_robot(), HomographyMapping(cam["homography_px_to_cm"]), camera)
        link = RobotLink.open(port)
        grabber = LatestFrameGrabber(open_camera(url))
        t0 = grabber.source.t0
        link.send_plan([("T1", 10), ("R", 10), ("T2", 10), ("T3", 10), ("T4", 10)])
        processed = []                 # (stamp, t_grabbed, t_pose_done)
        t_end = time.monotonic() + args.seconds
        while time.monotonic() < t_end:
            item = grabber.get(timeout=5.0)
            if item is None:
                break
            _, t_rel, img = item
            stamp = read_stamp(img)
            localizer.update(img, t_rel)
            t_done = time.monotonic()
            link.status()              # the command this frame results in
            processed.append((stamp, t0 + t_rel, t_done))
        link.stop()
        time.sleep(0.3)
        truth = {f["frame"]: f for f in get(url, "truth?since=0")}
        commands = [t for t, kind in get(url, "commands?since=0") if kind == "get_status"]
        transitions = get(url, "transitions")
        twin_stats = get(url, "stats")
        grabber.close()
        link.close()
    finally:
        twin.send_signal(signal.SIGINT)
        twin.wait(timeout=10)

    # The GetStatus commands are this script's only ones after the plan: the n-th is frame n's.
    if len(commands) < len(processed):
        print(f"only {len(commands)} commands seen for {len(processed)} frames", file=sys.stderr)
        return 1
    cap_to_cmd, transport, host = [], [], []
    for (stamp, t_grab, _), t_cmd in zip(processed, commands[-len(processed):]):
        f = truth.get(stamp)
        if f is None:
            continue                   # older than the twin's truth ring
        cap_to_cmd.append(t_cmd - f["t_capture"])
        transport.append(t_grab - f["t_capture"])
        host.append(t_cmd - t_grab)
    # Pins -> pose: the first processed frame captured after the change.
    captures = sorted((truth[s]["t_capture"], t_done) for s, _, t_done in processed if s in truth)
    cap_t = np.array([c for c, _ in captures])
    pins_to_pose = []
    for t_pin, *_ in transitions:
        k = int(np.searchsorted(cap_t, t_pin))
        if 0 < k < len(captures):
            pins_to_pose.append(captures[k][1] - t_pin)
    period_ms = 1000.0 / args.fps
    fw = "uno image under simavr" if args.avr else "native program"
    print(f"twin ({fw}, camera {args.camera_size} at {args.fps:g} fps): {twin_stats['frames']} frames "
          f"rendered ({twin_stats['frames_late']} late), {len(processed)} processed by the host; "
          f"baseline frame interval {period_ms:.1f} ms")
    for name, v in (("frame capture -> first command byte", cap_to_cmd),
                    ("  of which capture -> frame grabbed (encode, HTTP, decode)", transport),
                    ("  of which grabbed -> first command byte (localize, send)", host),
                    ("pin change -> pose update showing it", pins_to_pose)):
        if not v:
            print(f"{name}: no samples")
            continue
        med, p99, n = stats(v)
        print(f"{name}: median {med:.1f} ms ({med / period_ms:.2f} frames), p99 {p99:.1f} ms "
              f"({p99 / period_ms:.2f} frames), n = {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
