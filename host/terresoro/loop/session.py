"""One `plan-and-send` run: build the rig (simulator or hardware), the loop, the output folder.

Shared by the CLI, the tests and bench/loop_sim.py, so all three run the same code path.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from terresoro import gaitlib
from terresoro.localize.robot import RobotFileError, load_robot
from terresoro.outfile import OutputError, check_output
from terresoro.plan.planner import Planner, PlanningError
from terresoro.plan.world import LARGE_GRID_CELLS, WorldError, check_grid_size, load_world

from terresoro.sim.clock import FRAME_LATENCY_MS, PLAN_LATENCY_MS

from .closed_loop import ClosedLoop, LoopConfig
from .uncertain import STEER_BY, STEERING, UncertaintyLoop
from .progress import Progress
from .runlog import RunLog

REPO = Path(__file__).resolve().parents[3]
SIM_LIBRARY = REPO / "gaits" / "sim.json"
# The loop's planning margin covers the tracking error it lets pass before replanning: the
# default replan threshold (3 cm) plus the localizer's noise (about 0.5 cm at 0.4 camera scale).
DEFAULT_MARGIN_CM = 3.5
# Camera frames a second written to run.mcap in simulation (of simulated time); hardware runs
# write every frame at full size (docs/visualization.md: sizes per minute). The loop itself
# still sees every frame.
SIM_CAMERA_HZ = 5.0
# ... and at most this wide: a 1080p simulated frame is written at 960x540 (a rendered frame's
# noise makes a full-HD JPEG about 200 kB; `make run` is about 7 simulated minutes).
SIM_CAMERA_MAX_WIDTH = 960


# The files of one run in its output folder. A folder holding any of the first two holds a run:
# it is refused unless Options.force, and with force these files are removed first, so the
# folder never mixes two runs.
RUN_FILES = ("summary.json", "log.jsonl", "report.png", "video.mp4", "trace.txt", "run.mcap")
# The simulated camera's frame (world image x camera_scale^2) is allocated per frame.
MAX_FRAME_PIXELS = 40_000_000


class SessionError(Exception):
    """The run could not start (bad world, gait library, firmware missing...)."""


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) ended the run: raised by run() after the robot was stopped and the
    summary and report were written. A KeyboardInterrupt, so callers that stop on Ctrl-C (a
    bench, a sweep) still stop; .summary is the run's summary (interrupted: true)."""

    def __init__(self, summary: dict):
        super().__init__("interrupted")
        self.summary = summary


def prepare_out(out, force: bool = False, create: bool = True) -> Path | None:
    """The run folder, created; SessionError when it is a file or already holds a run (unless force:
    then the earlier run's files are removed). create=False only checks."""
    if out is None:
        return None
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SessionError(f"--out {out}: is a file, expected a folder for the run")
    held = [f for f in RUN_FILES[:2] if (out / f).exists()]
    if held and not force:
        raise SessionError(f"--out {out}: already holds a run ({', '.join(held)}); choose a new"
                           f" folder, or give --force to replace that run")
    if not create:
        return out
    if force:
        for f in RUN_FILES:
            (out / f).unlink(missing_ok=True)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SessionError(f"--out {out}: cannot create the folder ({exc.strerror})") from None
    return out


def _discard_out(out, remove_folder: bool) -> None:
    if out is None:
        return
    for f in RUN_FILES:
        (Path(out) / f).unlink(missing_ok=True)
    if remove_folder:
        try:
            Path(out).rmdir()
        except OSError:
            pass            # something else is in it: leave it


def default_out(root: str | Path = "out") -> Path:
    """A new time-stamped run folder under `root` (out/run-20261215-034512, -2, -3... if taken)."""
    import time
    stamp = time.strftime("run-%Y%m%d-%H%M%S")
    root = Path(root)
    path, k = root / stamp, 1
    while path.exists():
        k += 1
        path = root / f"{stamp}-{k}"
    return path


