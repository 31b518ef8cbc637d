"""`terresoro localize` and `terresoro calibrate colors|camera|plane` (docs/localization.md)."""
from __future__ import annotations

import csv
import math
import time
from contextlib import ExitStack
from pathlib import Path

import cv2
import numpy as np
import yaml

from terresoro.cli import CommandError, argtypes
from terresoro.localize.plane import MAX_PX_PER_CM
from terresoro.outfile import atomic_path, check_output, refuse_inputs


def add_commands(sub):
    p = sub.add_parser("localize", help="robot poses from an overhead camera, a video or frames",
                       description="Track the robot's markers and write one pose per frame.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--camera", metavar="SRC",
                     help="live camera: an index (0), a device (/dev/video0) or a URL (http://... MJPEG, "
                          "rtsp://...); a video file is read frame by frame")
    src.add_argument("--video", metavar="F", help="video file")
    src.add_argument("--frames", metavar="DIR", help="folder of frames, read in file-name order")
    p.add_argument("--robot", metavar="R.yaml", help="robot file (default: robots/terresoro.yaml)")
    to = p.add_mutually_exclusive_group(required=True)
    to.add_argument("--calibration", metavar="C.yaml",
                    help="calibration file (plane homography, optional camera intrinsics)")
    to.add_argument("--px-per-cm", type=argtypes.float_range(0.0, MAX_PX_PER_CM, lo_open=True), metavar="S",
                    help="plain scale, pixels per cm")
    p.add_argument("--fps", type=argtypes.float_range(0.0, argtypes.MAX_FPS, lo_open=True), metavar="F",
                   help="frame rate: timestamps of a frames folder (default 30) or a video "
                        "(default: the file's), or the rate asked of a camera")
    p.add_argument("--out", required=True, metavar="poses.csv", help="CSV of poses, one row per frame")
    p.add_argument("--preview", metavar="out.mp4", help="video of the frames with markers and pose drawn")
    p.add_argument("--mcap", metavar="out.mcap",
                   help="the frames, markers and poses for Foxglove (every frame; docs/visualization.md)")
    p.add_argument("--max-frames", type=argtypes.count, metavar="N", help="stop after N frames")
    p.set_defaults(func=cmd_localize)

    c = sub.add_parser("calibrate", help="marker colours, camera intrinsics, floor plane")
    csub = c.add_subparsers(dest="what", metavar="WHAT")
    csub.required = True
    col = csub.add_parser("colors", help="marker HSV ranges from a sample frame")
    col.add_argument("--frame", required=True, help="a frame showing the markers")
    col.add_argument("--points", required=True, nargs="+", type=argtypes.uv, metavar="U,V",
                     help="pixel centres of the markers in the frame")
    col.add_argument("--radius-px", type=argtypes.positive, default=5.0, help="marker radius in the frame (px)")
    col.add_argument("--out", metavar="hsv.yaml", help="also write the marker_hsv block to this file")
    col.set_defaults(func=cmd_calibrate_colors)

    cam = csub.add_parser("camera", help="intrinsics and distortion from chessboard images")
    cam_src = cam.add_mutually_exclusive_group(required=True)
    cam_src.add_argument("--images", metavar="DIR", help="folder of chessboard images")
    cam_src.add_argument("--camera", metavar="SRC",
                         help="grab the views from this camera while the board is moved round the "
                              "arena (index, device, URL or video file)")
    cam.add_argument("--views", type=argtypes.int_range(1, 1000), default=10,
                     help="with --camera: distinct board views to collect (default 10)")
    cam.add_argument("--timeout", type=argtypes.positive, default=60.0,
                     help="with --camera: give up collecting views after this many seconds")
    cam.add_argument("--board", required=True, type=_board, metavar="COLSxROWS",
                     help="inner corners, e.g. 9x6 (each at least 2)")
    cam.add_argument("--square-mm", type=argtypes.positive, required=True, help="side of one square")
    cam.add_argument("--out", required=True, metavar="C.yaml")
    cam.set_defaults(func=cmd_calibrate_camera)

    pl = csub.add_parser("plane", help="floor-plane homography from four or more known points")
    pl.add_argument("--image-points", required=True, nargs="+", type=argtypes.uv, metavar="U,V",
                    help="pixel positions of the points (in the raw frame)")
    pl.add_argument("--world-points", required=True, nargs="+", type=argtypes.xy, metavar="X,Y",
                    help="their world positions in cm (x right, y up)")
    pl_src = pl.add_mutually_exclusive_group()
    pl_src.add_argument("--frame", metavar="F.png",
                        help="a frame of the camera: its size is recorded (and checked against the points)")
    pl_src.add_argument("--camera", metavar="SRC", help="as --frame, from one frame of this camera")
    pl.add_argument("--camera-calibration", metavar="C.yaml",
                    help="intrinsics: points are undistorted first, and the camera section is kept")
    pl.add_argument("--out", required=True, metavar="C.yaml")
    pl.set_defaults(func=cmd_calibrate_plane)


