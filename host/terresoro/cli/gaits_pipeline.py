"""`terresoro gaits pipeline`: from a robot (or the simulator) to an uploaded-ready gait library.

Phases, each announced on stdout and each keeping what it wrote if a later one fails:

    1 tours         N Euler tours run on the robot             -> DIR/primitives.csv (after every tour)
    2 learn         per-edge mean and covariance                -> DIR/model.json
    3 synthesize    fastest R, T1..T4 (gaits/speed.py)          -> DIR/predicted.json, DIR/synthesis.md
    4 characterize  each gait N cycles through the firmware     -> DIR/library.json (hash printed)
    5 firmware      the firmware's gait table (its own generator); with --sim also the native
                    program built with it                       -> DIR/gait_table/, DIR/firmware-native/
    6 report        mean motion and spread ellipse per gait vs the reference gaits -> DIR/report.png

DIR must not exist yet (or be empty): nothing already on disk is written over.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from terresoro.cli import CommandError, argtypes

from .gaits import (GEN_GAIT_TABLE, REPO, _learn, _run, print_speed_gaits, synthesis_objectives,
                    synthesize_fastest_cli)

PHASES = ("tours", "learn", "synthesize", "characterize", "firmware", "report")


def add_parser(sub) -> None:
    p = sub.add_parser("pipeline", help="Euler tours -> primitives -> fastest gaits -> characterized library "
                                        "-> firmware table, in one command",
                       description="Learn a robot's gaits end to end: Euler-tour trials on the robot (or the "
                                   "simulator), learn the primitives, synthesize the fastest gaits, characterize "
                                   "each through the firmware, write the library and the firmware's gait table.")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--sim", action="store_true", help="the simulated robot (native firmware + truth model)")
    g.add_argument("--port", help="the robot's serial port (with --camera and --calibration)")
    p.add_argument("--camera", help="with --port: the overhead camera source (passed through to the camera rig)")
    p.add_argument("--calibration", help="with --port: the camera calibration file")
    p.add_argument("--out", required=True, help="output folder (must not exist or be empty)")
    p.add_argument("--trials", type=int, default=5, help="Euler tours (the paper ran 5)")
    p.add_argument("--cycles", type=int, default=120, help="characterization cycles per gait (the paper ran 120)")
    p.add_argument("--seed", type=int, default=0, help="seed of the tours and of the simulator")
    p.add_argument("--name", default="pipeline", help="library name")
    p.add_argument("--truth", nargs="+", metavar="PRIMITIVES_CSV", help="with --sim: the simulator's truth primitives")
    p.add_argument("--world", default=str(REPO / "worlds" / "open.yaml"), help="with --port: the world the camera sees")
    p.add_argument("--speed", default=None, help="with --sim: firmware speed-up (default 25)")
    p.add_argument("--no-build", action="store_true", help="with --sim: do not build the native program")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    # synthesis flags, the same as `gaits synthesize --cost speed`
    p.add_argument("--direction", type=argtypes.heading_deg, default=0.0,
                   help="T1's heading, deg (T_k: + 90 (k-1)), -360..360")
    p.add_argument("--cw", action="store_true", help="rotation gait turns clockwise")
    p.add_argument("--max-drift", type=float, default=None, help="T: |rotation| per second bound, deg/s (default 3)")
    p.add_argument("--max-translation", type=float, default=None, help="R: |translation| per second bound, cm/s (0.5)")
    p.add_argument("--max-spread-t", type=float, default=None, help="T: per-cycle spread bound, cm^2 (default: reference)")
    p.add_argument("--max-spread-r", type=float, default=None, help="R: per-cycle heading variance bound, deg^2")
    p.add_argument("--reference", default=str(REPO / "gaits" / "reference.json"),
                   help="the reference library (spread bounds and the report's comparison)")
    p.add_argument("--min-length", type=int, default=2, help="shortest cycle (states)")
    p.add_argument("--max-length", type=int, default=16, help="longest cycle (states)")
    p.set_defaults(func=cmd_pipeline)


class _Phase:
    """Prints '[k/6] name ...' and turns any failure inside into one CommandError naming the phase."""

    def __init__(self, k: int, name: str, what: str, kept: list[Path]):
        self.k, self.name, self.what, self.kept = k, name, what, kept

    def __enter__(self):
        print(f"[{self.k}/{len(PHASES)}] {self.name}: {self.what}", flush=True)
        return self

    def __exit__(self, etype, exc, tb):
        if exc is None:
            return False
        if isinstance(exc, KeyboardInterrupt):
            return False
        msg = str(exc) if isinstance(exc, CommandError) else f"{type(exc).__name__}: {exc}"
        kept = ", ".join(str(p) for p in self.kept if p.exists()) or "nothing"
        raise CommandError(f"pipeline phase {self.k} '{self.name}' failed: {msg} (kept: {kept})") from None


def _check_args(args) -> Path:
    if args.trials < 1:
        raise CommandError(f"--trials must be >= 1, got {args.trials}")
    if args.cycles < 2:
        raise CommandError(f"--cycles must be >= 2 (a covariance needs two cycles), got {args.cycles}")
    if args.port:
        if not args.camera:
            raise CommandError("--port needs --camera SRC (the overhead camera) and --calibration FILE")
        if not args.calibration:
            raise CommandError("--port needs --calibration FILE (the camera calibration)")
        if not Path(args.calibration).is_file():
            raise CommandError(f"--calibration {args.calibration}: file not found")
    elif args.camera or args.calibration:
        raise CommandError("--camera and --calibration go with --port (the simulator renders its own camera)")
    if args.truth and not args.sim:
        raise CommandError("--truth goes with --sim")
    for f in args.truth or []:
        if not Path(f).is_file():
            raise CommandError(f"--truth {f}: primitives file not found")
    if args.reference != "none" and not Path(args.reference).is_file():
        raise CommandError(f"--reference {args.reference}: gait library file not found")
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise CommandError(f"--out {out} already exists and is not an empty folder: choose a new one "
                           "(the pipeline writes over nothing)")
    return out


def _pipeline_runner(args):
    """(runner, what, close) for --sim or --port, through the same runners as `gaits euler/characterize`."""
    from argparse import Namespace

    from .gaits import _runner
    # --camera SRC and --calibration C go through as given: the hardware rig opens the source and
    # loads the calibration (`terresoro calibrate plane`) as `gaits euler --port` does.
    a = Namespace(model=None, sim=args.sim, port=args.port, truth=args.truth, speed=args.speed,
                  world=args.world, camera_track=False, camera=args.camera, calibration=args.calibration)
    return _runner(a, args.seed)


def _tour_start(args, k: int):
    # The simulated robot rests in state 0 before a tour: its first state must be another one.
    return int(np.random.default_rng(args.seed + k).integers(1, 16)) if args.sim else None


def cmd_pipeline(args) -> int:
    from terresoro.gaitlib import load_library
    from terresoro.gaits.characterize import characterize_library
    from terresoro.gaits.euler import check_circuit, euler_circuit, primitives_from_poses
    from terresoro.gaits.progress import ProgressBar
    from terresoro.primitives import PrimitivesTable, save_model, write_primitives

    out = _check_args(args)
    out.mkdir(parents=True, exist_ok=True)
    kept: list[Path] = []
    prim, model_path = out / "primitives.csv", out / "model.json"
    predicted, library_path, table_dir = out / "predicted.json", out / "library.json", out / "gait_table"
    bar = (lambda total, label: ProgressBar(total, label, enabled=not args.no_progress))

    runner, what, close = _pipeline_runner(args)
    try:
        # 1. Euler tours: every edge once per tour; the table is rewritten after each tour.
        with _Phase(1, "tours", f"{args.trials} Euler tour(s) of 240 transitions on {what}", kept):
            tables = []
            for k in range(args.trials):
                c = euler_circuit(seed=args.seed + k, start=_tour_start(args, k))
                check_circuit(c)
                b = bar(len(c), f"  tour {k + 1}/{args.trials}")
                poses = _run(runner, c, on_step=b)
                b.close()
                tables.append(primitives_from_poses(c, poses, trial=k + 1))
                table = PrimitivesTable.concat(tables)
                table.comments = [f"TerreSoRo, {k + 1} Euler-cycle trial(s) run by `terresoro gaits pipeline` on "
                                  f"{'the SIMULATED robot' if args.sim else 'the ROBOT'}: {what}; circuit seeds "
                                  f"{args.seed}..{args.seed + k}",
                                  "units: dx_cm, dy_cm in the body frame of the from-state pose; dtheta_rad "
                                  "counter-clockwise positive"]
                write_primitives(prim, table)
                if prim not in kept:
                    kept.append(prim)
            print(f"  wrote {prim} ({len(table)} transitions)")

        # 2. Learn.
        with _Phase(2, "learn", "per-edge mean and covariance", kept):
            model = _learn([str(prim)])
            save_model(model_path, model)
            kept.append(model_path)
            print(f"  wrote {model_path}: trials per edge {model.count.min()}..{model.count.max()}")

        # 3. Synthesize.
        with _Phase(3, "synthesize", "the fastest R and T1..T4 per second (exact SE(2), BILP + HiGHS)", kept):
            objectives, reference = synthesis_objectives(args, model)
            syn = synthesize_fastest_cli(model, objectives, args.name, str(prim))
            syn.library.save(predicted)
            kept.append(predicted)
            print_speed_gaits(syn, say=lambda s: print("  " + s))
            _write_synthesis_note(out / "synthesis.md", model, syn.library, reference)
            kept.append(out / "synthesis.md")

        # 4. Characterize through the firmware.
        with _Phase(4, "characterize", f"each gait {args.cycles} cycles on {what}", kept):
            progress = None if args.no_progress else (lambda label, total: ProgressBar(total, "  " + label))
            lib, _ = characterize_library(syn.library, lambda states, on_step=None: _run(runner, states, on_step),
                                          args.cycles, provenance=what, progress=progress)
            lib.save(library_path)
            lib = load_library(library_path)
            kept.append(library_path)
            for g in lib.gaits:
                sd = np.sqrt(np.diag(g.covariance))
                print(f"  {g.name:3s} {list(g.states)} per cycle: dx {g.dx_cm:+.3f} +- {sd[0]:.3f} cm, dy "
                      f"{g.dy_cm:+.3f} +- {sd[1]:.3f} cm, dtheta {g.dtheta_deg:+.2f} +- {sd[2]:.2f} deg")
            print(f"  wrote {library_path} (library hash 0x{lib.hash:08x})")
    finally:
        close()

    # 5. The firmware's gait table (its own generator) and, in simulation, the native program.
    with _Phase(5, "firmware", "the firmware's gait table" + ("" if args.no_build or not args.sim
                                                              else " and the native program built with it"), kept):
        proc = subprocess.run([sys.executable, str(GEN_GAIT_TABLE), str(library_path), str(table_dir)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise CommandError(f"{GEN_GAIT_TABLE.name}: {proc.stderr.strip() or proc.stdout.strip()}")
        kept.append(table_dir)
        print(f"  wrote {table_dir}/gait_table.h, gait_table.c")
        upload_conf = write_project_conf(library_path, out / "platformio-upload.ini")
        kept.append(upload_conf)
        native = None
        if args.sim and not args.no_build:
            native = build_native(library_path, out / "firmware-native")
            kept.append(native)
            print(f"  built {native}")

    # 6. Report.
    with _Phase(6, "report", "mean motion and spread ellipse per cycle, against the reference gaits", kept):
        from terresoro.gaits.report import gait_report_figure
        ref_lib = _reference_on(model, reference) if reference is not None else None
        fig = gait_report_figure(out / "report.png", lib, ref_lib or lib,
                                 title=f"{lib.name}: characterized {args.cycles} cycles (solid) vs reference gaits "
                                       "predicted from the same primitives (dashed); 2-sigma ellipses")
        kept.append(fig)
        print(f"  wrote {fig}")

    lib_abs = library_path.resolve()
    print(f"\ndone: gait library {library_path} (hash 0x{lib.hash:08x})")
    print("upload it to the robot (the firmware's gait table is generated from it at build time):")
    print(f"  PLATFORMIO_BUILD_DIR={(out / 'firmware-uno').resolve()} scripts/pio run -e uno -t upload "
          f"-c {upload_conf.resolve()}" + (f" --upload-port {args.port}" if args.port else ""))
    print("then plan with it:")
    if native is not None:
        print(f"  TERRESORO_FIRMWARE={native.resolve()} terresoro plan-and-send --sim --gaits {lib_abs} "
              "--world worlds/world1.yaml --out RUN")
    print(f"  terresoro plan-and-send --port PORT --camera SRC --gaits {lib_abs} --world WORLD --out RUN")
    return 0


def _reference_on(model, reference):
    """The reference gaits as the learned primitives predict them (mean and propagated covariance)."""
    from dataclasses import replace

    from terresoro.gaits.library import gait_from_states
    from terresoro.plan.gait_covariance import cycle_covariance
    gaits = []
    for g in reference.gaits:
        p = gait_from_states(g.name, g.kind, g.states, model)
        gaits.append(replace(p, covariance=np.round(cycle_covariance(list(g.states), model)[1], 6)))
    return replace(reference, gaits=tuple(gaits), path=None)


def _write_synthesis_note(path: Path, model, library, reference) -> None:
    from terresoro.gaits.library import compare_speeds, format_speed_comparison
    text = [f"# Synthesized gaits ({library.name})", ""]
    if reference is not None:
        text += ["Exact SE(2) composition of the learned mean primitives, per second; spread per cycle.", "",
                 format_speed_comparison(compare_speeds(model, library, reference))]
    path.write_text("\n".join(text) + "\n")


def write_project_conf(library: Path, conf: Path) -> Path:
    """A copy of the repo's platformio.ini whose gait library is ``library`` (run it from the repo with -c)."""
    text = (REPO / "platformio.ini").read_text()
    text = re.sub(r"(?m)^custom_gait_library\s*=.*$", f"custom_gait_library = {library.resolve()}", text)
    # extra_configs is resolved beside the config file: point it back at the repo's overlay.
    text = re.sub(r"(?m)^extra_configs\s*=\s*(\S+)$", lambda m: f"extra_configs = {REPO / m.group(1)}", text)
    conf.write_text(text)
    return conf


def build_native(library: Path, build_dir: Path) -> Path:
    """The native firmware built with ``library`` as its gait table, in its own build folder."""
    build_dir.mkdir(parents=True, exist_ok=True)
    # The repo's own project (run from the repo, so its sources and library deps are used), with a
    # copy of platformio.ini whose gait library is the new one, built into a folder of its own (the
    # shared .pio/build is not touched). Paths the copy resolves relative to itself are made absolute.
    conf = write_project_conf(library, build_dir.with_name(build_dir.name + ".ini"))  # beside: PlatformIO empties its build folder
    env = dict(os.environ, PLATFORMIO_BUILD_DIR=str(build_dir.resolve()))
    pio = REPO / "scripts" / "pio"
    if not pio.exists():
        raise CommandError(f"{pio} not found: run scripts/setup.sh (or pass --no-build)")
    proc = subprocess.run([str(pio), "run", "-s", "-e", "native", "-c", str(conf)], cwd=REPO, env=env,
                          capture_output=True, text=True)
    binary = build_dir / "native" / "terresoro-firmware"
    if proc.returncode != 0 or not binary.exists():
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        raise CommandError(f"native firmware build failed (exit {proc.returncode}): {tail[0]}")
    return binary
