"""CLI of the closed loop and the simulator: `plan-and-send`, `sim-characterize`.

Thin: parse, build the rig and the loop (terresoro.loop.session), print the outcome.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from terresoro import gaitlib
from terresoro.cli import CommandError, argtypes


def _fault(text: str):
    from terresoro.sim.harness import CameraFault
    try:
        kind, _, span = text.partition("@") if "@" in text else ("dark", "", text)
        t0, t1 = (float(v) for v in span.split(":"))
    except ValueError:
        raise CommandError(f"--camera-fault {text!r}: expected [dark|cover@]T0:T1 in seconds") from None
    if kind not in ("dark", "cover") or not t1 > t0 >= 0:
        raise CommandError(f"--camera-fault {text!r}: kind must be dark or cover and 0 <= T0 < T1")
    return CameraFault(t0, t1, kind)


class _GoalAction(argparse.Action):
    """--goal X,Y (the syntax of every point option); the older `--goal X Y` still works."""
    single_metavar = True

    def __call__(self, parser, namespace, values, option_string=None):
        text = values[0] if len(values) == 1 else ",".join(values)
        if len(values) > 2:
            raise argparse.ArgumentError(self, f"expected X,Y, got {' '.join(values)!r}")
        try:
            setattr(namespace, self.dest, argtypes.xy(text))
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentError(self, str(exc)) from None


def cmd_plan_and_send(args) -> int:
    from terresoro.loop import session
    from terresoro.outfile import refuse_inputs
    if args.sim == (args.port is not None):
        raise CommandError("give either --sim or --port P (with --camera SRC)")
    if args.port is not None and args.camera is None:
        raise CommandError("--port needs --camera SRC (the overhead camera: index, device, URL or video file)")
    if args.sim and (args.camera is not None or args.calibration is not None):
        raise CommandError("--camera and --calibration are for the robot (--port); --sim renders its own camera")
    # Every run keeps its record: without --out, a new time-stamped folder under out/.
    out = Path(args.out) if args.out else session.default_out()
    inputs = {"--world": args.world, "--gaits": args.gaits, "--robot": args.robot,
              "--primitives": args.primitives, "--elf": args.elf, "--calibration": args.calibration,
              "--camera": args.camera}
    # --learn-out is written at the run's end: over an input (--learn-out worlds/world1.yaml
    # replaced the world file with a gait library) or over one of the run's own files
    for name in session.RUN_FILES:
        refuse_inputs({"--out": out / name, "--learn-out": args.learn_out}, inputs)
    opts = session.Options(
        world=args.world, sim=args.sim, port=args.port, camera=args.camera,
        calibration=args.calibration, gaits=args.gaits,
        robot=args.robot, seed=args.seed, goal=args.goal, out=str(out), speed=args.speed, fps=args.fps,
        camera_scale=args.camera_scale, primitives=args.primitives,
        replan_threshold_cm=args.replan_threshold_cm, replan_every=args.replan_every,
        search=args.search, margin_cm=args.margin_cm,
        lost_timeout_s=args.lost_timeout_s, max_duration_s=args.max_sim_s,
        faults=[_fault(f) for f in args.camera_fault], video=args.video, report=not args.no_report,
        progress=not args.quiet, firmware_resets_s=args.firmware_reset, avr=args.avr, elf=args.elf,
        max_resets=args.max_resets, force=args.force, loop=args.loop, epsilon=args.epsilon,
        learn=not args.no_learn, learn_out=args.learn_out, steering=args.steer,
        steer_by=args.steer_by, realtime=args.realtime,
        frame_latency_ms=args.frame_latency_ms, plan_latency_ms=args.plan_latency_ms)
    # the recording and the live view (docs/visualization.md)
    opts.mcap, opts.mcap_camera_hz = not args.no_mcap, args.mcap_camera_hz
    opts.live, opts.live_port, opts.live_hold_s = args.live, args.live_port, args.live_hold_s
    try:
        summary = session.run(opts)
    except session.SessionError as exc:
        raise CommandError(str(exc)) from None
    except session.RunInterrupted as exc:       # robot stopped, summary and report written
        summary = exc.summary
    keys = ("reached", "failure", "collisions", "replans", "firmware_resets", "gait_cycles", "duration_s",
            "duration_wall_s", "realtime_factor", "final_error_cm", "path_length_true_cm",
            "path_length_measured_cm", "path_length_planned_cm", "speed")
    print(json.dumps({k: _rounded(summary.get(k)) for k in keys if k in summary}, indent=1))
    print(f"output: {out}/ ({'run.mcap, ' if not args.no_mcap else ''}log.jsonl, summary.json"
          f"{', report.png' if not args.no_report else ''}{', video.mp4' if args.video else ''})")
    if summary.get("interrupted"):
        return 130
    return 0 if summary["reached"] and not summary["collisions"] else 1


def _rounded(v):
    return round(v, 3) if isinstance(v, float) and math.isfinite(v) else v


def cmd_report(args) -> int:
    from terresoro.loop.report import ReportError, report_run_dir
    try:
        path = report_run_dir(args.run_dir, args.out, args.world)
    except ReportError as exc:
        raise CommandError(str(exc)) from None
    print(f"wrote {path}")
    return 0


# gaits/sim.json is shipped data (the simulator's default library): sim-characterize writes a new
# file that a user copies over it deliberately, never over it by default.
SHIPPED_SIM_LIBRARY = Path(__file__).resolve().parents[3] / "gaits" / "sim.json"


def _repo_relative(sources: str) -> str:
    from terresoro.sim.motion import REPO
    out = []
    for src in sources.split(" + "):
        p = Path(src).resolve()
        out.append(str(p.relative_to(REPO)) if p.is_relative_to(REPO) else src)
    return " + ".join(out)


def _epsilon(text: str) -> float:
    """--epsilon: a collision probability per cycle, in (0, the planner's bound)."""
    from terresoro.plan.world import EPSILON_BELOW
    return argtypes.float_range(0.0, EPSILON_BELOW, lo_open=True, hi_open=True)(text)


_epsilon.__name__ = "number"


def cmd_sim_characterize(args) -> int:
    from terresoro.gaits.characterize import characterize_library
    from terresoro.sim.characterize import FirmwareRunner
    from terresoro.sim.motion import TruthModel
    try:
        ref = gaitlib.load_library(args.library)
    except gaitlib.GaitLibraryError as exc:
        raise CommandError(str(exc)) from None
    from terresoro.outfile import check_output, refuse_inputs
    refuse_inputs({"--out": args.out}, {"--library": args.library, "--primitives": args.primitives,
                                        "the shipped simulator library": SHIPPED_SIM_LIBRARY})
    check_output(args.out, "--out")
    truth = TruthModel(args.primitives, seed=args.seed)
    runner = FirmwareRunner(truth, ref, speed=args.speed)
    lib, raw = characterize_library(
        ref, runner, args.cycles, name="sim", switches=True,
        provenance=f"{runner.describes}; primitives {_repo_relative(truth.source)}; seed {args.seed}; "
                   f"firmware --speed {args.speed}; measured from the simulated robot's true poses")
    from dataclasses import replace
    lib = replace(lib, description=(
        "The simulator's gait library: the reference gaits' state cycles (same names and states as "
        "gaits/reference.json, so the same library hash and firmware) run on the simulated robot; "
        "motion_per_cycle and covariance are measured there, and entry_motions: each gait's first cycle after "
        "a switch. Made by `terresoro sim-characterize`."))
    lib.save(args.out)
    for g in lib.gaits:
        sd = [math.sqrt(g.covariance[i, i]) for i in range(3)]
        print(f"{g.name:3} {g.kind:11} dx {g.dx_cm:+7.3f} dy {g.dy_cm:+7.3f} cm  dth {g.dtheta_deg:+7.2f} deg"
              f"   sd {sd[0]:.3f} {sd[1]:.3f} cm {sd[2]:.2f} deg")
    print(f"wrote {args.out} (library hash {lib.hash:#010x}, reference {ref.hash:#010x})")
    return 0


def session_camera_hz() -> str:
    from terresoro.loop.session import SIM_CAMERA_HZ
    return f"{SIM_CAMERA_HZ:g} Hz"


def add_commands(sub) -> None:
    p = sub.add_parser("plan-and-send", help="the closed loop: see the robot, plan, send, track, replan, arrive")
    p.add_argument("--world", required=True, help="world file (worlds/*.yaml)")
    p.add_argument("--sim", action="store_true", help="run against the simulator (native firmware + simulated robot + camera)")
    p.add_argument("--port", help="hardware: the robot's serial port, e.g. /dev/ttyACM0")
    p.add_argument("--camera", metavar="SRC",
                   help="hardware: the overhead camera: an index (0), a device (/dev/video0), a URL "
                        "(http://... MJPEG, rtsp://...) or a video file")
    p.add_argument("--calibration", metavar="C.yaml",
                   help="hardware: calibration file (`terresoro calibrate plane`, optionally with the "
                        "camera's intrinsics); default: the camera is square over the arena at the "
                        "world image's scale")
    p.add_argument("--gaits", help="gait library to plan with (default: gaits/sim.json with --sim, "
                                   "gaits/reference.json on hardware)")
    p.add_argument("--goal", nargs="+", action=_GoalAction, metavar="X,Y",
                   help="another goal than the world file's, in cm (same goal radius)")
    p.add_argument("--robot", help="robot file (default: robots/terresoro.yaml)")
    p.add_argument("--seed", type=argtypes.seed, default=0, help="simulation seed (robot motion, camera)")
    p.add_argument("--out", help="output folder (log.jsonl, summary.json, report.png); refused when it"
                                 " already holds a run (see --force) (default: a new out/run-DATE-TIME)")
    p.add_argument("--force", action="store_true",
                   help="replace the run an existing --out folder holds")
    p.add_argument("--realtime", action="store_true",
                   help="sim: pace the firmware by the wall clock (--speed S times real time) instead of"
                        " the lockstep clock, e.g. to watch a run or rehearse; results then depend on"
                        " the machine's load")
    p.add_argument("--speed", default="auto", help="sim --realtime: firmware clock speed-up, an integer, "
                                                   "or auto (the fastest the renderer sustains)")
    from terresoro.sim.clock import FRAME_LATENCY_MS, PLAN_LATENCY_MS
    p.add_argument("--frame-latency-ms", type=argtypes.non_negative, default=FRAME_LATENCY_MS,
                   help="sim lockstep: simulated ms from a frame's exposure to the loop acting on it")
    p.add_argument("--plan-latency-ms", type=argtypes.non_negative, default=PLAN_LATENCY_MS,
                   help="sim lockstep: simulated ms a replan takes (the robot walks on meanwhile)")
    p.add_argument("--fps", type=argtypes.float_range(0.0, argtypes.MAX_FPS, lo_open=True), default=30.0,
                   help="camera frames per second of simulated time: the loop's feedback rate (6 is the"
                        " paper's; the simulator judges collisions at 30 Hz whatever it is)")
    p.add_argument("--camera-scale", type=argtypes.float_range(0.0, argtypes.MAX_CAMERA_SCALE, lo_open=True),
                   default=1.0,
                   help="simulated camera resolution relative to the world image (1 = 1920x1080)")
    p.add_argument("--primitives", action="append",
                   help="primitives CSV of the simulator's truth model (default data/primitives/terresoro-ns.csv)")
    p.add_argument("--loop", choices=("uncertainty", "classic"), default="uncertainty",
                   help="uncertainty (the default): chance-constrained plans, replans on evidence"
                        " without stopping, gaits learned while walking; classic: graded margins,"
                        " clearance guard, stop and replan on a threshold and every N cycles, the"
                        " paper's settings (docs/closed-loop.md)")
    p.add_argument("--epsilon", type=_epsilon, help="--loop uncertainty: collision probability allowed"
                   " per gait cycle (default: the world's planner epsilon, 0.01)")
    p.add_argument("--no-learn", action="store_true", help="--loop uncertainty: do not learn the gaits")
    p.add_argument("--learn-out", metavar="L.json", help="--loop uncertainty: write the learned gait"
                   " library here (same gaits and hash, learned motions and covariances)")
    p.add_argument("--steer", choices=("auto", "always", "never"), default="auto",
                   help="--loop uncertainty: choose each gait cycle by cycle from the measured pose"
                        " instead of following plans; auto (the default): where the widest corridor"
                        " to the goal is narrower than a plan's spread allows (docs/closed-loop.md)")
    p.add_argument("--steer-by", choices=("value", "field"), default="value",
                   help="--loop uncertainty: how steering chooses; value (the default): by the"
                        " expected time to the goal over position and heading, touches priced in"
                        " (value iteration, seconds of CPU a solve); field: by a cost-to-go that"
                        " prices clearance, and the time to turn (docs/closed-loop.md)")
    p.add_argument("--replan-threshold-cm", type=argtypes.float_range(0.0, allow_inf=True), default=None,
                   help="replan at a gait switch when the position error exceeds this (inf: never;"
                        " default 3 classic, inf uncertainty)")
    p.add_argument("--replan-every", type=argtypes.seed, default=None, help="also replan every N gait cycles"
                   " (0: off; default 10 classic, 0 uncertainty)")
    p.add_argument("--margin-cm", type=argtypes.non_negative, default=None,
                   help="--loop classic: extra clearance from obstacles it plans with (default: the"
                        " replan threshold 3 cm + localisation noise 0.5 cm; 0: the world's c-space as is)")
    p.add_argument("--search", choices=("complete", "greedy"), help="planner search (default: the world's)")
    p.add_argument("--lost-timeout-s", type=argtypes.positive, default=20.0, help="give up when the robot is lost this long")
    p.add_argument("--max-sim-s", type=argtypes.positive, default=1800.0, help="give up after this much (simulated) time")
    p.add_argument("--camera-fault", action="append", default=[], metavar="[dark|cover@]T0:T1",
                   help="sim: the camera goes dark, or all markers are covered, from T0 to T1 s after the start")
    p.add_argument("--firmware-reset", action="append", type=argtypes.non_negative, default=[], metavar="T",
                   help="sim: the board resets at T s of simulated time (the firmware process is"
                        " killed and a fresh one boots behind the same port); repeatable")
    p.add_argument("--max-resets", type=argtypes.seed, default=3,
                   help="firmware resets the loop reconnects after; one more ends the run")
    p.add_argument("--avr", action="store_true",
                   help="sim: run the emulated uno image (simavr, cycle-exact; on the lockstep clock, or"
                        " paced to real time with --realtime) instead of the native firmware")
    p.add_argument("--elf", help="sim --avr: the AVR image (default .pio/build/uno/firmware.elf)")
    p.add_argument("--video", action="store_true", help="also write video.mp4 of the camera frames")
    p.add_argument("--no-report", action="store_true", help="skip report.png")
    p.add_argument("--no-mcap", action="store_true", help="skip run.mcap (the Foxglove recording)")
    p.add_argument("--mcap-camera-hz", type=argtypes.float_range(0.0, argtypes.MAX_FPS), default=None, metavar="HZ",
                   help="camera frames per second (of run time) in run.mcap and the live view"
                        f" (default: every frame on hardware, {session_camera_hz()} with --sim; 0: none)")
    p.add_argument("--live", action="store_true",
                   help="serve the run live to Foxglove (WebSocket on 127.0.0.1, see docs/visualization.md)")
    p.add_argument("--live-port", type=argtypes.int_range(0, 65535), default=8765,
                   help="port of the live view (0: any free port)")
    p.add_argument("--live-hold-s", type=argtypes.float_range(0.0, 3600.0), default=0.0, metavar="S",
                   help="keep the live view up S seconds after the run ends")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=cmd_plan_and_send)

    r = sub.add_parser("report", help="draw a run's report.png again from its folder (log.jsonl, summary.json)")
    r.add_argument("run_dir", metavar="RUN_DIR", help="the run's output folder (plan-and-send --out)")
    r.add_argument("--out", help="write the figure here (default RUN_DIR/report.png)")
    r.add_argument("--world", help="the world file, for runs whose summary names none (older runs)")
    r.set_defaults(func=cmd_report)

    c = sub.add_parser("sim-characterize", help="measure the reference gaits on the simulated robot"
                       " (the library gaits/sim.json was made so)")
    c.add_argument("--library", default=str(gaitlib.DEFAULT_LIBRARY),
                   help="gaits whose state cycles to run (default: the shipped gaits/reference.json)")
    c.add_argument("--cycles", type=argtypes.int_range(2, argtypes.MAX_CYCLES), default=120,
                   help="cycles per gait (the paper ran 120; a covariance needs 2)")
    c.add_argument("--seed", type=argtypes.seed, default=0, help="seed of the simulator's truth model")
    c.add_argument("--speed", type=argtypes.count, default=200, help="firmware clock speed-up")
    c.add_argument("--primitives", action="append", help="primitives CSV (default data/primitives/terresoro-ns.csv)")
    c.add_argument("--out", default="sim-characterized.json",
                   help="gait library to write (never the shipped gaits/sim.json)")
    c.set_defaults(func=cmd_sim_characterize)
