"""Closed loop on the simulator over many seeds per world, through `terresoro sweep`: success,
collisions, replans, gait cycles, time to goal, path length against the planned one, and
simulated time against wall time.

    .venv/bin/python bench/loop_sim.py                     # 20 seeds x world1..3, paper tasks
    .venv/bin/python bench/loop_sim.py --seeds 3 --worlds world1 --camera-scale 0.4 --workers 2
    .venv/bin/python bench/loop_sim.py --out out/bench     # keep every run's folder (resumable)

Each run is `terresoro plan-and-send --sim` with the defaults (gaits/sim.json, replan at a gait
switch over 3 cm and every 10 cycles), one Ray task each (terresoro.sweep). The baseline of the
speed figure is real time (factor 1): simulated seconds per wall second of each run, measured in
the same call, and the sweep's wall time against the sum of the runs' simulated time.
"""
from __future__ import annotations

import argparse
import csv
import statistics
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from terresoro.loop import session  # noqa: E402
from terresoro.sweep.grid import Grid  # noqa: E402
from terresoro.sweep.record import row  # noqa: E402
from terresoro.sweep.runner import run_sweep  # noqa: E402
from terresoro.sweep.table import format_table, stats  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--worlds", nargs="+", default=["world1", "world2", "world3"])
    ap.add_argument("--camera-scale", type=float, default=1.0)
    ap.add_argument("--gaits", help="gait library (default gaits/sim.json)")
    ap.add_argument("--margin-cm", type=float, default=session.DEFAULT_MARGIN_CM, help="the loop's planning margin")
    ap.add_argument("--workers", type=int, help="runs at once (default: this machine's cores)")
    ap.add_argument("--address", help="an existing Ray cluster instead of a local Ray")
    ap.add_argument("--out", help="sweep folder to keep (default: a temporary one, removed)")
    args = ap.parse_args()
    fixed = {"camera_scale": args.camera_scale, "margin_cm": args.margin_cm}
    if args.gaits:
        fixed["gaits"] = args.gaits
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    grid = Grid.build([str(REPO / "worlds" / f"{w}.yaml") for w in args.worlds], seeds, [], fixed=fixed)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or tmp)
        result = run_sweep(grid, out, workers=args.workers, address=args.address)
        timing = {r["run"]: r for r in csv.DictReader(open(out / "timing.csv"))}
    if result.interrupted:
        print("interrupted: figures over the runs done so far", flush=True)
    print(f"{'world':8} {'seed':>4} {'ok':>3} {'coll':>4} {'repl':>4} {'cyc':>4} {'path':>7} {'plan':>7} "
          f"{'sim_s':>7} {'wall_s':>7} {'rt':>6}  failure")
    recs = [result.records[r.name] for r in grid.runs if r.name in result.records]
    for rec in recs:
        r, t = row(rec, ()), timing[rec["run"]]
        print(f"{r['world']:8} {r['seed']:4d} {int(r['reached']):3d} {_n(r['collisions'], 'd', 4)} "
              f"{_n(r['replans'], 'd', 4)} {_n(r['gait_cycles'], 'd', 4)} {_n(r['path_length_cm'], '.1f', 7)} "
              f"{_n(r['path_length_planned_cm'], '.1f', 7)} {_n(r['duration_s'], '.1f', 7)} "
              f"{_n(_f(t['duration_wall_s']), '.1f', 7)} {_n(_f(t['realtime_factor']), '.2f', 6)}  {r['failure'] or ''}")
    print()
    print(format_table(stats(grid, result.records)))
    for world in grid.worlds:
        mine = [rec for rec in recs if rec["world"] == world]
        ok = [rec["summary"] for rec in mine if (rec.get("summary") or {}).get("reached")]
        rts = [_f(timing[rec["run"]]["realtime_factor"]) for rec in mine]
        rts = [v for v in rts if v is not None]
        ratio = [s["path_length_actual_cm"] / s["path_length_planned_cm"] for s in ok
                 if s.get("path_length_actual_cm") and s.get("path_length_planned_cm")]
        print(f"== {world}: path actual/planned (reached) {statistics.mean(ratio) if ratio else float('nan'):.2f}, "
              f"sim speed vs real time {statistics.mean(rts) if rts else float('nan'):.2f}x "
              f"(min {min(rts) if rts else float('nan'):.2f}x) per run")
    sim_total = sum((result.records[n].get("summary") or {}).get("duration_s") or 0.0 for n in result.ran_names)
    if result.ran:
        print(f"== sweep: {result.ran} runs in {result.wall_s:.1f} s wall on {args.workers or 'all'} workers; "
              f"{sim_total:.0f} s simulated = {sim_total / result.wall_s:.1f}x real time overall")
    return 130 if result.interrupted else 0


def _f(text):
    return float(text) if text not in ("", None) else None


def _n(v, fmt, width):
    return f"{v:{width}{fmt}}" if v is not None else f"{'-':>{width}}"


if __name__ == "__main__":
    sys.exit(main())
