"""The classic loop against the uncertainty loop on the simulator, over seeds, in one run.

    .venv/bin/python bench/loop_uncertainty.py --seeds 20 --jobs 2 [--cases world1 mismatch_ref ...]
        [--loops classic uncertainty] [--csv rows.csv]
    .venv/bin/python bench/loop_uncertainty.py --table rows.csv     # the table of a (partial) run
    .venv/bin/python bench/loop_uncertainty.py --cases mismatch_exp2 --loops uncertainty --gaits exp2.json
        # the loop given the robot's own library (terresoro sim-characterize --primitives ...)

Cases (issue 13's acceptance):
  world1, world2, world3   the paper's tasks, planning with gaits/sim.json (matched model)
  world2_long              World 2 from its right end to its top-left
  mismatch_exp2            world1, the simulator's truth from terresoro-exp2.csv (about three
                           times noisier than NS), planning with gaits/sim.json
  mismatch_ref             world1, planning with gaits/reference.json on the default robot
For the mismatch cases the uncertainty loop runs each seed twice: once from the case's
library, writing what it learned (--learn-out), then from that learned library ("2nd").

Per case and loop: reached, runs with a collision, replans (mean), runs that steered (cycle by
cycle, loop/uncertain.py), time to the goal against
the first plan's own prediction (mean, reached runs), gait cycles. The lockstep simulator
clock makes every run a function of its seed; the machine's load changes only the wall time.
Every run's row is appended to the CSV (``--csv``, default ``loop_uncertainty.csv`` in the
working folder; an existing file is refused) the moment it ends, so a long run that is stopped
keeps what it did. Jobs go seed by seed over every case, so a partial run covers all cases.
"""
from __future__ import annotations

import argparse
import csv
import statistics
import sys
import tempfile
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import NamedTuple

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from terresoro.gaitlib import GaitLibraryError, load_library  # noqa: E402
from terresoro.loop import session  # noqa: E402

CASES = {
    "world1": dict(world="world1"),
    "world2": dict(world="world2"),
    "world3": dict(world="world3"),
    "world2_long": dict(world="world2", start=(180.0, 25.0, 180.0), goal=(28.0, 95.0)),
    "mismatch_exp2": dict(world="world1", primitives=[str(REPO / "data/primitives/terresoro-exp2.csv")]),
    "mismatch_ref": dict(world="world1", gaits=str(REPO / "gaits/reference.json")),
}
MISMATCH = ("mismatch_exp2", "mismatch_ref")


class Job(NamedTuple):
    case: str
    loop: str
    seed: int
    camera_scale: float
    learn_from: str | None          # a second run: the library its first run learned
    steer_by: str
    gaits: str | None = None        # a first run: this library instead of the case's


def one(job):
    case, loop, seed, camera_scale, learn_from, steer_by, gaits = Job(*job)
    c = dict(CASES[case])
    world = c.pop("world")
    if gaits is not None:
        c["gaits"] = gaits
    with tempfile.TemporaryDirectory() as tmp:
        learned = str(Path(tmp) / "learned.json")
        extra = {}
        if loop == "uncertainty" and case in MISMATCH and learn_from is None:
            extra["learn_out"] = learned
        if learn_from is not None:
            c["gaits"] = learn_from
        if loop == "uncertainty":
            extra["steer_by"] = steer_by
        opts = session.Options(world=str(REPO / "worlds" / f"{world}.yaml"), sim=True, seed=seed,
                               out=tmp, camera_scale=camera_scale, progress=False, report=False,
                               loop=loop, **c, **extra)
        try:
            s = session.run(opts)
        except session.SessionError as exc:
            return dict(case=case, loop=loop, seed=seed, error=str(exc))
        row = dict(case=case, loop=loop, seed=seed, reached=s["reached"], failure=s["failure"],
                   collisions=s["collisions"], replans=s["replans"], steers=s.get("steers", 0),
                   cycles=s["gait_cycles"],
                   duration_s=s["duration_s"], predicted_s=s.get("predicted_time_s"),
                   second=learn_from is not None)
        if "learn_out" in extra and Path(learned).is_file():
            keep = Path(tempfile.gettempdir()) / f"terresoro-learned-{case}-{seed}.json"
            keep.write_text(Path(learned).read_text())
            row["learned"] = str(keep)
        return row


