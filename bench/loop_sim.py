"""Closed loop on the simulator over many seeds per world: success, collisions, replans, gait
cycles, path length against the planned one, and simulated time against wall time.

    .venv/bin/python bench/loop_sim.py                     # 20 seeds x world1..3 (long: ~1 min a run)
    .venv/bin/python bench/loop_sim.py --seeds 3 --worlds world1 --camera-scale 0.5

Each run is `terresoro plan-and-send --sim` with the defaults (gaits/sim.json, replan at a gait
switch over 3 cm and every 10 cycles). The baseline of the speed figure is real time (factor 1),
measured in the same run as simulated seconds per wall second.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "host"))

from terresoro.loop import session  # noqa: E402


def report(world, rows) -> None:
    ok = [r for r in rows if r["reached"]]
    nan = float("nan")
    print(f"== {world}: success {len(ok)}/{len(rows)}, runs with collisions "
          f"{sum(1 for r in rows if r['collisions'])}/{len(rows)}, replans mean "
          f"{statistics.mean(r['replans'] for r in rows):.1f}, gait cycles mean (reached) "
          f"{statistics.mean(r['gait_cycles'] for r in ok) if ok else nan:.0f}, path actual/planned "
          f"(reached) {statistics.mean(r['path_length_true_cm'] / r['path_length_planned_cm'] for r in ok) if ok else nan:.2f}, "
          f"sim speed vs real time {statistics.mean(r['realtime_factor'] for r in rows):.2f}x "
          f"(min {min(r['realtime_factor'] for r in rows):.2f}x)", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--worlds", nargs="+", default=["world1", "world2", "world3"])
    ap.add_argument("--camera-scale", type=float, default=1.0)
    ap.add_argument("--gaits", help="gait library (default gaits/sim.json)")
    ap.add_argument("--speed", default="auto")
    ap.add_argument("--margin-cm", type=float, default=session.DEFAULT_MARGIN_CM, help="the loop's planning margin")
    ap.add_argument("--keep", help="copy the output folder of every run that failed or collided here")
    args = ap.parse_args()
    print(f"{'world':8} {'seed':>4} {'ok':>3} {'coll':>4} {'repl':>4} {'cyc':>4} {'path':>7} {'plan':>7} "
          f"{'sim_s':>7} {'wall_s':>7} {'rt':>5}  failure")
    rows = {w: [] for w in args.worlds}
    # Seed-major: after any number of seeds every world has as many runs (a partial bench is fair).
    try:
        run_all(args, rows)
    except KeyboardInterrupt:
        print("interrupted: figures over the runs done so far", flush=True)
    for world in args.worlds:
        if rows[world]:
            report(world, rows[world])
    return 0


def run_all(args, rows) -> None:
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for world in args.worlds:
            with tempfile.TemporaryDirectory() as tmp:
                opts = session.Options(world=f"worlds/{world}.yaml", sim=True, seed=seed, out=tmp,
                                       camera_scale=args.camera_scale, gaits=args.gaits,
                                       speed=args.speed, margin_cm=args.margin_cm,
                                       progress=False, report=bool(args.keep))
                s = session.run(opts)
                if args.keep and (not s["reached"] or s["collisions"]):
                    import shutil
                    shutil.copytree(tmp, Path(args.keep) / f"{world}-seed{seed}", dirs_exist_ok=True)
            rows[world].append(s)
            print(f"{world:8} {seed:4d} {int(s['reached']):3d} {s['collisions']:4d} {s['replans']:4d} "
                  f"{s['gait_cycles']:4d} {s.get('path_length_true_cm', 0):7.1f} "
                  f"{s['path_length_planned_cm'] or 0:7.1f} {s['duration_s']:7.1f} "
                  f"{s['duration_wall_s']:7.1f} {s['realtime_factor']:5.2f}  {s['failure'] or ''}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
