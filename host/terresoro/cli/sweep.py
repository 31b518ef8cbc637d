"""CLI of experiment sweeps: `terresoro sweep` (terresoro.sweep; docs/sweep.md).

Thin: parse the grid (bad --world/--seeds/--set: one line, exit 2 before Ray starts), run it,
print the table, write the figure.
"""
from __future__ import annotations

import signal
import sys
from pathlib import Path

from terresoro.cli import CommandError


def build_grid(args):
    from terresoro.sweep.grid import Grid, GridError, parse_seeds
    from terresoro.sweep.settings import SettingError, parse_set, parse_value
    try:
        seeds = parse_seeds(args.seeds)
        sets = [parse_set(s) for s in args.set]
        fixed = {}
        if args.gaits:
            fixed["gaits"] = parse_value("gaits", args.gaits, where=f"--gaits {args.gaits}")
        if args.primitives:
            fixed["primitives"] = parse_value("primitives", ":".join(args.primitives),
                                              where=f"--primitives {' '.join(args.primitives)}")
        return Grid.build(args.world, seeds, sets, fixed=fixed)
    except (GridError, SettingError) as exc:
        raise CommandError(str(exc)) from None


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def cmd_sweep(args) -> int:
    if args.workers is not None and args.workers < 1:
        raise CommandError(f"--workers {args.workers}: must be >= 1")
    grid = build_grid(args)
    from terresoro.sweep.figure import plot
    from terresoro.sweep.runner import SweepError, run_sweep
    from terresoro.sweep.table import constant_settings, format_table, stats
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CommandError(f"--out {out}: exists and is not a folder")
    # SIGTERM (a job scheduler's stop, `kill`) ends the sweep as Ctrl-C does: the runs in
    # flight are cancelled, the finished ones written, and a local Ray is shut down.
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        result = run_sweep(grid, out, workers=args.workers, address=args.address,
                           progress=not args.quiet)
    except SweepError as exc:
        raise CommandError(str(exc)) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    rows = stats(grid, result.records)
    shared = " ".join(filter(None, [constant_settings(grid)] + [f"{k}={v}" for k, v in grid.runs[0].fixed]))
    if shared:
        print(f"every run: {shared}")
    print(format_table(rows))
    missing = len(grid.runs) - len(result.records)
    print(f"{len(result.records)}/{len(grid.runs)} runs ({result.skipped} from earlier calls, "
          f"{result.ran} run now in {result.wall_s:.1f} s wall)"
          + (f"; {missing} not run (interrupted)" if missing else ""))
    if rows and not args.no_figure:
        plot(rows, out / "sweep.png", title=f"every run: {shared}" if shared else "")
    print(f"output: {out}/ (results.csv, timing.csv{'' if args.no_figure else ', sweep.png'}, runs/)")
    if result.interrupted:
        print("terresoro sweep: interrupted; call again to run the rest", file=sys.stderr)
        return 130
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("sweep", help="a grid of simulator runs (worlds x settings x seeds) on Ray -> results.csv")
    p.add_argument("--world", action="append", required=True, metavar="W",
                   help="world file; repeat for more worlds")
    p.add_argument("--seeds", required=True, help="seeds: N, N-M or a comma list of them (1-20, 1,5,9-12)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2",
                   help="vary a run option (a field of terresoro.loop.session.Options, e.g. "
                        "replan_every=5,10,20, camera_scale=0.4, goal=22:78); repeat for a grid")
    p.add_argument("--gaits", help="gait library of every run (default gaits/sim.json)")
    p.add_argument("--primitives", action="append",
                   help="primitives CSV of the simulator's truth model for every run (repeatable)")
    p.add_argument("--out", required=True, help="sweep folder: results.csv, timing.csv, sweep.png, runs/")
    p.add_argument("--address", help="an existing Ray cluster (e.g. auto, HOST:6379, ray://HOST:10001);"
                                     " default: a local Ray on this machine's cores")
    p.add_argument("--workers", type=int, help="runs at once (default: the CPUs of the local Ray or the cluster)")
    p.add_argument("--no-figure", action="store_true", help="skip sweep.png")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=cmd_sweep)
