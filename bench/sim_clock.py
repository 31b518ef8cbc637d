"""Simulation speed of the lockstep clock against the free-running (--realtime) clock: the same
closed-loop task at each camera scale and frame rate, simulated seconds per wall second and per
CPU second in both modes, and their ratio (the free-running run is the baseline, measured in the
same invocation).

    .venv/bin/python bench/sim_clock.py                 # world1's task to its goal, scales 0.4 and 1.0, 30 and 6 fps
    taskset -c 0 .venv/bin/python bench/sim_clock.py    # on one core, as docs/simulator.md reports
    .venv/bin/python bench/sim_clock.py --max-sim-s 60 --scales 0.4 --fps 30

--realtime uses --speed auto (the fastest integer speed the renderer sustains, chosen from a
measured frame cost), as `plan-and-send --sim --realtime` does. --fps is the camera's frame rate,
which is the loop's feedback rate: 30 (the default, every frame of a 30 Hz camera) and 6 (the
paper's: its camera captured at 30 Hz and its pose feedback ran at 6 Hz, Sec. III-A). The
collision judge looks at 30 Hz whatever the frame rate (sim/harness.py JUDGE_PERIOD_MS).

Two figures per run: simulated seconds per wall second (what a user waits), and simulated
seconds per CPU second of this process and the firmware program together ("x one core"): on a
machine shared with other jobs the second is what the run would reach alone on one core, for
lockstep. (A free-running run cannot go faster than its --speed whatever the CPU, so its CPU
figure only says how much of a core it used.) Runs write no run.mcap unless --mcap: the
recording's cost is the recorder's, not the simulator's (about a third more per frame).
"""
from __future__ import annotations

import argparse
import resource
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "host"))

from terresoro.loop import session  # noqa: E402


def cpu_s() -> float:
    """CPU seconds of this process and its finished children (the firmware program)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def one(world, scale, fps, realtime, seed, max_sim_s, mcap):
    c0 = cpu_s()
    with tempfile.TemporaryDirectory() as tmp:
        s = session.run(session.Options(world=world, sim=True, seed=seed, out=tmp, camera_scale=scale,
                                        fps=fps, realtime=realtime, progress=False, report=False,
                                        max_duration_s=max_sim_s, mcap=mcap))
    s["cpu_s"] = cpu_s() - c0
    return s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="worlds/world1.yaml")
    ap.add_argument("--scales", type=float, nargs="+", default=[0.4, 1.0])
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--fps", type=float, nargs="+", default=[30.0, 6.0])
    ap.add_argument("--max-sim-s", type=float, default=1200.0,
                    help="simulated seconds per run (the run is cut there if not at the goal)")
    ap.add_argument("--mcap", action="store_true", help="write run.mcap too (the default run's recording)")
    args = ap.parse_args()
    print(f"{'scale':>5} {'fps':>3} {'mode':>9} {'sim s':>7} {'wall s':>7} {'x real time':>11} {'cpu s':>6} "
          f"{'x one core':>10} {'speed':>5} {'lag max s':>9}  ratio lockstep / free-running (wall)")
    for scale, fps in ((sc, f) for sc in args.scales for f in args.fps):
        rows = {}
        for realtime in (True, False):
            s = one(args.world, scale, fps, realtime, args.seed, args.max_sim_s, args.mcap)
            rows[realtime] = s
            print(f"{scale:5.2f} {fps:3g} {'realtime' if realtime else 'lockstep':>9} {s['duration_s']:7.1f} "
                  f"{s['duration_wall_s']:7.1f} {s['realtime_factor']:11.2f} {s['cpu_s']:6.1f} "
                  f"{s['duration_s'] / s['cpu_s']:10.1f} {str(s.get('speed')):>5} "
                  f"{s.get('lag_s_max', 0):9.2f}", flush=True)
        print(f"{scale:5.2f} {fps:3g} {'':>9} {'':>7} {'':>7} {'':>11} {'':>6} {'':>10} {'':>5} {'':>9}  "
              f"{rows[False]['realtime_factor'] / rows[True]['realtime_factor']:.2f}x", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