@dataclass
class Options:
    world: str
    sim: bool = True
    port: str | None = None
    camera: str | None = None           # hardware: --camera SRC (index, device, URL, video file)
    calibration: str | None = None      # hardware: calibration file (plane homography, intrinsics)
    gaits: str | None = None
    robot: str | None = None
    seed: int = 0
    out: str | None = None
    speed: object = "auto"
    fps: float = 30.0
    camera_scale: float = 1.0
    primitives: list | None = None
    replan_threshold_cm: float | None = None   # None: the loop's default (classic 3, uncertainty inf)
    replan_every: int | None = None            # None: the loop's default (classic 10, uncertainty 0)
    search: str | None = None
    lost_timeout_s: float = 20.0
    max_duration_s: float = 1800.0
    faults: list = field(default_factory=list)
    video: bool = False
    report: bool = True
    progress: bool = True
    margin_cm: float | None = None      # classic: extra clearance it plans with (None: DEFAULT_MARGIN_CM)
    start: tuple | None = None          # sim: true start pose (default: the world's)
    goal: tuple | None = None           # override the world's goal (x_cm, y_cm)
    firmware_resets_s: list = field(default_factory=list)   # sim: the board resets at these times
    avr: bool = False                   # sim: the emulated uno image instead of the native program
    elf: str | None = None              # sim --avr: the image (default .pio/build/uno/firmware.elf)
    max_resets: int = 3                 # firmware resets the loop survives
    force: bool = False                 # replace the run an existing `out` folder holds
    # Ctrl-C: stop the robot, write summary and report, then raise RunInterrupted (the CLI).
    # False: stop the robot and let the KeyboardInterrupt through at once (a sweep's worker,
    # whose driver cancels the task and redoes the run).
    record_interrupt: bool = True
    loop: str = "uncertainty"           # "uncertainty" (loop/uncertain.py, the default) or "classic"
                                        # (graded margins, guard, stop to replan: the paper's settings)
    epsilon: float | None = None        # uncertainty: collision probability per cycle (None: the world's)
    learn: bool = True                  # uncertainty: learn the gaits while walking
    learn_out: str | None = None        # uncertainty: write the learned library here
    steering: str = "auto"              # uncertainty: steer cycle by cycle: auto, always, never
    steer_by: str = "value"             # uncertainty: steering's choice: value or field
    primitives_model: object = None     # sim: a primitives.EdgeModel as the truth (tests)
    realtime: bool = False              # sim: the firmware's free-running clock instead of lockstep
    frame_latency_ms: float = FRAME_LATENCY_MS   # sim lockstep: frame exposure -> loop acts
    plan_latency_ms: float = PLAN_LATENCY_MS     # sim lockstep: replan decision -> new plan sent
    mcap: bool = True                   # write OUT/run.mcap (terresoro.record)
    mcap_camera_hz: float | None = None  # camera frames/s in the MCAP and live view (None: default, 0: none)
    live: bool = False                  # serve the run on a Foxglove WebSocket server (127.0.0.1)
    live_port: int = 8765               # 0: any free port (said on the progress line)
    live_hold_s: float = 0.0            # keep the live server up this long after the run


def run(opts: Options) -> dict:
    """Run the closed loop once; the summary (also written to opts.out/summary.json).

    A first Ctrl-C (or SIGTERM) ends the run: the robot is stopped, the summary and report of
    what happened are still written (summary["interrupted"] is True), then RunInterrupted is
    raised; further Ctrl-Cs are ignored until then (terresoro.interrupt)."""
    from contextlib import nullcontext

    from terresoro.interrupt import first_interrupt_only
    with first_interrupt_only() if opts.record_interrupt else nullcontext():
        summary = _run(opts)
    if summary.get("interrupted"):
        raise RunInterrupted(summary)
    return summary