FIELDS = ["case", "loop", "seed", "second", "reached", "failure", "collisions", "replans", "steers",
          "cycles", "duration_s", "predicted_s", "error"]


def read_rows(path):
    """The rows of a CSV this bench wrote, typed back."""
    rows = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = dict(case=r["case"], loop=r["loop"], seed=int(r["seed"]), second=r["second"] == "True")
            if r.get("error"):
                row["error"] = r["error"]
            else:
                row.update(reached=r["reached"] == "True", failure=r["failure"] or None,
                           collisions=int(r["collisions"]), replans=int(r["replans"]),
                           steers=int(r.get("steers") or 0), cycles=int(r["cycles"]),
                           duration_s=float(r["duration_s"]),
                           predicted_s=float(r["predicted_s"]) if r["predicted_s"] else None)
            rows.append(row)
    return rows


def markdown(rows):
    """The table as markdown (docs/closed-loop.md), with the seeds each row covers."""
    keys = sorted({(r["case"], r["loop"], r.get("second", False)) for r in rows},
                  key=lambda k: (list(CASES).index(k[0]), k[1], k[2]))
    print("| case | loop | seeds | reached | runs with a collision | replans (mean) "
          "| runs that steered | t/pred (mean, reached) | time s (mean, reached) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for case, loop, second in keys:
        mine = [r for r in rows if (r["case"], r["loop"], r.get("second", False)) == (case, loop, second)]
        rs = [r for r in mine if "error" not in r]
        errs = len(mine) - len(rs)
        ok = [r for r in rs if r["reached"]]
        seeds = sorted(r["seed"] for r in rs)
        span = "-" if not seeds else (f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else str(seeds[0]))
        ratios = [r["duration_s"] / r["predicted_s"] for r in ok if r.get("predicted_s")]
        reached = f"{len(ok)}/{len(rs)}" + (f" ({errs} errors)" if errs else "")
        coll = f"{sum(1 for r in rs if r['collisions'])}/{len(rs)}"
        replans = f"{statistics.mean(r['replans'] for r in rs):.2f}" if rs else "-"
        steered = f"{sum(1 for r in rs if r.get('steers'))}/{len(rs)}"
        ratio = f"{statistics.mean(ratios):.2f}" if ratios else "-"
        t = f"{statistics.mean(r['duration_s'] for r in ok):.0f}" if ok else "-"
        print(f"| {case} | {loop}{' 2nd' if second else ''} | {span} | {reached} | {coll} | "
              f"{replans} | {steered} | {ratio} | {t} |")


def summarise(rows):
    keys = sorted({(r["case"], r["loop"], r.get("second", False)) for r in rows},
                  key=lambda k: (list(CASES).index(k[0]), k[1], k[2]))
    print(f"\n{'case':14} {'loop':12} {'runs':>4} {'reached':>7} {'coll':>4} {'replans':>7} "
          f"{'t/pred':>6} {'t_s':>6} {'cycles':>6}")
    for case, loop, second in keys:
        rs = [r for r in rows if (r["case"], r["loop"], r.get("second", False)) == (case, loop, second)
              and "error" not in r]
        ok = [r for r in rs if r["reached"]]
        nan = float("nan")
        ratios = [r["duration_s"] / r["predicted_s"] for r in ok if r.get("predicted_s")]
        ratio = statistics.mean(ratios) if ratios else nan
        print(f"{case:14} {loop + (' 2nd' if second else ''):12} {len(rs):4d} {len(ok):4d}/{len(rs):<2d} "
              f"{sum(1 for r in rs if r['collisions']):4d} {statistics.mean(r['replans'] for r in rs) if rs else nan:7.1f} "
              f"{ratio:6.2f} {statistics.mean(r['duration_s'] for r in ok) if ok else nan:6.0f} "
              f"{statistics.mean(r['cycles'] for r in ok) if ok else nan:6.0f}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--loops", nargs="+", default=["classic", "uncertainty"], choices=session.LOOPS)
    ap.add_argument("--camera-scale", type=float, default=0.4)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--csv", default="loop_uncertainty.csv", help="every run's row, written as it ends")
    ap.add_argument("--table", metavar="CSV", help="print the table of an earlier run's CSV and exit")
    ap.add_argument("--markdown", action="store_true", help="with --table: as markdown")
    ap.add_argument("--steer-by", choices=("value", "field"), default="value",
                    help="the uncertainty loop's steering choice (plan-and-send --steer-by)")
    ap.add_argument("--gaits", metavar="L.json",
                    help="first runs plan with this library instead of their case's (second runs"
                         " with what the first learned, as ever)")
    args = ap.parse_args()
    if args.gaits:
        try:
            load_library(args.gaits)
        except GaitLibraryError as exc:
            ap.error(f"--gaits: {exc}")
        args.gaits = str(Path(args.gaits).resolve())       # the runs work in their own folders
    if args.table:
        try:
            (markdown if args.markdown else summarise)(read_rows(args.table))
        except (OSError, KeyError, ValueError) as exc:
            print(f"--table {args.table}: cannot read it: {exc}", file=sys.stderr)
            return 2
        return 0
    if Path(args.csv).exists():
        print(f"--csv {args.csv}: exists; give another file (or --table {args.csv} to see it)",
              file=sys.stderr)
        return 2
    out = open(args.csv, "w", newline="")
    writer = csv.DictWriter(out, fieldnames=FIELDS, extrasaction="ignore")
    writer.writeheader()
    out.flush()
    jobs = [Job(c, lp, seed, args.camera_scale, None, args.steer_by, args.gaits)
            for seed in range(args.first_seed, args.first_seed + args.seeds)
            for c in args.cases for lp in args.loops]
    rows = []
    print(f"{'case':14} {'loop':12} {'seed':>4} {'ok':>2} {'coll':>4} {'repl':>4} {'steer':>5} {'cyc':>4} "
          f"{'t_s':>6} {'pred_s':>6}  failure", flush=True)

    def show(r):
        rows.append(r)
        writer.writerow({k: r.get(k, "") for k in FIELDS})
        out.flush()
        if "error" in r:
            print(f"{r['case']:14} {r['loop']:12} {r['seed']:4d} error: {r['error']}", flush=True)
            return
        print(f"{r['case']:14} {r['loop'] + (' 2nd' if r['second'] else ''):12} {r['seed']:4d} "
              f"{int(r['reached']):2d} {r['collisions']:4d} {r['replans']:4d} {r.get('steers', 0):5d} {r['cycles']:4d} "
              f"{r['duration_s']:6.0f} {r['predicted_s'] or 0:6.0f}  {r['failure'] or ''}", flush=True)
    try:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            # at most --jobs at a time, so a second run (it learns from a first one) goes
            # ahead of the queue as soon as its first run is done
            pending, running, job_of = deque(jobs), set(), {}
            while pending or running:
                while pending and len(running) < args.jobs:
                    job = pending.popleft()
                    f = pool.submit(one, job)
                    running.add(f)
                    job_of[f] = job
                done, running = wait(running, return_when=FIRST_COMPLETED)
                for f in done:
                    try:
                        r = f.result()
                    except Exception as exc:       # a crashed run is a row, not the bench's end
                        job = job_of[f]
                        r = dict(case=job.case, loop=job.loop, seed=job.seed,
                                 second=job.learn_from is not None,
                                 error=f"{type(exc).__name__}: {exc}")
                    show(r)
                    if r.get("learned"):
                        pending.appendleft(Job(r["case"], "uncertainty", r["seed"], args.camera_scale,
                                               r["learned"], args.steer_by))
    except KeyboardInterrupt:
        print("interrupted: figures over the runs done so far", flush=True)
    out.close()
    summarise(rows)
    print(f"rows: {args.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
