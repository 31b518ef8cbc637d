#!/usr/bin/env python3
"""Gait synthesis figures: solve time per gait, lazy cuts, and cost against the reference gaits.

    .venv/bin/python bench/gaits_synthesis.py [--repeat 3]

For each measured primitives file and each gait, the HiGHS BILP (eq. (2)-(3)) is solved with the
default objectives of `terresoro gaits synthesize`. Baselines measured in the same run:
  - time: brute-force enumeration of every simple cycle of up to 3 states (1240 cycles, the
    length of the reference T gaits), against the BILP restricted to the same length and the
    full BILP (up to 16 states, ~1e13 simple cycles: no enumeration is possible there);
  - cost: the authors' reference gaits scored with the same cost and constraints (lower is
    better; the difference ref - synth > 0 means the synthesized gait is better), and the rate
    of what each gait is for (T: cm/s along its heading, R: deg/s, from the exact SE(2) motion)
    as the ratio synthesized / reference.
"""
from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from terresoro.gaitlib import load_library  # noqa: E402
from terresoro.gaits.library import (DEFAULT_ROTATION, DEFAULT_TRANSLATION, compare_with_reference,  # noqa: E402
                                     synthesize_library)
from terresoro.gaits.synthesis import SynthesisError, evaluate, synthesize, synthesize_best_rate, synthesize_family  # noqa: E402
from terresoro.primitives import learn, read_primitives  # noqa: E402


def timed(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def brute_force(model, obj, max_len=3):
    best = None
    for n in range(2, max_len + 1):
        for combo in itertools.permutations(range(16), n):
            if combo[0] != min(combo):
                continue
            ev = evaluate(model, obj, combo)
            if ev.feasible and (best is None or ev.cost < best.cost):
                best = ev
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="solves per figure (median reported)")
    args = ap.parse_args()
    ref = load_library()
    print("solve time per gait (median of %d), lazy cuts; default objectives" % args.repeat)
    print(f"{'primitives':16s} {'gait':26s} {'states':>6s} {'cuts':>4s} {'solves':>6s} {'BILP s':>8s}")
    for name in ("terresoro-ns", "terresoro-exp2"):
        model = learn(read_primitives(REPO / "data" / "primitives" / f"{name}.csv"))
        jobs = [("R (rotation)", lambda: synthesize(model, DEFAULT_ROTATION)),
                ("T1 alone (paper)", lambda: synthesize(model, DEFAULT_TRANSLATION)),
                ("T1..T4 joint family", lambda: synthesize_family(model, DEFAULT_TRANSLATION)),
                ("T1 along +y, gamma=0", lambda: synthesize(model, replace(DEFAULT_TRANSLATION, gamma=0.0,
                                                                           eps=5.0, direction_deg=90))),
                ("R best rate", lambda: synthesize_best_rate(model, DEFAULT_ROTATION)),
                ("T1..T4 family best rate", lambda: synthesize_best_rate(model, DEFAULT_TRANSLATION, family=True))]
        for label, job in jobs:
            t, res = timed(job, args.repeat)
            print(f"{name:16s} {label:26s} {len(res.states):6d} {res.cuts:4d} {res.solves:6d} {t:8.3f}")

    print("\ntime baseline: brute force over all 1240 simple cycles of <= 3 states (same cost, same constraints)")
    model = learn(read_primitives(REPO / "data" / "primitives" / "terresoro-ns.csv"))
    for label, obj in (("T1", DEFAULT_TRANSLATION), ("R", DEFAULT_ROTATION)):
        o3 = replace(obj, max_length=3)
        tb, best = timed(lambda: brute_force(model, o3), 1)
        tm, res = timed(lambda: synthesize(model, o3), args.repeat)
        tf, full = timed(lambda: synthesize(model, obj), args.repeat)
        assert abs(best.cost - res.evaluation.cost) < 1e-7, (best, res.evaluation)
        print(f"  {label}: brute force {tb:.3f} s; BILP <=3 states {tm:.3f} s (ratio {tm / tb:.2f}, same optimum "
              f"{res.evaluation.cost:+.4f}); BILP <=16 states {tf:.3f} s (ratio {tf / tb:.2f}, cost "
              f"{full.evaluation.cost:+.4f})")

    print("\ncost against the reference gaits (same cost and constraints; gain = ref - synth, > 0 is better;"
          " rate ratio = synth / ref)")
    for name in ("terresoro-ns", "terresoro-exp2"):
        model = learn(read_primitives(REPO / "data" / "primitives" / f"{name}.csv"))
        for mode, cost in (("joint", "cycle"), ("shift", "cycle"), ("joint", "rate")):
            try:
                out = synthesize_library(model, permutations=mode, cost=cost)
            except SynthesisError as exc:
                print(f"  {name:15s} {mode:5s} {cost:5s} no library: {exc}")
                continue
            t_obj, r_obj = out.objectives
            for r in compare_with_reference(model, out.library, ref, t_obj, r_obj):
                ratio = r.synthesized_rate / r.reference_rate if r.reference_rate > 0 else float("nan")
                unit = "deg/s" if r.gait == "R" else "cm/s"
                print(f"  {name:15s} {mode:5s} {cost:5s} {r.gait:3s} ref {r.reference_cost:+.4f}"
                      f"{'' if r.reference_feasible else ' (infeasible)':13s} synth {r.synthesized_cost:+.4f}"
                      f"{'' if r.synthesized_feasible else ' (infeasible)':13s} gain {r.reference_cost - r.synthesized_cost:+.4f}"
                      f"  rate {r.reference_rate:+.3f} -> {r.synthesized_rate:+.3f} {unit:5s} ratio {ratio:5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