def _run(opts: Options) -> dict:
    try:
        world = load_world(opts.world)
        if opts.goal is not None or opts.start is not None:
            world = world.with_task(start=opts.start, goal=opts.goal)
    except (WorldError, OSError) as exc:
        raise SessionError(str(exc)) from None
    lib_path = opts.gaits or (SIM_LIBRARY if opts.sim else gaitlib.DEFAULT_LIBRARY)
    try:
        library = gaitlib.load_library(lib_path)
        robot = load_robot(opts.robot)
    except (gaitlib.GaitLibraryError, RobotFileError) as exc:
        raise SessionError(str(exc)) from None
    if (opts.avr or opts.firmware_resets_s) and not opts.sim:
        raise SessionError("--avr and --firmware-reset are simulator options (give --sim)")
    if opts.avr and opts.firmware_resets_s:
        raise SessionError("--firmware-reset needs the native firmware: it cannot be combined with --avr")
    if opts.speed not in (None, "auto") and opts.sim and not opts.realtime:
        raise SessionError("--speed is the free-running clock's: give it with --realtime "
                           "(the default lockstep clock runs as fast as the CPU allows)")
    if opts.speed not in (None, "auto"):
        try:
            opts.speed = int(opts.speed)
        except ValueError:
            raise SessionError(f"--speed must be an integer >= 1 or 'auto', got {opts.speed!r}") from None
        if opts.speed < 1:
            raise SessionError(f"--speed must be an integer >= 1 or 'auto', got {opts.speed}")
    if opts.sim:
        w_px, h_px = world.width_px, world.height_px
        if w_px * h_px * opts.camera_scale ** 2 > MAX_FRAME_PIXELS:
            raise SessionError(f"--camera-scale {opts.camera_scale:g}: the simulated camera frame"
                               f" would be {w_px * opts.camera_scale:.0f} x {h_px * opts.camera_scale:.0f}"
                               f" pixels, over the limit of {MAX_FRAME_PIXELS:,}")
    prepare_out(opts.out, opts.force, create=False)     # refused before anything is built
    cells = check_grid_size(world.size_cm, world.planner["cell_cm"], f"{opts.world}")
    if cells > LARGE_GRID_CELLS and opts.progress:
        print(f"plan-and-send: building the cost maps of a {cells:,}-cell planner grid"
              f" (one per safety margin): this takes a while...", file=sys.stderr, flush=True)
    if opts.loop not in LOOPS:
        raise SessionError(f"--loop must be one of {', '.join(LOOPS)}, got {opts.loop!r}")
    _check_loop_options(opts)
    if opts.learn_out is not None:
        if opts.loop != "uncertainty":
            raise SessionError("--learn-out needs --loop uncertainty (the classic loop does not learn)")
        if Path(opts.learn_out).resolve() == Path(lib_path).resolve():
            raise SessionError(f"--learn-out {opts.learn_out}: that is the gait library the run"
                               " plans with; write the learned one to another file")
        try:
            check_output(opts.learn_out, "--learn-out")     # before the run: never learned and lost
        except OutputError as exc:
            raise SessionError(str(exc)) from None
    uncertain = opts.loop == "uncertainty"
    threshold = opts.replan_threshold_cm if opts.replan_threshold_cm is not None else (
        math.inf if uncertain else 3.0)
    every = opts.replan_every if opts.replan_every is not None else (0 if uncertain else 10)
    try:
        if uncertain:
            extra = {} if opts.epsilon is None else {"epsilon": opts.epsilon}
            planner = Planner(world, library, collision_check="chance", objective="time", **extra)
        else:
            margin = DEFAULT_MARGIN_CM if opts.margin_cm is None else opts.margin_cm
            planner = make_planners(world, library, margin)
    except PlanningError as exc:
        raise SessionError(str(exc)) from None
    own = planner if uncertain else planner[-1]      # the classic loop's last: the world's margin
    try:
        # the goal on the map and clear of the obstacles, before anything starts (it was found
        # only by the first plan, after the robot had been started and localized)
        own.cost_to_go(world.goal)
    except PlanningError as exc:
        raise SessionError(f"{'--goal' if opts.goal is not None else opts.world}: {exc}") from None
    if opts.sim and opts.start is None:
        # the simulated robot is put at the world's start: its body must not overlap an obstacle
        # there (a program may still place it so on purpose, with Options.start: a contact test)
        (x, y), radius = world.start[:2], own.params["robot_radius_cm"]
        if own.clearance_cm(x, y) < radius:
            raise SessionError(f"{opts.world}: start ({x:.1f}, {y:.1f}) cm: the simulated robot's"
                               f" body (radius {radius:g} cm) would overlap an obstacle or the"
                               " border there")
    config = LoopConfig(replan_threshold_cm=threshold, replan_every=every,
                        search=opts.search, lost_timeout_s=opts.lost_timeout_s,
                        max_duration_s=opts.max_duration_s, max_resets=opts.max_resets)
    rig = _make_rig(opts, world, library, robot)
    new_folder = opts.out is not None and not Path(opts.out).exists()
    prepare_out(opts.out, opts.force)
    try:
        recorder = _make_recorder(opts, world, planner)   # before the rig starts: a bad port moves nothing
    except BaseException:
        _discard_out(opts.out, new_folder)
        raise
    localizer = None
    if not opts.sim:
        from terresoro.localize.localizer import Localizer
        localizer = Localizer(robot, rig.to_world, rig.camera_model)
    log = RunLog(opts.out)
    progress = Progress(enabled=opts.progress)
    video = None
    if recorder is not None:
        log.listeners.append(recorder.on_record)
        if recorder.sink.live_url:
            progress.say(f"live view: {recorder.sink.live_url} (Foxglove: open connection, Foxglove WebSocket)")
    try:
        try:
            rig.start()
        except Exception as exc:   # firmware binary missing, port busy, handshake refused
            log.close()
            if recorder is not None:
                recorder.discard()   # no recording of a run that did not start
                recorder = None
            _discard_out(opts.out, new_folder)       # no run happened: leave no folder that says one did
            raise SessionError(f"could not start the {'simulator' if opts.sim else 'robot'}: {exc}") from None
        if opts.video and opts.out:
            from .video import VideoWriter
            video = VideoWriter(Path(opts.out) / "video.mp4", rig.fps)
        if uncertain:
            config.guard_cm = -math.inf            # the chance check subsumes the guard
            loop = UncertaintyLoop(rig, world, library, robot, config=config, log=log,
                                   progress=progress, planner=planner, learn=opts.learn,
                                   steering=opts.steering, steer_by=opts.steer_by,
                                   localizer=localizer, on_frame=video.write if video else None)
        else:
            loop = ClosedLoop(rig, world, library, robot, config=config, log=log, progress=progress,
                              planner=planner, localizer=localizer,
                              on_frame=video.write if video else None)
        progress.say(f"plan-and-send: world {world.name}, gaits {library.name} ({lib_path}), "
                     f"{_rig_words(opts, rig)}")
        loop.on_frame = _on_frame(video, recorder, log)     # the video and the recording
        loop.catch_interrupt = opts.record_interrupt
        summary = loop.run()
        summary["gaits_path"] = str(lib_path)
        summary["loop"] = opts.loop
        if uncertain and opts.learn_out:
            # every motion's estimate, spreads at the noise scale, the switch cycles learned
            # apart from the measured ones (GaitEstimator.library)
            loop.estimator.library(learned_spread=True, learned_apart=True).save(opts.learn_out)
            summary["learn_out"] = str(opts.learn_out)
        summary["plans_detail"] = loop.plans
        # What `terresoro report RUN_DIR` needs to draw the run again from its folder alone.
        summary["world_path"] = str(Path(opts.world).resolve())
        summary["task"] = {"start": list(world.start), "goal": list(world.goal),
                           "goal_radius_cm": world.goal_radius_cm}
        if recorder is not None:
            recorder.flush()
            summary.update(mcap_camera_frames=recorder.camera_frames, mcap_camera_dropped=recorder.camera_dropped,
                           mcap_cost_s=recorder.cost_s, mcap_encode_s=recorder.encode_s)
            if recorder.camera_error:
                summary["mcap_camera_error"] = recorder.camera_error
        log.write_summary({k: v for k, v in summary.items() if k != "plans_detail"})
        if recorder is not None:
            recorder.on_summary({k: v for k, v in summary.items() if k != "plans_detail"})
    finally:
        if video is not None:
            video.close()
        rig.close()
        log.close()
        if recorder is not None:
            if recorder.sink.live_url and opts.live_hold_s > 0:
                progress.say(f"live view: holding {opts.live_hold_s:g} s")
                time.sleep(opts.live_hold_s)
            recorder.close()
    if opts.out and opts.report:
        from .report import report_run_dir
        report_run_dir(opts.out)       # from the folder, as `terresoro report` does
    return summary


