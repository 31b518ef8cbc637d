"""`terresoro gaits ...`: Euler tours, primitive learning, gait synthesis, characterization, export."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from terresoro.cli import CommandError, argtypes
from terresoro.outfile import atomic_write, check_output, check_output_dir, refuse_inputs

REPO = Path(__file__).resolve().parents[3]
GEN_GAIT_TABLE = REPO / "firmware" / "tools" / "gen_gait_table.py"


def add_commands(subparsers) -> None:
    p = subparsers.add_parser("gaits", help="gait learning and synthesis (offline tools)",
                              description="Gait learning and synthesis: Euler tour -> primitives -> "
                                          "gaits -> characterized library -> firmware table.")
    sub = p.add_subparsers(dest="gaits_command", metavar="SUBCOMMAND")
    sub.required = True

    e = sub.add_parser("euler", help="Eulerian circuits of the 16-state graph; optionally run them",
                       description="Generate randomised Eulerian circuits (240 edges, 241 states). With "
                                   "--model, run them on the primitives model and write the primitives CSV.")
    e.add_argument("--seed", type=argtypes.seed, default=0, help="seed of the first trial (trial k uses seed+k-1)")
    e.add_argument("--trials", type=argtypes.int_range(1, argtypes.MAX_TRIALS), default=1,
                   help="number of circuits (the paper ran 5)")
    e.add_argument("--start", type=argtypes.int_range(0, 15), default=None,
                   help="start state 0..15 (default: random per trial)")
    e.add_argument("--out", help="write the circuits as JSON here (default: print them)")
    _add_runner_args(e, "the tours")
    e.add_argument("--out-primitives", help="primitives CSV of the tours that were run")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=cmd_euler)

    le = sub.add_parser("learn", help="per-edge mean and covariance over trials",
                        description="Learn the per-edge motion model from one or more primitives CSVs.")
    le.add_argument("primitives", nargs="+", help="primitives CSV file(s)")
    le.add_argument("--out", help="write the model (JSON, format terresoro-edge-model/1)")
    le.set_defaults(func=cmd_learn)

    s = sub.add_parser("synthesize", help="synthesize R and T1..T4 as binary integer programs (HiGHS)",
                       description="Eq. (2)-(3) of the paper: translation gait T1 (and its limb shifts "
                                   "T2..T4) and rotation gait R, as a gait library JSON.")
    s.add_argument("--primitives", nargs="+", required=True, help="primitives CSV file(s) to learn from")
    s.add_argument("--out", required=True, help="gait library JSON to write")
    s.add_argument("--name", default="synthesized", help="library name")
    s.add_argument("--direction", type=argtypes.heading_deg, default=0.0,
                   help="T1 heading, deg in the body frame (0 = +x), -360..360")
    s.add_argument("--eps-theta", type=argtypes.non_negative, default=None, help="translation: |total rotation| bound, deg")
    s.add_argument("--eps-p", type=argtypes.non_negative, default=None, help="rotation: |total x|, |total y| bound, cm")
    s.add_argument("--alpha-t", type=argtypes.finite, default=None, help="translation reward per cm along the heading")
    s.add_argument("--beta-t", type=argtypes.finite, default=None, help="translation variance penalty per cm^2")
    s.add_argument("--gamma-t", type=argtypes.finite, default=None, help="translation length penalty per edge")
    s.add_argument("--alpha-r", type=argtypes.finite, default=None, help="rotation reward per rad")
    s.add_argument("--beta-r", type=argtypes.finite, default=None, help="rotation variance penalty per rad^2")
    s.add_argument("--gamma-r", type=argtypes.finite, default=None, help="rotation length penalty per edge")
    s.add_argument("--cw", action="store_true", help="rotation gait turns clockwise (default ccw)")
    s.add_argument("--max-length", type=argtypes.int_range(2, 16), default=16, help="longest cycle allowed (states)")
    s.add_argument("--min-length", type=argtypes.int_range(2, 16), default=2, help="shortest cycle allowed (states)")
    s.add_argument("--permutations", choices=("joint", "shift"), default="joint",
                   help="joint: choose T1 so all four limb shifts are best together and each meets "
                        "--eps-theta; shift: the paper's way, T1 alone then shifted")
    s.add_argument("--cost", choices=("speed", "cycle", "rate"), default="speed",
                   help="speed (default): each gait the fastest per second by exact SE(2) composition, "
                        "within the drift and spread bounds below; cycle: the paper's eq. (2) as written, "
                        "per cycle; rate: eq. (2)'s reward per transition (Dinkelbach)")
    s.add_argument("--max-drift", type=float, default=None,
                   help="speed: translation gaits' |net rotation| per second, deg/s (default 3)")
    s.add_argument("--max-translation", type=float, default=None,
                   help="speed: rotation gait's |net translation| per second, cm/s (default 0.5)")
    s.add_argument("--max-spread-t", type=float, default=None,
                   help="speed: translation gaits' per-cycle spread tr(Sigma_pp), cm^2 (default: the "
                        "reference gait of the same name on the same primitives)")
    s.add_argument("--max-spread-r", type=float, default=None,
                   help="speed: rotation gait's per-cycle heading variance, deg^2 (default: the reference R's)")
    s.add_argument("--reference", default=str(REPO / "gaits" / "reference.json"),
                   help="speed: library whose gaits set the default spread bounds ('none': no spread bound)")
    s.add_argument("--compare", metavar="LIBRARY", nargs="?", const=str(REPO / "gaits" / "reference.json"),
                   help="also score this library's gaits (default: the reference) with the same cost")
    s.set_defaults(func=cmd_synthesize)

    c = sub.add_parser("characterize", help="run each gait N cycles, measure mean and covariance",
                       description="Run each gait of a library N cycles and write the library with the "
                                   "measured per-cycle mean motion and covariance.")
    c.add_argument("--library", required=True, help="gait library JSON to characterize")
    c.add_argument("--out", required=True, help="characterized gait library JSON to write")
    c.add_argument("--cycles", type=argtypes.int_range(2, argtypes.MAX_CYCLES), default=120,
                   help="cycles per gait (the paper ran 120; a covariance needs 2)")
    _add_runner_args(c, "the gaits")
    c.add_argument("--seed", type=argtypes.seed, default=0, help="random seed of the model or the simulator's truth")
    c.add_argument("--no-progress", action="store_true", help="no progress bars")
    c.set_defaults(func=cmd_characterize)

    x = sub.add_parser("export", help="the firmware's generated gait table from a library",
                       description="Run the firmware's own generator firmware/tools/gen_gait_table.py.")
    x.add_argument("--library", required=True, help="gait library JSON")
    x.add_argument("--out-dir", required=True, help="directory for the generated table")
    x.set_defaults(func=cmd_export)

    from .gaits_pipeline import add_parser as add_pipeline
    add_pipeline(sub)


# ---- helpers -------------------------------------------------------------------------------

def _add_runner_args(p, what: str) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--model", nargs="+", metavar="PRIMITIVES_CSV",
                   help=f"run {what} on the model learned from these primitives (a model, not a robot)")
    g.add_argument("--sim", action="store_true",
                   help=f"run {what} on the simulated robot: the native firmware's limb trace replayed "
                        "into the simulator's truth model (true poses at rest; see --camera-track)")
    g.add_argument("--port", help=f"run {what} on the real robot on this serial port (with --camera SRC): "
                                  "tracked by the overhead camera")
    p.add_argument("--camera", metavar="SRC",
                   help="with --port: the overhead camera: an index, a device path, a URL or a video file")
    p.add_argument("--calibration", metavar="C.yaml",
                   help="with --port: calibration file (`terresoro calibrate plane`); default: the "
                        "camera is square over the arena at the world image's scale")
    p.add_argument("--camera-track", action="store_true",
                   help="with --sim: measure through the simulated overhead camera and the localizer, "
                        "cutting the pose track at the firmware's transition times (as on the robot)")
    p.add_argument("--world", default=str(REPO / "worlds" / "open.yaml"),
                   help="with --camera-track or --port: the world the camera sees (default worlds/open.yaml)")
    p.add_argument("--truth", nargs="+", metavar="PRIMITIVES_CSV",
                   help="with --sim: the primitives of the simulator's truth model (default: its own)")
    p.add_argument("--speed", default=None,
                   help="with --sim: firmware speed-up (default 25; with --camera-track 'auto'). Faster "
                        "runs on a loaded machine have ended early: the link could not keep the "
                        "firmware's state buffer fed")
    p.add_argument("--mcap", metavar="FILE.mcap",
                   help=f"also record {what} for Foxglove: the pose at each state, and with a camera its "
                        "frames, markers and poses (docs/visualization.md)")


def _runner(args, seed: int):
    """(runner, what it runs on, close) for --model, --sim or --port, recorded to --mcap if given."""
    runner, what, close = _make_runner(args, seed)
    if not getattr(args, "mcap", None):
        return runner, what, close
    from terresoro.record import RunRecorder, Sink, SinkError
    from terresoro.record.taps import RecordingLocalizer, RecordingRunner
    try:
        sink = Sink(args.mcap)
    except SinkError as exc:
        close()
        raise CommandError(str(exc)) from None
    if args.sim:
        from terresoro.loop.session import SIM_CAMERA_HZ, SIM_CAMERA_MAX_WIDTH
        hz, width = SIM_CAMERA_HZ, SIM_CAMERA_MAX_WIDTH
    else:
        hz, width = None, None    # the robot's camera: every frame, as plan-and-send records it
    recorder = RunRecorder(sink, camera_hz=hz, camera_max_width=width, camera_wait=bool(args.sim))
    if hasattr(runner, "localizer"):      # a tracked runner: its camera frames and poses too
        runner.localizer = RecordingLocalizer(runner.localizer, recorder)

    def close_both():
        try:
            close()
        finally:
            recorder.close()
            print(f"wrote {args.mcap}")
    return RecordingRunner(runner, recorder), what, close_both


def _make_runner(args, seed: int):
    """(runner, what it runs on, close) for --model, --sim or --port; CommandError if none is given."""
    if args.truth and not args.sim:
        raise CommandError("--truth goes with --sim")
    if (args.camera is not None or args.calibration) and not args.port:
        raise CommandError("--camera and --calibration go with --port (the robot's overhead camera)")
    if args.camera_track and not args.sim:
        raise CommandError("--camera-track goes with --sim (a real robot is always camera-tracked)")
    if args.model:
        from terresoro.gaits.characterize import ModelRunner
        runner = ModelRunner(_learn(args.model), np.random.default_rng(seed))
        return runner, f"{runner.describes} learned from {', '.join(args.model)} (seed {seed})", lambda: None
    if not (args.sim or args.port):
        raise CommandError("needs a runner: --model PRIMITIVES_CSV (the learned model), --sim (the simulated "
                           "robot) or --port P --camera SRC (the robot)")
    if args.sim or args.port:
        try:
            from terresoro.gaitlib import DEFAULT_LIBRARY, load_library
            from terresoro.sim.characterize import FirmwareRunner
            from terresoro.sim.motion import TruthModel
        except ImportError as exc:
            raise CommandError(f"the simulator is not available ({exc})") from None
        from terresoro.link import FirmwareNotFound, LinkError, find_binary
    if args.sim:
        try:
            find_binary()
        except FirmwareNotFound as exc:
            raise CommandError(str(exc)) from None
        speed = args.speed or ("auto" if args.camera_track else "25")
        if speed != "auto" and not (speed.isdigit() and int(speed) > 0):
            raise CommandError(f"--speed must be a positive integer or 'auto', got {speed!r}")
        if not args.camera_track:
            truth = TruthModel(args.truth, seed=seed)
            # Ad-hoc state sequences do not use the firmware's gait table, so the handshake checks
            # the library the native firmware was built with (the repo's default), whatever is run.
            runner = FirmwareRunner(truth, DEFAULT_LIBRARY, speed=int(speed))
            return runner, f"{FirmwareRunner.describes}, truth from {truth.source} (seed {seed})", lambda: None
    world, robot = _world_and_robot(args) if (args.sim or args.port) else (None, None)
    from terresoro.gaits.tracked import TrackedRunner
    from terresoro.localize.localizer import Localizer
    if args.sim:
        from terresoro.sim.harness import SimRig
        w, h = world.size_cm
        # Start in the middle of the field: a tour wanders a few tens of cm.
        rig = SimRig(world, load_library(DEFAULT_LIBRARY), robot, seed=seed, speed=speed,
                     primitives=args.truth, start_pose=(w / 2, h / 2, 0.0))
        what = (f"the simulated robot seen by the simulated overhead camera and the localizer (world "
                f"{world.name}, truth from {rig.truth_model.source}, seed {seed}); pose track cut at the "
                f"firmware's transition times")
    else:
        if args.camera is None:
            raise CommandError("--port needs --camera SRC (the overhead camera: index, device, URL or video file)")
        try:
            from terresoro.loop.hardware import HardwareRig
        except ImportError as exc:
            raise CommandError(f"the hardware rig is not available ({exc})") from None
        rig = HardwareRig(args.port, args.camera, DEFAULT_LIBRARY, world,
                          calibration=_calibration_of(args), calibration_name=args.calibration or "")
        what = (f"the robot on {args.port}, tracked by {rig.camera_name} (world {world.name}); pose track "
                f"cut at the firmware's transition times")
    try:
        rig.start()
    except (LinkError, RuntimeError, OSError) as exc:
        raise CommandError(f"cannot start the {'simulator' if args.sim else 'robot'}: {exc}") from None
    localizer = (Localizer(robot, rig.to_world, rig.camera_model) if args.port
                 else Localizer(robot, rig.px_per_cm))
    runner = TrackedRunner(rig, localizer, describes=what)
    return runner, what, rig.close


def _calibration_of(args):
    if not args.calibration:
        return None
    from terresoro.localize.plane import CalibrationError, load_calibration
    try:
        cal = load_calibration(args.calibration)
        cal.require_plane(args.calibration)
    except CalibrationError as exc:
        raise CommandError(str(exc)) from None
    return cal


def _world_and_robot(args):
    from terresoro.localize.robot import RobotFileError, load_robot
    from terresoro.plan.world import WorldError, load_world
    try:
        return load_world(args.world), load_robot()
    except (WorldError, RobotFileError) as exc:
        raise CommandError(str(exc)) from None


def _run(runner, states, on_step=None):
    try:
        return runner(states, on_step=on_step)
    except Exception as exc:    # the simulator's firmware/link errors, as one line
        if isinstance(exc, CommandError):
            raise
        hint = ""
        if isinstance(exc, (IndexError, RuntimeError)) and getattr(runner, "speed", None):
            hint = f" (did the simulated run end early? try a lower --speed than {runner.speed})"
        raise CommandError(f"running {len(states)} states failed: {type(exc).__name__}: {exc}{hint}") from None

def _learn(paths):
    from terresoro.primitives import PrimitivesError, learn, read_many
    try:
        return learn(read_many(paths))
    except PrimitivesError as exc:
        raise CommandError(str(exc)) from None


def _progress(enabled: bool):
    from terresoro.gaits.progress import ProgressBar
    return (lambda label, total: ProgressBar(total, label)) if enabled else None


def _fmt_motion(m) -> str:
    return f"dx {m[0]:+.3f} cm, dy {m[1]:+.3f} cm, dtheta {np.degrees(m[2]):+.2f} deg"


# ---- commands ------------------------------------------------------------------------------

def cmd_euler(args) -> int:
    from terresoro.gaits.euler import check_circuit, euler_circuit, primitives_from_poses
    from terresoro.gaits.progress import ProgressBar
    from terresoro.primitives import PrimitivesTable, write_primitives
    run = bool(args.model or args.sim or args.port)
    out_primitives = (args.out_primitives or "primitives.csv") if run else None
    refuse_inputs({"--out": args.out, "--out-primitives": out_primitives},
                  {"--model": args.model, "--truth": args.truth})
    for option, path in (("--out", args.out), ("--out-primitives", out_primitives)):
        if path:
            check_output(path, option)
    if args.out_primitives and not run:
        _runner(args, args.seed)          # raises: which runner to use
    if args.sim and not args.camera_track and args.start == 0:
        raise CommandError("--start 0 with --sim: the simulated robot starts at rest in state 0, so the "
                           "circuit's first state must be another one (or use --camera-track)")
    circuits = []
    for k in range(args.trials):
        start = args.start
        if start is None and args.sim and not args.camera_track:
            # The robot rests in state 0 before the tour, and the first pose is the one reached by
            # moving into the first state: draw the start among 1..15.
            start = int(np.random.default_rng(args.seed + k).integers(1, 16))
        c = euler_circuit(seed=args.seed + k, start=start)
        check_circuit(c)
        circuits.append(c)
    doc = {"format": "terresoro-euler-circuits/1", "seed": args.seed, "trials": [
        {"trial": k + 1, "seed": args.seed + k, "states": c} for k, c in enumerate(circuits)]}
    if args.out:
        atomic_write(args.out, json.dumps(doc) + "\n")
        print(f"wrote {args.trials} circuit(s) of 241 states to {args.out}")
    elif not run:
        for t in doc["trials"]:
            print(f"trial {t['trial']} (seed {t['seed']}): {' '.join(map(str, t['states']))}")
    if run:
        runner, what, close = _runner(args, args.seed)
        tables = []
        try:
            for k, c in enumerate(circuits):
                bar = ProgressBar(len(c), f"tour {k + 1}/{len(circuits)}", enabled=not args.no_progress)
                poses = _run(runner, c, on_step=bar)
                bar.close()
                tables.append(primitives_from_poses(c, poses, trial=k + 1))
        finally:
            close()
        table = PrimitivesTable.concat(tables)
        table.comments = [f"TerreSoRo (4 limbs, 16 states, 240 edges), {args.trials} Euler-cycle trials run on "
                          f"{'the MODEL' if args.model else 'the SIMULATED robot' if args.sim else 'the ROBOT'}: {what}; circuit seeds "
                          f"{args.seed}..{args.seed + args.trials - 1}",
                          "units: dx_cm, dy_cm in the body frame of the from-state pose; dtheta_rad "
                          "counter-clockwise positive"]
        out = out_primitives
        write_primitives(out, table)
        print(f"wrote {len(table)} primitives ({args.trials} trial(s)) to {out}")
    return 0


def cmd_learn(args) -> int:
    from terresoro.primitives import save_model
    if args.out:
        refuse_inputs({"--out": args.out}, {"primitives": args.primitives})
        check_output(args.out, "--out")
    model = _learn(args.primitives)
    sd = np.sqrt(np.stack([model.cov[:, 0, 0], model.cov[:, 1, 1], model.cov[:, 2, 2]], axis=1))
    print(f"learned 240 edges from {model.source}: trials per edge {model.count.min()}..{model.count.max()}")
    print(f"median per-edge std: dx {np.median(sd[:, 0]):.3f} cm, dy {np.median(sd[:, 1]):.3f} cm, "
          f"dtheta {np.degrees(np.median(sd[:, 2])):.2f} deg")
    if args.out:
        save_model(args.out, model)
        print(f"wrote the edge model to {args.out}")
    return 0


def _objectives(args):
    from dataclasses import replace
    from terresoro.gaits.library import DEFAULT_ROTATION, DEFAULT_TRANSLATION
    from terresoro.gaits.synthesis import SynthesisError

    def pick(v, d):
        return d if v is None else v
    t, r = DEFAULT_TRANSLATION, DEFAULT_ROTATION
    try:
        t = replace(t, alpha=pick(args.alpha_t, t.alpha), beta=pick(args.beta_t, t.beta),
                    gamma=pick(args.gamma_t, t.gamma), eps=pick(args.eps_theta, t.eps),
                    direction_deg=args.direction, min_length=args.min_length, max_length=args.max_length)
        r = replace(r, alpha=pick(args.alpha_r, r.alpha), beta=pick(args.beta_r, r.beta),
                    gamma=pick(args.gamma_r, r.gamma), eps=pick(args.eps_p, r.eps), ccw=not args.cw,
                    min_length=args.min_length, max_length=args.max_length)
    except SynthesisError as exc:
        raise CommandError(str(exc)) from None
    return t, r


def _library_of(path):
    """The gait library an option names; CommandError naming the file."""
    from terresoro.gaitlib import GaitLibraryError, load_library
    try:
        return load_library(path)
    except GaitLibraryError as exc:
        raise CommandError(str(exc)) from None


def cmd_synthesize(args) -> int:
    from terresoro.gaitlib import load_library
    from terresoro.gaits.library import compare_with_reference, format_comparison, synthesize_library
    from terresoro.gaits.synthesis import SynthesisError
    refuse_inputs({"--out": args.out}, {"--primitives": args.primitives, "--compare": args.compare})
    check_output(args.out, "--out")          # before solving: a result is never computed and lost
    if args.min_length > args.max_length:
        raise CommandError(f"--min-length {args.min_length} is above --max-length {args.max_length}")
    ref = _library_of(args.compare) if args.compare else None     # before solving, too
    model = _learn(args.primitives)
    if args.cost == "speed":
        return _synthesize_fastest(args, model, ref)
    t, r = _objectives(args)
    try:
        out = synthesize_library(model, t, r, permutations=args.permutations, name=args.name,
                                 source=", ".join(args.primitives), cost=args.cost)
    except SynthesisError as exc:
        raise CommandError(str(exc)) from None
    out.library.save(args.out)
    load_library(args.out)   # what we wrote must load and validate
    for g in out.library.gaits:
        s = g.extra["synthesis"]
        lin, exact = s["linear_motion"], s["exact_motion"]
        cuts = f", {s['lazy_cuts']} lazy cuts, {s['solve_s']:.3f} s" if "lazy_cuts" in s else ""
        flag = "" if s.get("feasible", True) else "  VIOLATES: " + "; ".join(s["violations"])
        print(f"{g.name:3s} {g.kind:11s} states {list(g.states)}  cost {s['cost']:+.4f}{cuts}{flag}")
        print(f"    linear (small-rotation): {_fmt_motion(lin)}")
        print(f"    exact SE(2):             {_fmt_motion(exact)}")
    print(f"wrote gait library {args.out!s} (hash 0x{out.library.hash:08x})")
    if ref is not None:
        t_used, r_used = out.objectives
        print(f"\ncomparison with {args.compare} (same cost and constraints; lower cost is better):")
        print(f"  T: {t_used.describe()}\n  R: {r_used.describe()}")
        print(format_comparison(compare_with_reference(model, out.library, ref, t_used, r_used)))
    return 0


def synthesis_objectives(args, model):
    """The speed objectives of R and T1..T4 from the command's flags (shared with `gaits pipeline`)."""
    from terresoro.gaits.library import fastest_objectives
    from terresoro.gaits.synthesis import SynthesisError
    ref = _library_of(args.reference) if args.reference and args.reference != "none" else None
    try:
        return fastest_objectives(model, ref, heading_deg=args.direction, ccw=not args.cw,
                                  max_drift_deg_s=args.max_drift, max_translation_cm_s=args.max_translation,
                                  max_spread_t=args.max_spread_t, max_spread_r=args.max_spread_r,
                                  min_length=args.min_length, max_length=args.max_length), ref
    except SynthesisError as exc:
        raise CommandError(str(exc)) from None


