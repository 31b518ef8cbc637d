"""`terresoro world capture`: a world file from the overhead camera (docs/hardware.md)."""
from __future__ import annotations

from pathlib import Path

from terresoro.cli import CommandError


def _floats(text, n, what):
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != n:
        raise CommandError(f"{what}: expected {n} comma-separated numbers, got {text!r}")
    return v


def cmd_world_capture(args) -> int:
    from terresoro.localize.capture import LatestFrameGrabber, SourceError, open_camera
    from terresoro.localize.plane import CalibrationError, load_calibration
    from terresoro.localize.robot import RobotFileError, load_robot
    from terresoro.survey import Colours, SurveyError, load_colours, survey_frames, write_world
    out = Path(args.out)
    if out.suffix not in (".yaml", ".yml"):
        raise CommandError(f"--out {out}: a world file ends in .yaml")
    targets = [out, out.with_suffix(".png"), out.with_name(out.stem + ".preview.png")]
    inputs = {Path(p).resolve() for p in (args.calibration, args.colours, args.robot) if p}
    clash = [str(t) for t in targets if t.resolve() in inputs]
    if clash:
        raise CommandError(f"--out {out}: would overwrite the input {clash[0]}")
    existing = [str(t) for t in targets if t.exists()]
    if existing and not args.force:
        raise CommandError(f"--out {out}: {existing[0]} exists (give --force to replace it)")
    if args.frames < 1:
        raise CommandError(f"--frames must be >= 1, got {args.frames}")
    try:
        cal = load_calibration(args.calibration)
        cal.require_plane(args.calibration)
        robot = load_robot(args.robot)
        colours = load_colours(args.colours) if args.colours else Colours()
    except (CalibrationError, RobotFileError, SurveyError) as exc:
        raise CommandError(str(exc)) from None
    frames = []
    try:
        source = open_camera(args.camera)
        grabber = LatestFrameGrabber(source) if source.live else None
        try:
            while len(frames) < args.frames:
                item = grabber.get(timeout=5.0) if grabber else source.read()
                if item is None:
                    break
                frames.append(item[2])
        finally:
            grabber.close() if grabber else source.close()
    except SourceError as exc:
        raise CommandError(str(exc)) from None
    if not frames:
        raise CommandError(f"{args.camera}: no frames came")
    try:
        s = survey_frames(frames, cal, robot, colours, resolution_cm=args.resolution_cm,
                          size_cm=_floats(args.size_cm, 2, "--size-cm") if args.size_cm else None,
                          start=_floats(args.start, 3, "--start") if args.start else None,
                          require_obstacles=not args.allow_no_obstacles)
    except SurveyError as exc:
        raise CommandError(f"{args.camera}: {exc}") from None
    try:
        paths = write_world(s, out, goal_radius_cm=args.goal_radius_cm,
                            provenance={"camera": str(args.camera), "calibration": str(args.calibration)})
    except OSError as exc:
        raise CommandError(f"--out {out}: {exc}") from None
    w, h = s.info["size_cm"]
    print(f"{len(frames)} frames -> {w:.1f} x {h:.1f} cm at {args.resolution_cm:g} cm/px; obstacles "
          f"{s.info['obstacle_cm2']:.0f} cm2, unseen {s.info['unseen_cm2']:.0f} cm2; goal "
          f"({s.goal_cm[0]:.1f}, {s.goal_cm[1]:.1f}) cm; start ({s.start[0]:.1f}, {s.start[1]:.1f}) cm, "
          f"{s.start[2]:.0f} deg")
    print(f"wrote {paths['world']}, {paths['image'].name}; check {paths['preview']}")
    return 0


def add_commands(sub) -> None:
    from terresoro.survey.survey import DEFAULT_RESOLUTION_CM
    p = sub.add_parser("world", help="world files from the overhead camera")
    wsub = p.add_subparsers(dest="world_command", metavar="SUBCOMMAND")
    wsub.required = True
    c = wsub.add_parser("capture", help="a world file (map + goal + start) from the camera",
                        description="Grab frames, rectify them through the calibration, segment the "
                                    "obstacles and the target by colour, localize the robot; write "
                                    "the map_server YAML + PNG and a preview.")
    c.add_argument("--camera", required=True, metavar="SRC", help="index, device, URL or video file")
    c.add_argument("--calibration", required=True, metavar="C.yaml",
                   help="calibration with the floor plane (`terresoro calibrate plane`)")
    c.add_argument("--out", required=True, metavar="W.yaml", help="world file to write (and W.png, W.preview.png)")
    c.add_argument("--frames", type=int, default=5, help="frames to average (default 5)")
    c.add_argument("--colours", metavar="COLOURS.yaml",
                   help="obstacle_hsv / target_hsv ranges (default: pink paper obstacles, green target)")
    c.add_argument("--resolution-cm", type=float, default=DEFAULT_RESOLUTION_CM,
                   help=f"cm per map pixel (default {DEFAULT_RESOLUTION_CM}, the paper's)")
    c.add_argument("--size-cm", metavar="W,H", help="the world's extent (default: as far as the camera sees)")
    c.add_argument("--start", metavar="X,Y,THETA", help="the start pose instead of the localized robot")
    c.add_argument("--goal-radius-cm", type=float, default=3.0, help="goal radius (default 3)")
    c.add_argument("--robot", help="robot file (default robots/terresoro.yaml)")
    c.add_argument("--allow-no-obstacles", action="store_true", help="an open arena is not an error")
    c.add_argument("--force", action="store_true", help="replace an existing world file")
    c.set_defaults(func=cmd_world_capture)