def _make_recorder(opts: Options, world, planners):
    """The run's MCAP file and live server (terresoro.record), or None if neither is asked for."""
    mcap_path = Path(opts.out) / "run.mcap" if opts.out and opts.mcap else None
    if mcap_path is None and not opts.live:
        return None
    from terresoro.record import RunRecorder, Sink, SinkError
    from .scene import run_scene
    hz = opts.mcap_camera_hz
    if hz is None:
        hz = min(SIM_CAMERA_HZ, opts.fps) if opts.sim else None
    elif hz < 0:
        raise SessionError(f"--mcap-camera-hz must be >= 0, got {hz:g}")
    if opts.live and not 0 <= opts.live_port <= 65535:
        raise SessionError(f"--live-port must be 0..65535 (0: any free port), got {opts.live_port}")
    if mcap_path is not None:
        mcap_path.parent.mkdir(parents=True, exist_ok=True)
    try:
        sink = Sink(mcap_path, live_port=opts.live_port if opts.live else None)
    except SinkError as exc:
        raise SessionError(str(exc)) from None
    # On the lockstep clock the loop waits for the JPEG thread (simulated time stands still);
    # on hardware or --realtime a frame the thread cannot take is left out of the recording.
    return RunRecorder(sink, run_scene(world, planners), camera_hz=hz,
                       camera_max_width=SIM_CAMERA_MAX_WIDTH if opts.sim else None,
                       camera_wait=opts.sim and not opts.realtime)