def synthesize_fastest_cli(model, objectives, name: str, source: str, say=print):
    """Synthesize the speed library, printing one progress line per gait; CommandError on failure."""
    from terresoro.gaits.library import synthesize_fastest_library
    from terresoro.gaits.synthesis import SynthesisError
    try:
        return synthesize_fastest_library(model, objectives, name=name, source=source,
                                          progress=lambda g: say(f"  synthesizing {g}: {objectives[g].describe()}"))
    except SynthesisError as exc:
        raise CommandError(str(exc)) from None


def print_speed_gaits(out, say=print) -> None:
    for g in out.library.gaits:
        r = out.results[g.name]
        ev = r.evaluation
        unit, w = ("cm/s", "deg/s drift") if g.kind == "translation" else ("deg/s", "cm/s translation")
        proof = "proven" if r.band_exhausted else f"gap {100 * r.gap:.1f} % (lengths {r.unproven_lengths} not finished)"
        say(f"{g.name:3s} {g.kind:11s} states {list(g.states)}  {ev.speed:+.3f} {unit} heading {ev.heading_deg:+.0f} deg, "
            f"{ev.unwanted:.3f} {w}, spread {ev.spread:.4g}; {r.solves} MILP solves, {r.candidates} measured, "
            f"{r.solve_s:.1f} s, {proof}")
        say(f"    exact SE(2):             {_fmt_motion(ev.exact_motion)}")
        say(f"    linear (small-rotation): {_fmt_motion(ev.linear_motion)}")


