"""What recording a run costs: run.mcap's size per minute of run time at the default rates, and
the recorder's time per camera frame against the frame's own render + localize time, measured
in the same run (the baseline), and against the frame budget (1 / fps).

Three runs of the closed loop on the simulator (world1, a goal 16 cm away by default):
  sim default    camera at full HD (the simulator's default), written at 5 Hz (session.SIM_CAMERA_HZ)
                 and 960 px wide (session.SIM_CAMERA_MAX_WIDTH)
  sim 0.4 scale  camera at 0.4 of full HD (the tests' camera), 5 Hz, as it is
  hardware-like  camera at full HD, every frame at full size (the hardware default)

    .venv/bin/python bench/record_cost.py [--world worlds/world1.yaml --goal 22 78]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "host"))

from terresoro.localize.localizer import Localizer  # noqa: E402
from terresoro.loop import session  # noqa: E402
from terresoro.sim.harness import SimRig  # noqa: E402


class Timed:
    """Wraps a method of a class, adding its time to .total_s (the bench's own stopwatch)."""

    def __init__(self, cls, name):
        self.cls, self.name, self.orig, self.total_s, self.calls = cls, name, getattr(cls, name), 0.0, 0

        def timed(obj, *a, **kw):
            t0 = time.perf_counter()
            try:
                return self.orig(obj, *a, **kw)
            finally:
                self.total_s += time.perf_counter() - t0
                self.calls += 1
        setattr(cls, name, timed)

    def restore(self):
        setattr(self.cls, self.name, self.orig)


def one_run(args, scale: float, camera_hz, label: str, max_width="sim") -> dict:
    render, localize = Timed(SimRig, "next_frame"), Timed(Localizer, "update")
    sim_width = session.SIM_CAMERA_MAX_WIDTH
    if max_width != "sim":
        session.SIM_CAMERA_MAX_WIDTH = max_width     # the hardware default: full size
    try:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            summary = session.run(session.Options(
                world=args.world, sim=True, seed=args.seed, out=str(out), camera_scale=scale,
                progress=False, goal=tuple(args.goal), report=False, mcap_camera_hz=camera_hz))
            size = (out / "run.mcap").stat().st_size
            log = (out / "log.jsonl").stat().st_size
    finally:
        render.restore()
        localize.restore()
        session.SIM_CAMERA_MAX_WIDTH = sim_width
    frames = summary["frames"]
    minutes = summary["duration_s"] / 60.0
    return {"label": label, "scale": scale, "camera_hz": camera_hz, "frames": frames,
            "camera_frames": summary["mcap_camera_frames"], "duration_s": summary["duration_s"],
            "mcap_mb": size / 1e6, "mcap_mb_per_min": size / 1e6 / minutes, "log_mb_per_min": log / 1e6 / minutes,
            "render_ms": 1e3 * render.total_s / max(render.calls, 1),
            "localize_ms": 1e3 * localize.total_s / max(localize.calls, 1),
            "record_ms": 1e3 * summary["mcap_cost_s"] / frames,
            "jpeg_ms": 1e3 * summary["mcap_encode_s"] / max(summary["mcap_camera_frames"], 1),
            "dropped": summary["mcap_camera_dropped"], "fps": args.fps}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--world", default="worlds/world1.yaml")
    ap.add_argument("--goal", nargs=2, type=float, default=(22.0, 78.0))
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--json", action="store_true", help="also print the figures as JSON")
    args = ap.parse_args()
    rows = [one_run(args, 1.0, None, "sim default"), one_run(args, 0.4, None, "sim 0.4 scale"),
            one_run(args, 1.0, args.fps, "hardware-like", max_width=None)]
    print(f"{'run':14} {'scale':>5} {'cam Hz':>6} {'frames':>6} {'run s':>6} {'MB':>6} {'MB/min':>7}"
          f" {'render ms':>9} {'localize ms':>11} {'record ms':>9} {'rec/(r+l)':>9} {'rec/budget':>10}"
          f" {'jpeg ms':>7} {'jpeg/(r+l)':>10} {'jpeg/budget':>11} {'cam dropped':>11}")
    for r in rows:
        base = r["render_ms"] + r["localize_ms"]
        budget = 1e3 / r["fps"]
        hz = f"{session.SIM_CAMERA_HZ:g}" if r["camera_hz"] is None else f"{r['camera_hz']:g}"
        print(f"{r['label']:14} {r['scale']:5.1f} {hz:>6} {r['frames']:6d} {r['duration_s']:6.1f}"
              f" {r['mcap_mb']:6.1f} {r['mcap_mb_per_min']:7.1f} {r['render_ms']:9.2f} {r['localize_ms']:11.2f}"
              f" {r['record_ms']:9.2f} {r['record_ms'] / base:9.3f} {r['record_ms'] / budget:10.3f}"
              f" {r['jpeg_ms']:7.2f} {r['jpeg_ms'] / base:10.3f} {r['jpeg_ms'] / budget:11.3f}"
              f" {r['dropped']:5d}/{r['dropped'] + r['camera_frames']:<5d}")
    print("record ms: the loop thread's time per frame in the recorder (records to channels, the frame"
          " handed to the JPEG thread); jpeg ms: the JPEG thread's time per camera frame written (encode +"
          " write, on another core); (r+l): the same run's render + localize per frame; budget: 1/fps."
          " log.jsonl for comparison: " + ", ".join(f"{r['log_mb_per_min']:.2f} MB/min" for r in rows))
    if args.json:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