def _on_frame(video, recorder, log):
    """The loop's per-frame hook: the video and the recorder, each if there is one. A recorder
    that fails is dropped with a record (as RunLog drops a failing listener): the run goes on."""
    if video is None and recorder is None:
        return None
    rec = [recorder]

    def on_frame(frame, est):
        if video is not None:
            video.write(frame, est)
        if rec[0] is not None:
            try:
                rec[0].on_frame(frame.t_s, frame.image, est.image_points if est.ok else None)
            except Exception as exc:
                rec[0] = None
                log.write("listener_failed", frame.t_s, listener="camera frames to the MCAP",
                          error=f"{type(exc).__name__}: {exc}")
    return on_frame


def _rig_words(opts, rig) -> str:
    if not opts.sim:
        return f"port {opts.port}"
    clock = f"firmware x{rig.speed} (real time)" if rig.realtime else "lockstep clock"
    return f"sim seed {opts.seed}, {clock}"


MARGIN_STEP_CM = 0.5
LOOPS = ("uncertainty", "classic")


def _check_loop_options(opts: Options) -> None:
    """An option of one loop given to the other is refused: silently ignored, it would make the
    user believe a run was made with settings it never had."""
    if opts.loop == "uncertainty" and opts.margin_cm is not None:
        raise SessionError("--margin-cm is the classic loop's planning margin (add --loop classic);"
                           " the uncertainty loop keeps clear by --epsilon")
    if opts.loop == "classic" and opts.epsilon is not None:
        raise SessionError("--epsilon is the uncertainty loop's collision probability; the classic"
                           " loop keeps clear by --margin-cm")
    if opts.loop == "classic" and not opts.learn:
        raise SessionError("--no-learn: the classic loop does not learn (the uncertainty loop does)")
    if opts.steering not in STEERING:
        raise SessionError(f"--steer must be one of {', '.join(STEERING)}, not {opts.steering!r}")
    if opts.loop == "classic" and opts.steering != "auto":
        raise SessionError("--steer is the uncertainty loop's: the classic loop always follows plans")
    if opts.steer_by not in STEER_BY:
        raise SessionError(f"--steer-by must be one of {', '.join(STEER_BY)}, not {opts.steer_by!r}")
    if opts.loop == "classic" and opts.steer_by != "value":
        raise SessionError("--steer-by is the uncertainty loop's: the classic loop does not steer")


