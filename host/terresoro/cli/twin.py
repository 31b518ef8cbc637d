"""`terresoro twin`: the digital twin of the bench (docs/hardware.md)."""
from __future__ import annotations

import signal
import sys
import threading

from terresoro.cli import CommandError, argtypes


def _floats(text: str, n: int, what: str):
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != n:
        raise CommandError(f"{what}: expected {n} comma-separated numbers, got {text!r}")
    return values


def _size(text: str):
    from terresoro.loop.session import MAX_FRAME_PIXELS
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise CommandError(f"--camera-size: expected WxH like 1920x1080, got {text!r}") from None
    if w < 64 or h < 64:
        raise CommandError(f"--camera-size: {w}x{h} is too small (64x64 at least)")
    if w * h > MAX_FRAME_PIXELS:        # every frame is rendered at this size: 99999x99999 hung
        raise CommandError(f"--camera-size: {w}x{h} is {w * h:,} pixels, over the limit of"
                           f" {MAX_FRAME_PIXELS:,}")
    return w, h


def cmd_twin(args) -> int:
    from terresoro.gaitlib import DEFAULT_LIBRARY, GaitLibraryError, load_library
    from terresoro.link import FirmwareNotFound, LinkError
    from terresoro.localize.robot import RobotFileError, load_robot
    from terresoro.outfile import check_output, refuse_inputs
    from terresoro.plan.world import WorldError, load_world
    from terresoro.twin.optics import DEFAULT_DISTORTION
    from terresoro.twin.twin import Twin
    try:
        world = load_world(args.world)
        robot = load_robot(args.robot)
        library = load_library(DEFAULT_LIBRARY)
    except (WorldError, RobotFileError, GaitLibraryError) as exc:
        raise CommandError(str(exc)) from None
    if args.trace:          # the firmware truncates it at its start: never over an input
        refuse_inputs({"--trace": args.trace},
                      {"--world": args.world, "the world's image": world.image_file, "--robot": args.robot,
                       "--primitives": args.primitives, "--elf": args.elf})
        check_output(args.trace, "--trace")
    pose = args.camera_pose
    if pose not in ("oblique", "square"):
        pose = _floats(pose, 4, "--camera-pose (oblique, square or HEIGHT_CM,ROLL,PITCH,YAW)")
        if not pose[0] > 0 or any(abs(a) >= 60 for a in pose[1:]):
            raise CommandError(f"--camera-pose {args.camera_pose}: the height must be positive and "
                               f"each angle within +-60 deg of looking straight down")
    if args.camera_pose == "square" and args.show == "chessboard":
        raise CommandError("--show chessboard goes with an oblique camera (the square camera is "
                           "ideal: it needs no camera calibration)")
    if args.camera_pose == "square" and args.distortion is not None:
        raise CommandError("--distortion goes with --camera-pose oblique (the square camera is ideal)")
    dist = DEFAULT_DISTORTION if args.distortion is None else _floats(args.distortion, 5, "--distortion")
    if not args.fps > 0:
        raise CommandError(f"--fps must be positive, got {args.fps}")
    start = args.start
    try:
        twin = Twin(world, robot, library.transition_ms, seed=args.seed, avr=args.avr, elf=args.elf,
                    camera=pose, distortion=dist, size=_size(args.camera_size),
                    fps=args.fps, http_port=args.http_port, start_pose=start, show=args.show,
                    primitives=args.primitives, trace_path=args.trace,
                    stamp_frames=args.stamp_frames)
        port, url = twin.start()
    except (FirmwareNotFound, LinkError, OSError, ValueError) as exc:
        raise CommandError(f"cannot start the twin: {exc}") from None
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    print(f"PORT {port}", flush=True)
    print(f"CAMERA {url}", flush=True)
    print(f"twin: world {world.name}, {twin.board.firmware} firmware at real time, camera "
          f"{twin.camera_truth()['pose']} {twin.camera_truth()['image_size'][0]}x{twin.camera_truth()['image_size'][1]}"
          f" at {args.fps:g} fps, seed {args.seed}; truth at {url}truth; Ctrl-C stops", file=sys.stderr,
          flush=True)
    try:
        while not done.wait(0.5):
            if not twin.board.alive():
                print("twin: the firmware ended", file=sys.stderr, flush=True)
                return 1
    finally:
        twin.stop()
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("twin", help="the digital twin of the bench: board on a serial port, camera on HTTP",
                       description="Stand in for the bench: the firmware behind a serial port, a simulated "
                                   "robot moved by its limb outputs, an overhead camera served as MJPEG "
                                   "on 127.0.0.1. Prints PORT and CAMERA, runs until stopped.")
    p.add_argument("--world", required=True, help="world file: the arena the camera sees")
    p.add_argument("--avr", action="store_true", help="the uno image under simavr instead of the native program")
    p.add_argument("--elf", help="with --avr: the image (default .pio/build/uno/firmware.elf)")
    p.add_argument("--seed", type=argtypes.seed, default=0, help="seed of the robot's motion and the camera's noise")
    p.add_argument("--camera-pose", default="oblique", metavar="oblique|square|H,ROLL,PITCH,YAW",
                   help="oblique (default): 180 cm up, tilted (roll -5, pitch 9, yaw 4 deg), distorting "
                        "lens; square: the ideal camera square over the arena at the world image's "
                        "scale; or a mount of your own: height in cm and tilts in deg, aimed at the "
                        "arena's centre")
    p.add_argument("--distortion", metavar="K1,K2,P1,P2,K3",
                   help="lens distortion of the oblique camera (OpenCV's model; default -0.12,0.03,0,0,0)")
    p.add_argument("--camera-size", default="1920x1080", metavar="WxH", help="oblique camera's frame size")
    p.add_argument("--fps", type=argtypes.float_range(0.0, argtypes.MAX_FPS, lo_open=True), default=30.0, help="camera frames per second")
    p.add_argument("--http-port", type=argtypes.int_range(0, 65535), default=0, help="camera server port (default: a free one)")
    p.add_argument("--start", type=argtypes.pose, metavar="X,Y,THETA", help="the robot's start pose (default: the world's)")
    p.add_argument("--show", choices=("none", "marks", "chessboard"), default="none",
                   help="calibration target shown from the start (or GET /show?target=... later)")
    p.add_argument("--robot", help="robot file (default robots/terresoro.yaml)")
    p.add_argument("--primitives", action="append", help="primitives CSV of the truth model")
    p.add_argument("--trace", help="keep the firmware's limb trace in this file")
    p.add_argument("--stamp-frames", action="store_true",
                   help="draw each frame's number in its top-left corner (bench/twin_latency.py reads it)")
    p.set_defaults(func=cmd_twin)