def _synthesize_fastest(args, model, cmp_ref) -> int:
    from terresoro.gaitlib import load_library
    from terresoro.gaits.library import compare_speeds, format_speed_comparison
    objectives, ref = synthesis_objectives(args, model)
    out = synthesize_fastest_cli(model, objectives, args.name, ", ".join(args.primitives))
    out.library.save(args.out)
    load_library(args.out)
    print_speed_gaits(out)
    print(f"wrote gait library {args.out!s} (hash 0x{out.library.hash:08x})")
    if cmp_ref is not None:
        print(f"\ncomparison with {args.compare} (exact SE(2) composition of the mean primitives, per second):")
        print(format_speed_comparison(compare_speeds(model, out.library, cmp_ref, ccw=not args.cw)))
    return 0


def cmd_characterize(args) -> int:
    from terresoro.gaitlib import load_library
    from terresoro.gaits.characterize import characterize_library
    refuse_inputs({"--out": args.out}, {"--library": args.library, "--model": args.model,
                                        "--truth": args.truth, "--world": args.world})
    check_output(args.out, "--out")
    lib = _library_of(args.library)
    runner, what, close = _runner(args, args.seed)
    try:
        out, _ = characterize_library(lib, lambda states, on_step=None: _run(runner, states, on_step), args.cycles,
                                      provenance=what, progress=_progress(not args.no_progress))
    finally:
        close()
    out.save(args.out)
    load_library(args.out)
    for g in out.gaits:
        sd = np.sqrt(np.diag(g.covariance))
        print(f"{g.name:3s} {list(g.states)}  per cycle: dx {g.dx_cm:+.3f} +- {sd[0]:.3f} cm, "
              f"dy {g.dy_cm:+.3f} +- {sd[1]:.3f} cm, dtheta {g.dtheta_deg:+.2f} +- {sd[2]:.2f} deg")
    print(f"wrote characterized gait library {args.out} ({args.cycles} cycles per gait)")
    return 0


def cmd_export(args) -> int:
    _library_of(args.library)             # a library that does not load is refused before the generator runs
    check_output_dir(args.out_dir, "--out-dir")
    if not GEN_GAIT_TABLE.exists():
        raise CommandError(f"the firmware's gait table generator {GEN_GAIT_TABLE} does not exist yet")
    proc = subprocess.run([sys.executable, str(GEN_GAIT_TABLE), str(args.library), str(args.out_dir)],
                          capture_output=True, text=True)
    sys.stdout.write(proc.stdout)
    if proc.returncode != 0:
        raise CommandError(f"{GEN_GAIT_TABLE.name} failed (exit {proc.returncode}): {proc.stderr.strip()}")
    return 0
