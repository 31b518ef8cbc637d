"""The digital twin: the bench (board, robot, overhead camera) as the hardware commands meet it.

    twin = Twin(world, robot, seed=0, avr=False, camera="oblique")
    port, url = twin.start()      # the board's serial port; the camera's MJPEG stream
    ...                           # terresoro info --port PORT, plan-and-send --port PORT --camera URL
    twin.stop()

Real time throughout: the firmware runs at its own speed (the native program at --speed 1, or
the uno image under simavr paced to the wall clock) and the camera shoots at ``fps`` on the
host's monotonic clock. Built from the simulator's parts, exactly as ``--sim`` uses them: the
firmware's limb trace drives a ``SimRobot`` through the same ``TruthModel`` (seeded the same way
from ``seed``), and ``OverheadCamera`` paints the floor, which ``CameraView`` turns into what an
oblique camera with a distorting lens sees. Nothing on the host side knows: it gets a serial
port and a URL.

The firmware clock is tied to the host's by what crosses the serial line: an event or a status
stamped at firmware time T that arrives at host time A bounds the clock's offset by A - T; the
twin takes the least bound over the last few seconds (a sliding window, because the emulated
AVR's clock drifts from the wall clock).
"""
from __future__ import annotations

import json
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

import cv2
import numpy as np

from terresoro.sim.collision import CollisionChecker
from terresoro.sim.harness import make_camera
from terresoro.sim.motion import TruthModel
from terresoro.sim.robot import SimRobot
from terresoro.sim.trace import TraceTail

from .board import TwinBoard
from .optics import DEFAULT_DISTORTION, DEFAULT_SIZE, CameraView
from .stream import FrameBoard, MjpegServer
from .targets import Chessboard, ReferenceMarks

CLOCK_WINDOW_S = 3.0
TRUTH_FRAMES_KEPT = 3000         # 100 s at 30 fps
JPEG_QUALITY = 90
ORTHO_OVERSAMPLE = 1.3


class FirmwareClock:
    """Firmware milliseconds from host monotonic seconds (see the module docstring)."""

    def __init__(self, t_started: float):
        self._samples: deque = deque()
        self.offset_s = t_started        # until the first sample: the firmware's clock began
        self.samples = 0

    def observe(self, arrival_s: float, stamp_ms: float) -> None:
        self._samples.append((arrival_s, arrival_s - stamp_ms / 1000.0))
        self.samples += 1
        while self._samples and self._samples[0][0] < arrival_s - CLOCK_WINDOW_S:
            self._samples.popleft()
        self.offset_s = min(off for _, off in self._samples)

    def now_ms(self, t_s: float) -> float:
        return (t_s - self.offset_s) * 1000.0


