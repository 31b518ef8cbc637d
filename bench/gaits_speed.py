#!/usr/bin/env python3
"""Speed and spread of the default (fastest) gaits against the authors' reference gaits, and solve times.

    .venv/bin/python bench/gaits_speed.py [--max-length 16] [--resampled 2] [PRIMITIVES.csv ...]

For each primitives set (default: data/primitives/*.csv, plus --resampled sets whose trials are
drawn again with replacement from each shipped set), the default `gaits synthesize` objectives are
solved; every figure comes from exact SE(2) composition of the set's mean primitives and the
propagated per-cycle covariance. Speeds of the reference T_k are along their nominal heading
90 (k-1) deg. Baseline in the same run: the paper's eq. (2) synthesis (`--cost cycle`) of the same
set, its CPU time, and the ratio of the two.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from terresoro.gaitlib import load_library  # noqa: E402
from terresoro.gaits.library import (best_ratios, compare_speeds, fastest_objectives,  # noqa: E402
                                     synthesize_fastest_library, synthesize_library)
from terresoro.gaits.synthesis import SynthesisError  # noqa: E402
from terresoro.primitives import PrimitivesTable, learn, read_primitives  # noqa: E402


def resampled(table: PrimitivesTable, seed: int) -> PrimitivesTable:
    rng = np.random.default_rng(seed)
    idx = np.concatenate([rng.choice(np.flatnonzero(table.edge == e), np.sum(table.edge == e)) for e in range(240)])
    return PrimitivesTable(table.trial[idx], table.edge[idx], table.motion[idx], source=f"{table.source} resampled {seed}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("primitives", nargs="*", help="primitives CSVs (default data/primitives/*.csv)")
    ap.add_argument("--max-length", type=int, default=16)
    ap.add_argument("--resampled", type=int, default=2, help="resampled sets per shipped set")
    args = ap.parse_args()
    paths = [Path(p) for p in args.primitives] or sorted((REPO / "data" / "primitives").glob("*.csv"))
    sets = []
    for p in paths:
        t = read_primitives(p)
        sets.append((p.name, t))
        sets += [(f"{p.stem} resampled {k}", resampled(t, k)) for k in range(1, args.resampled + 1)]
    ref = load_library()
    print("| primitives | gait | states | speed | unwanted /s | spread | ref. speed | ref. spread | ratio | "
          "MILP solves | measured | wall s | proven |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    summary = []
    for label, table in sets:
        model = learn(table)
        c0 = time.process_time()
        out = synthesize_fastest_library(model, fastest_objectives(model, ref, max_length=args.max_length))
        cpu = time.process_time() - c0
        c0 = time.process_time()
        try:
            synthesize_library(model)             # baseline: the paper's eq. (2) defaults
        except SynthesisError:
            pass                                  # (infeasible on exp2 at its eps: its time still counts)
        cpu_paper = time.process_time() - c0
        rows = compare_speeds(model, out.library, ref)
        for r in rows:
            res = out.results[r.gait]
            u = "cm/s" if r.kind == "translation" else "deg/s"
            print(f"| {label} | {r.gait} | {r.states} | {r.speed:.3f} {u} | {r.unwanted:.2f} | {r.spread:.4g} | "
                  f"{r.reference_speed:.3f} | {r.reference_spread:.4g} | {r.speed / r.reference_speed:.2f}x | "
                  f"{res.solves} | {res.candidates} | {res.solve_s:.1f} | "
                  f"{'yes' if res.band_exhausted else f'gap {100 * res.gap:.0f} %'} |", flush=True)
        ratios = best_ratios(rows)
        summary.append((label, ratios, cpu, cpu_paper))
    print("\n| primitives | fastest T / fastest ref. T | R / ref. R | synthesis CPU s | paper eq. (2) CPU s | ratio |")
    print("|---|---|---|---|---|---|")
    for label, ratios, cpu, cpu_paper in summary:
        print(f"| {label} | {ratios['translation']:.2f}x | {ratios['rotation']:.2f}x | {cpu:.1f} | {cpu_paper:.1f} | "
              f"{cpu / max(cpu_paper, 1e-9):.1f}x |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