# ---- helpers ------------------------------------------------------------------------------
def _board(text: str) -> tuple[int, int]:
    import argparse
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected COLSxROWS inner corners like 9x6, got {text!r}") from None
    if cols < 2 or rows < 2:
        raise argparse.ArgumentTypeError(f"a chessboard needs at least 2x2 inner corners, got {text!r}")
    return cols, rows


def _frame_files(folder) -> list:
    from terresoro.localize.capture import IMAGE_SUFFIXES
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES) if folder.is_dir() else []


def _robot(path):
    from terresoro.localize import RobotFileError, load_robot
    try:
        return load_robot(path)
    except RobotFileError as exc:
        raise CommandError(str(exc)) from None


def _calibration(path):
    from terresoro.localize import CalibrationError, load_calibration
    try:
        return load_calibration(path)
    except CalibrationError as exc:
        raise CommandError(str(exc)) from None


# ---- localize -----------------------------------------------------------------------------
def cmd_localize(args):
    from terresoro.localize import Localizer
    from terresoro.localize.capture import LatestFrameGrabber, SourceError, open_source
    from terresoro.localize.preview import draw_estimate

    refuse_inputs({"--out": args.out, "--preview": args.preview},
                  {"--video": args.video, "--calibration": args.calibration, "--robot": args.robot,
                   "--frames": _frame_files(args.frames) if args.frames else None})
    check_output(args.out, "--out")
    if args.preview:
        check_output(args.preview, "--preview")
    robot = _robot(args.robot)
    camera = None
    cal = None
    if args.calibration:
        cal = _calibration(args.calibration)
        if cal.plane is None:
            raise CommandError(f"{args.calibration}: no 'plane' section (run `terresoro calibrate "
                               f"plane`) and no --px-per-cm given")
        to_world, camera = cal.plane, cal.camera
    else:
        to_world = args.px_per_cm
    recorder = None
    if args.mcap:
        from terresoro.record import RunRecorder, Sink, SinkError
        from terresoro.record.taps import RecordingLocalizer
        if Path(args.mcap).resolve() in {Path(p).resolve() for p in (args.video, args.frames) if p}:
            raise CommandError(f"--mcap {args.mcap}: that is the input")
        try:
            recorder = RunRecorder(Sink(args.mcap))
        except SinkError as exc:
            raise CommandError(str(exc)) from None
    try:
        source = open_source(camera=args.camera, video=args.video, frames=args.frames, fps=args.fps)
    except SourceError as exc:
        if recorder is not None:
            recorder.close()
            Path(args.mcap).unlink(missing_ok=True)     # an empty recording of nothing
        raise CommandError(str(exc)) from None
    localizer = Localizer(robot, to_world, camera)
    if recorder is not None:
        localizer = RecordingLocalizer(localizer, recorder)
    grabber = LatestFrameGrabber(source) if source.live else None
    out = Path(args.out)
    counts = {"tracking": 0, "reacquired": 0, "lost": 0}
    n, spent = 0, 0.0
    try:
        # Both outputs under temporary names, renamed when all frames went well (ExitStack: the
        # video writer is released before its file is renamed).
        with ExitStack() as stack:
            stack.callback(grabber.close if grabber else source.close)
            fh = stack.enter_context(open(stack.enter_context(atomic_path(out)), "w", newline=""))
            writer = None
            rows = csv.writer(fh)
            rows.writerow(["frame", "t_s", "x_cm", "y_cm", "theta_deg", "markers_visible", "status"])
            while args.max_frames is None or n < args.max_frames:
                item = grabber.get(timeout=5.0) if grabber else source.read()
                if item is None:
                    break
                index, t_s, frame = item
                if n == 0 and args.calibration and cal.image_size is not None \
                        and tuple(cal.image_size) != (frame.shape[1], frame.shape[0]):
                    raise CommandError(f"{args.calibration}: made for {cal.image_size[0]}x"
                                       f"{cal.image_size[1]} frames, but the source gives "
                                       f"{frame.shape[1]}x{frame.shape[0]}")
                t0 = time.perf_counter()
                try:
                    est = localizer.update(frame, t_s)
                except ValueError as exc:      # e.g. a grey-scale frame: no colour to track
                    raise CommandError(f"frame {index}: {exc}") from None
                spent += time.perf_counter() - t0
                n += 1
                counts[est.status] += 1
                if est.pose is None:
                    rows.writerow([index, f"{t_s:.4f}", "", "", "", 0, est.status])
                else:
                    x, y, th = est.pose
                    rows.writerow([index, f"{t_s:.4f}", f"{x:.3f}", f"{y:.3f}", f"{th:.2f}",
                                   est.markers_visible, est.status])
                if args.preview:
                    if writer is None:
                        fps = args.fps or getattr(source, "fps", None) or 30.0
                        preview_tmp = stack.enter_context(atomic_path(args.preview))
                        writer = cv2.VideoWriter(str(preview_tmp), cv2.VideoWriter_fourcc(*"mp4v"),
                                                 fps, (frame.shape[1], frame.shape[0]))
                        stack.callback(writer.release)
                        if not writer.isOpened():
                            raise CommandError(f"--preview {args.preview}: cannot open for writing")
                    writer.write(draw_estimate(frame, est))
            if n == 0:
                raise CommandError("the source gave no frames")
    except SourceError as exc:
        raise CommandError(str(exc)) from None
    except OSError as exc:
        raise CommandError(f"{exc.filename or out}: {exc.strerror}") from None
    finally:
        if recorder is not None:
            recorder.close()
    dropped = f", {grabber.dropped} dropped by the capture thread" if grabber else ""
    print(f"{n} frames: {counts['tracking']} tracking, {counts['reacquired']} reacquired, "
          f"{counts['lost']} lost; {1000 * spent / n:.2f} ms per frame{dropped} -> {out}")
    return 0


