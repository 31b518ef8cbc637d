#!/usr/bin/env python3
"""The whole gait pipeline in simulation, then the closed loop with the new library in World 1.

    .venv/bin/python bench/gaits_end_to_end.py [--out /tmp/gaits-e2e] [--seed 1] [--no-baseline]

1. `gaits euler --sim`: 5 Euler tours on the simulated robot -> tour.csv
2. `gaits learn`, `gaits synthesize` (defaults) -> gaits.json
3. `gaits characterize --sim`: 120 cycles per gait -> char.json
4. a native firmware built with char.json as its gait table (own build folder; the shared
   .pio/build is not touched)
5. `plan-and-send --sim --world worlds/world1.yaml --gaits char.json`
Baseline in the same run: step 5 with the simulator's default library (gaits/sim.json, the
authors' gaits characterized on the simulator) on a firmware built from the repo's platformio.ini.
Prints each step's wall time and the loop's figures, new / baseline as ratios. Takes several
minutes: the loop runs at the speed the renderer sustains (often 1x real time on 2 shared cores).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TERRESORO = str(REPO / ".venv" / "bin" / "terresoro")


def step(label, argv, env=None):
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        sys.exit(f"{label} failed (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    print(f"{label:34s} {dt:7.1f} s")
    return proc


def build_firmware(library: Path, build_dir: Path, conf: Path) -> Path:
    text = (REPO / "platformio.ini").read_text()
    conf.write_text(re.sub(r"(?m)^custom_gait_library\s*=.*$", f"custom_gait_library = {library}", text))
    env = dict(os.environ, PLATFORMIO_BUILD_DIR=str(build_dir))
    step(f"firmware with {library.name}", [str(REPO / "scripts" / "pio"), "run", "-s", "-e", "native",
                                           "-c", str(conf)], env)
    return build_dir / "native" / "terresoro-firmware"


def loop(label, library: Path, firmware: Path, out: Path, seed: int) -> dict:
    env = dict(os.environ, TERRESORO_FIRMWARE=str(firmware))
    step(label, [TERRESORO, "plan-and-send", "--world", "worlds/world1.yaml", "--sim", "--gaits", str(library),
                 "--seed", str(seed), "--out", str(out), "--quiet"], env)
    return json.loads((out / "summary.json").read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/gaits-e2e", help="working folder")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-baseline", action="store_true", help="skip the reference-library loop")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ref_fw = build_firmware(REPO / "gaits" / "reference.json", out / "fw-ref", out / "platformio-ref.ini")
    env = dict(os.environ, TERRESORO_FIRMWARE=str(ref_fw))
    s = str(args.seed)
    step("euler --sim (5 tours)", [TERRESORO, "gaits", "euler", "--seed", s, "--trials", "5", "--sim",
                                   "--out-primitives", str(out / "tour.csv"), "--no-progress"], env)
    step("learn", [TERRESORO, "gaits", "learn", str(out / "tour.csv"), "--out", str(out / "model.json")])
    syn = step("synthesize", [TERRESORO, "gaits", "synthesize", "--primitives", str(out / "tour.csv"),
                              "--out", str(out / "gaits.json"), "--name", "e2e", "--compare"])
    (out / "synthesize.txt").write_text(syn.stdout)
    step("characterize --sim (120 cycles)", [TERRESORO, "gaits", "characterize", "--library",
                                             str(out / "gaits.json"), "--cycles", "120", "--sim", "--seed", s,
                                             "--out", str(out / "char.json"), "--no-progress"], env)
    new_fw = build_firmware(out / "char.json", out / "fw-new", out / "platformio-new.ini")
    new = loop("plan-and-send, new library", out / "char.json", new_fw, out / "run-new", args.seed)
    base = None
    if not args.no_baseline:
        base = loop("plan-and-send, gaits/sim.json", REPO / "gaits" / "sim.json", ref_fw, out / "run-ref", args.seed)
    keys = ("reached", "collisions", "replans", "gait_cycles", "duration_s", "path_length_true_cm",
            "final_error_cm")
    print(f"\n{'World 1':24s} {'new library':>12s}" + (f" {'gaits/sim.json':>15s} {'ratio':>7s}" if base else ""))
    for k in keys:
        a = new.get(k)
        line = f"{k:24s} {str(round(a, 2) if isinstance(a, float) else a):>12s}"
        if base:
            b = base.get(k)
            ratio = (f"{a / b:7.2f}" if isinstance(a, (int, float)) and not isinstance(a, bool) and b else "")
            line += f" {str(round(b, 2) if isinstance(b, float) else b):>15s} {ratio:>7s}"
        print(line)
    return 0 if new["reached"] and not new["collisions"] else 1


if __name__ == "__main__":
    sys.exit(main())