class Twin:
    def __init__(self, world, robot, library_transition_ms: int = 450, *, seed: int = 0,
                 avr: bool = False, elf=None, binary=None, camera="oblique",
                 distortion=DEFAULT_DISTORTION, size=DEFAULT_SIZE, fps: float = 30.0,
                 http_port: int = 0, start_pose=None, primitives=None, motion_noise: float = 1.0,
                 trace_path=None, show: str = "none", stamp_frames: bool = False):
        # camera: "oblique" (the default mount), "square" (the ideal camera), or a mount
        # (height_cm, roll_deg, pitch_deg, yaw_deg) aimed at the arena's centre.
        if isinstance(camera, str) and camera not in ("oblique", "square"):
            raise ValueError(f"camera pose must be 'oblique', 'square' or (height, roll, pitch, yaw), got {camera!r}")
        self.world, self.robot_def = world, robot
        self.fps = float(fps)
        self.seed = int(seed)
        ss = np.random.SeedSequence(self.seed)           # as SimRig: the same streams per seed
        truth_seed, cam_seed = (int(s.generate_state(1)[0]) for s in ss.spawn(2))
        self.truth_model = TruthModel(primitives, seed=truth_seed, noise=motion_noise)
        self.square = camera == "square"
        if self.square:
            self.view = None
        elif camera == "oblique":
            self.view = CameraView.fitted(world.size_cm, size, distortion)
        else:
            height, *tilt = (float(v) for v in camera)
            self.view = CameraView.fitted(world.size_cm, size, distortion, tilt_deg=tuple(tilt),
                                          height_cm=height)
        # The floor is painted at the world image's scale, or less when the camera sees it at
        # less (ORTHO_OVERSAMPLE times the camera's finest floor scale): painting is most of a
        # frame's cost.
        scale = 1.0
        if self.view is not None:
            scale = min(1.0, ORTHO_OVERSAMPLE * self.view.floor_scale_px_per_cm() * world.resolution_cm)
        self.ortho, self.ortho_px_per_cm = make_camera(world, robot, cam_seed, scale)
        self.start_pose = tuple(start_pose if start_pose is not None else world.start)
        self.robot = SimRobot(self.truth_model, self.start_pose, transition_ms=library_transition_ms)
        self.collisions = CollisionChecker(world, robot.body)
        self._tmp = None
        if trace_path is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="terresoro-twin-")
            trace_path = Path(self._tmp.name) / "trace.txt"
        self.board = TwinBoard(trace_path, avr=avr, elf=elf, binary=binary)
        self.frames = FrameBoard()
        self.server = MjpegServer(self.frames, http_port, handlers={
            "/truth": self._h_truth, "/show": self._h_show, "/marks": self._h_marks,
            "/camera": self._h_camera, "/commands": self._h_commands, "/stats": self._h_stats,
            "/transitions": self._h_transitions, "/fault": self._h_fault})
        self.marks = ReferenceMarks.for_world(world.size_cm)
        self.chessboard = Chessboard()
        self.show = show
        self.stamp_frames = bool(stamp_frames)   # the frame number drawn in a corner (for bench/)
        self.camera_on = True                      # off: frames are rendered but not served
        self.truth: deque = deque(maxlen=TRUTH_FRAMES_KEPT)
        self.clock = None
        self._tail = None
        self._pending: deque = deque()
        self._stop = threading.Event()
        self._thread = None
        self.frames_rendered = 0
        self.frames_late = 0
        self.collision_frames = 0
        self.collisions_count = 0
        self._in_collision = False

    # ---- start and stop -------------------------------------------------------------------
    def start(self) -> tuple[str, str]:
        port = self.board.start()
        self.clock = FirmwareClock(self.board.t_started)
        self._tail = TraceTail(self.board.trace)
        if self.view is not None:
            self.view.maps(self.ortho_px_per_cm, self.ortho.h)     # computed before the first frame
        self._t0 = time.monotonic()
        self._render_once(self._t0)
        self._thread = threading.Thread(target=self._run, name="twin-camera", daemon=True)
        self._thread.start()
        url = self.server.start()
        return port, url

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=3.0)
        self.server.stop()
        self.board.stop()
        if self._tail is not None:
            self._tail.close()
            self._tail = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    # ---- the camera -----------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.fps
        k = 1
        while not self._stop.is_set():
            due = self._t0 + k * period
            now = time.monotonic()
            if now < due:
                time.sleep(due - now)
            elif now - due > period:         # fell behind: shoot now, as a camera would
                self.frames_late += 1
                k = int((now - self._t0) / period)
                due = self._t0 + k * period
            k += 1
            try:
                self._render_once(time.monotonic())
            except Exception as exc:         # keep serving; say what went wrong once per kind
                print(f"twin: frame failed: {type(exc).__name__}: {exc}", flush=True)
                time.sleep(0.5)

    def _render_once(self, t_capture: float) -> None:
        for arrival, t_ms in self.board.take_event_stamps():
            self.clock.observe(arrival, t_ms)
        fw_ms = self.clock.now_ms(t_capture)
        self._pending.extend(self._tail.read())
        upto = []
        while self._pending and self._pending[0][0] <= fw_ms:
            upto.append(self._pending.popleft())
        self.robot.feed(upto)
        self.robot.advance_to(fw_ms)
        pose = self.robot.pose_deg(fw_ms)
        state = self.robot.state
        ortho = self.ortho.render(pose, state, motion=self.robot.velocity_at(fw_ms),
                                  t_s=t_capture - self._t0)
        if self.show == "marks":
            self.marks.draw(ortho, self.ortho)
        image = ortho if self.view is None else self.view.view(ortho, self.ortho_px_per_cm)
        if self.show == "chessboard":
            image = self.chessboard.draw(image, self.view, t_capture - self._t0)
        if self.stamp_frames:
            image = draw_stamp(image, self.frames_rendered + 1)
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        collided = bool(self.collisions.hits(self.robot.pose_at(fw_ms), state))
        self.collision_frames += int(collided)
        self.collisions_count += int(collided and not self._in_collision)
        self._in_collision = collided
        self.frames_rendered += 1
        self.truth.append({"frame": self.frames_rendered, "t_capture": t_capture, "fw_ms": fw_ms,
                           "pose": list(pose), "state": int(state), "collided": collided})
        if self.camera_on:
            self.frames.publish(jpeg.tobytes())

    # ---- what the twin tells about itself (not on the hardware path) -----------------------
    def camera_truth(self) -> dict:
        if self.view is None:
            s = self.ortho_px_per_cm
            h = self.ortho.h
            hom = [[1 / s, 0, 0.5 / s], [0, -1 / s, (h - 0.5) / s], [0, 0, 1]]
            return {"pose": "square", "image_size": [self.ortho.w, self.ortho.h], "px_per_cm": s,
                    "matrix": None, "dist": [0, 0, 0, 0, 0], "homography_px_to_cm": hom}
        return {"pose": "oblique", **self.view.as_dict()}

    def project(self, world_xy_cm) -> np.ndarray:
        """Raw frame pixels of floor points (the truth a calibration is judged by)."""
        if self.view is None:
            return self.ortho.world_to_px(world_xy_cm)
        return self.view.project(world_xy_cm)

    def _json(self, obj, status=200):
        return status, "application/json", (json.dumps(obj) + "\n").encode()

    def _h_truth(self, q):
        frames = list(self.truth)
        if "since" in q:
            since = float(q["since"])
            return self._json([f for f in frames if f["t_capture"] >= since])
        return self._json(frames[-1] if frames else {})

    def _h_show(self, q):
        target = q.get("target", "none")
        if target not in ("none", "marks", "chessboard"):
            return self._json({"error": f"target must be none, marks or chessboard, got {target!r}"}, 400)
        if target == "chessboard" and self.view is None:
            return self._json({"error": "the square camera is an ideal orthographic view: it needs "
                                        "no camera calibration and cannot show a chessboard"}, 400)
        n = self.frames.number
        self.show = target
        if target == "chessboard":
            self.chessboard.restart(time.monotonic() - self._t0)
        # Answer once a frame begun after the change is out: the next frame anyone gets shows it.
        self.frames.wait_newer(n + 1, timeout=3.0)
        return self._json({"show": target})

    def _h_marks(self, q):
        return self._json({"world_cm": self.marks.world_cm.tolist(),
                           "image_px": self.project(self.marks.world_cm).tolist(),
                           "radius_cm": self.marks.radius_cm})

    def _h_stats(self, q):
        return self._json({"frames": self.frames_rendered, "frames_late": self.frames_late,
                           "collisions": self.collisions_count, "collision_frames": self.collision_frames,
                           "transitions": self.robot.completed, "clock_samples": self.clock.samples,
                           "firmware": self.board.firmware,
                           "seconds": time.monotonic() - self._t0})

    def _h_fault(self, q):
        """``?camera=off``: the camera stops delivering (a pulled cable); ``?camera=on``."""
        state = q.get("camera")
        if state not in ("on", "off"):
            return self._json({"error": "give camera=on or camera=off"}, 400)
        self.camera_on = state == "on"
        return self._json({"camera": state, "t": time.monotonic()})

    def _h_transitions(self, q):
        """Every state change of the limb outputs: host time (the firmware time through the
        clock tie), firmware ms, from and to state."""
        off = self.clock.offset_s
        return self._json([[off + tr.t0_ms / 1000.0, tr.t0_ms, tr.from_state, tr.to_state]
                           for tr in list(self.robot.history)])

    def _h_camera(self, q):
        return self._json(self.camera_truth())

    def _h_commands(self, q):
        since = float(q.get("since", 0.0))
        return self._json([[t, kind] for t, kind in list(self.board.commands) if t >= since])


STAMP_BITS = 20
STAMP_BLOCK_PX = 8


def draw_stamp(image, number: int):
    """The frame number as STAMP_BITS black/white blocks along the top-left edge (JPEG keeps
    8 x 8 blocks of one colour intact), most significant bit first."""
    image = image.copy()
    b = STAMP_BLOCK_PX
    for i in range(STAMP_BITS):
        bit = (number >> (STAMP_BITS - 1 - i)) & 1
        image[0:b, i * b:(i + 1) * b] = 255 if bit else 0
    return image


def read_stamp(image) -> int:
    b = STAMP_BLOCK_PX
    n = 0
    for i in range(STAMP_BITS):
        n = (n << 1) | int(image[1:b - 1, i * b + 1:(i + 1) * b - 1].mean() > 127)
    return n