# ---- calibrate ----------------------------------------------------------------------------
def cmd_calibrate_colors(args):
    from terresoro.localize.calibrate import colours_from_samples
    if args.out:
        refuse_inputs({"--out": args.out}, {"--frame": args.frame})
        check_output(args.out, "--out")
    frame = cv2.imread(args.frame, cv2.IMREAD_COLOR)
    if frame is None:
        raise CommandError(f"{args.frame}: not a readable image")
    if args.radius_px > max(frame.shape[:2]):     # its disc is allocated: 100000 px asked for 40 GB
        raise CommandError(f"--radius-px {args.radius_px:g}: larger than the frame"
                           f" ({frame.shape[1]}x{frame.shape[0]})")
    try:
        r = colours_from_samples(frame, np.array(args.points), args.radius_px)
    except ValueError as exc:
        raise CommandError(f"{args.frame}: {exc}") from None
    block = {"marker_hsv": {"low": list(r.low), "high": list(r.high)}}
    text = yaml.safe_dump(block, default_flow_style=None, sort_keys=False)
    print(text, end="")
    print(f"# {r.marker_pixels} marker pixels in range; {r.other_pixels} pixels elsewhere in the "
          f"frame also in range" + (" (check the frame: floor or obstacles match)" if r.other_pixels > 50 else ""))
    if args.out:
        from terresoro.outfile import atomic_write
        atomic_write(args.out, text)
    return 0


def _grab_one(src):
    """One frame of a camera (the newest, for a live one)."""
    from terresoro.localize.capture import LatestFrameGrabber, SourceError, open_camera
    try:
        source = open_camera(src)
        if not source.live:
            item = source.read()
            source.close()
        else:
            with LatestFrameGrabber(source) as grabber:
                item = grabber.get(timeout=5.0)
    except SourceError as exc:
        raise CommandError(str(exc)) from None
    if item is None:
        raise CommandError(f"{src}: no frame came")
    return item[2]