def make_planners(world, library, margin_cm: float, step_cm: float = MARGIN_STEP_CM) -> list:
    """Planners with decreasing safety margins: margin_cm, margin_cm - step_cm, ... down to the
    world's own planner (margin 0), last.

    The world's c-space rule (world.py: occupied where exp(-d / cost_decay_cm) exceeds
    occupancy_threshold) leaves the body under a centimetre from an obstacle on the c-space
    border, and the real (or simulated) robot strays by a few centimetres between replans. The
    loop therefore plans with the inflation distance d grown by a margin. When the measured pose
    has strayed inside the full margin, the loop plans with the largest margin the pose is still
    outside of (ClosedLoop._attempts), so the new path keeps the clearance the robot has instead
    of being allowed to hug the world's c-space border. A margin whose c-space swallows the goal
    is left out.
    """
    if margin_cm < 0:
        raise SessionError(f"--margin-cm must be >= 0, got {margin_cm}")
    # beyond this no cell of the world is free; and 1e300 - 0.5 is 1e300: the loop below spun
    most = max(world.size_cm) / 2.0
    if margin_cm > most:
        raise SessionError(f"--margin-cm {margin_cm:g}: over half the world's extent ({most:.1f} cm),"
                           f" where no cell would be free")
    base = Planner(world, library)
    decay, thr = base.params["cost_decay_cm"], base.params["occupancy_threshold"]
    d0 = decay * math.log(1.0 / thr)
    out = []
    m = float(margin_cm)
    while m > 1e-9:
        try:
            out.append(Planner(world, library, occupancy_threshold=math.exp(-(d0 + m) / decay)))
        except PlanningError:
            pass     # e.g. the goal lies inside this margin
        m -= step_cm
    return out + [base]


def _make_rig(opts: Options, world, library, robot):
    if opts.sim:
        from terresoro.sim.clock import HostLatency
        from terresoro.sim.harness import SimRig
        for option, v in (("--frame-latency-ms", opts.frame_latency_ms),
                          ("--plan-latency-ms", opts.plan_latency_ms)):
            if not (math.isfinite(v) and v >= 0):
                raise SessionError(f"{option} must be a finite number of ms >= 0, got {v}")
        latency = HostLatency(frame_ms=opts.frame_latency_ms, plan_ms=opts.plan_latency_ms)
        trace = Path(opts.out) / "trace.txt" if opts.out else None
        return SimRig(world, library, robot, seed=opts.seed, speed=opts.speed, fps=opts.fps,
                      camera_scale=opts.camera_scale,
                      primitives=opts.primitives_model if opts.primitives_model is not None else opts.primitives,
                      faults=opts.faults, trace_path=trace, start_pose=opts.start,
                      firmware_resets_s=opts.firmware_resets_s, avr=opts.avr, elf=opts.elf,
                      realtime=opts.realtime, latency=latency)
    from terresoro.localize.plane import CalibrationError, load_calibration
    from .hardware import HardwareRig
    calibration = None
    if opts.calibration:
        try:
            calibration = load_calibration(opts.calibration)
            calibration.require_plane(opts.calibration)
        except CalibrationError as exc:
            raise SessionError(str(exc)) from None
    return HardwareRig(opts.port, opts.camera, library, world, calibration=calibration,
                       calibration_name=str(opts.calibration or ""), fps=opts.fps)