def _board_views(src, inner, want: int, timeout_s: float):
    """Frames of a live camera in which the board is found, each one differing from the ones
    kept (some corner moved 20 px or more): the board was moved between them."""
    from terresoro.localize.capture import LatestFrameGrabber, SourceError, open_camera
    kept, corners_kept = [], []
    try:
        source = open_camera(src)
        grabber = LatestFrameGrabber(source) if source.live else None
        t_end = time.monotonic() + timeout_s
        try:
            while len(kept) < want and time.monotonic() < t_end:
                item = grabber.get(timeout=5.0) if grabber else source.read()
                if item is None:
                    break
                img = item[2]
                grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
                found, corners = cv2.findChessboardCorners(grey, inner, flags=cv2.CALIB_CB_FAST_CHECK
                                                           | cv2.CALIB_CB_ADAPTIVE_THRESH)
                if not found:
                    continue
                c = corners.reshape(-1, 2)
                if all(np.abs(c - k).max() >= 20.0 for k in corners_kept):
                    kept.append((f"view{len(kept):02d}", img))
                    corners_kept.append(c)
        finally:
            if grabber:
                grabber.close()
            else:
                source.close()
    except SourceError as exc:
        raise CommandError(str(exc)) from None
    if len(kept) < 3:
        raise CommandError(f"{src}: the {inner[0]}x{inner[1]} board was seen in {len(kept)} distinct "
                           f"views within {timeout_s:g} s; need at least 3 (move the board round the "
                           f"arena, tilted; check --board: inner corners, cols x rows)")
    return kept


def cmd_calibrate_camera(args):
    cols, rows = args.board
    check_output(args.out, "--out")
    if args.camera is not None:
        images = _board_views(args.camera, (cols, rows), args.views, args.timeout)
        return _calibrate_camera_from(images, (cols, rows), args, args.camera)
    folder = Path(args.images)
    files = _frame_files(folder)
    refuse_inputs({"--out": args.out}, {"--images": files})
    check_output(args.out, "--out")
    if not files:
        raise CommandError(f"{folder}: no images")
    images = []
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if img is None:
            raise CommandError(f"{f}: not a readable image")
        images.append((f.name, img))
    return _calibrate_camera_from(images, (cols, rows), args, folder)


def _calibrate_camera_from(images, inner, args, where):
    from terresoro.localize.calibrate import camera_from_chessboards
    from terresoro.localize.plane import save_calibration
    try:
        cal = camera_from_chessboards(images, inner, args.square_mm)
    except ValueError as exc:
        raise CommandError(f"{where}: {exc}") from None
    save_calibration(args.out, camera=cal.camera)
    k = cal.camera.matrix
    print(f"board found in {len(cal.used)} of {len(images)} images; reprojection RMS "
          f"{cal.rms_px:.3f} px; fx {k[0, 0]:.1f} fy {k[1, 1]:.1f} cx {k[0, 2]:.1f} cy {k[1, 2]:.1f}"
          f" -> {args.out}")
    if cal.rejected:
        print("board not found in: " + ", ".join(cal.rejected))
    return 0


def cmd_calibrate_plane(args):
    from terresoro.localize.calibrate import plane_from_points
    from terresoro.localize.plane import save_calibration
    refuse_inputs({"--out": args.out}, {"--camera-calibration": args.camera_calibration})
    check_output(args.out, "--out")
    img = np.array(args.image_points)
    world = np.array(args.world_points)
    camera = None
    if args.camera_calibration:
        camera = _calibration(args.camera_calibration).camera
        if camera is None:
            raise CommandError(f"{args.camera_calibration}: no 'camera' section")
        img = camera.undistort_points(img)
    size = None
    if args.frame or args.camera:
        if args.frame:
            frame = cv2.imread(args.frame, cv2.IMREAD_COLOR)
            if frame is None:
                raise CommandError(f"{args.frame}: not a readable image")
        else:
            frame = _grab_one(args.camera)
        size = (frame.shape[1], frame.shape[0])
        if camera is not None and camera.image_size and tuple(camera.image_size) != size:
            raise CommandError(f"{args.camera_calibration}: made for {camera.image_size[0]}x"
                               f"{camera.image_size[1]} frames, but {args.frame or args.camera} gives "
                               f"{size[0]}x{size[1]}")
        raw = np.array(args.image_points)
        outside = [f"{u:g},{v:g}" for u, v in raw if not (0 <= u < size[0] and 0 <= v < size[1])]
        if outside:
            raise CommandError(f"--image-points {' '.join(outside)}: outside the {size[0]}x{size[1]} frame")
    try:
        h, rms = plane_from_points(img, world)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    save_calibration(args.out, camera=camera, homography=h, image_size=size)
    scale = 1.0 / math.sqrt(abs(np.linalg.det(h[:2, :2] / h[2, 2])))
    print(f"homography from {len(img)} points, fit RMS {rms:.3f} cm, about {scale:.3f} px/cm"
          f" -> {args.out}")
    return 0
