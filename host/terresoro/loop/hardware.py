"""The real robot as a rig for the closed loop: a RobotLink on a serial port and a camera.

The camera is any source ``--camera SRC`` names (an index, a device path, a URL, a video file;
``terresoro.localize.capture``), read on its own thread that keeps only the newest frame, so a
slow loop skips frames rather than falling behind the robot. Frames are stamped when grabbed,
events when received, both on the host's monotonic clock (seconds since the camera opened).

Where world centimetres come from: a calibration file (``calibrate plane`` homography, and the
``calibrate camera`` intrinsics to undistort marker centroids), or with none the world image's
own scale -- the camera is then taken to be square over the arena at the world image's size,
and a camera whose frames have another size is refused.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from terresoro.link import RobotLink
from terresoro.link.errors import FirmwareReset
from terresoro.localize.capture import LatestFrameGrabber, SourceError, describe_camera, open_camera
from terresoro.localize.plane import Calibration, ScaleMapping

FIRST_FRAME_TIMEOUT_S = 5.0
FRAME_TIMEOUT_S = 2.0     # a live camera silent this long is gone: the loop stops the robot


class RigError(RuntimeError):
    """The rig cannot start or go on (camera, calibration); the message says which and why."""


@dataclass
class Frame:
    """A camera frame as the loop takes it (the simulator's Frame has the same fields)."""
    t_s: float
    image: np.ndarray
    truth: tuple | None = None
    state: int | None = None
    collided: bool = False
    info: dict = field(default_factory=dict)


def check_frame_size(frame_wh, calibration: Calibration | None, world, calibration_name="") -> None:
    """Refuse a calibration (or, without one, a world image) made for other frames."""
    w, h = frame_wh
    if calibration is not None:
        size = calibration.image_size
        if size is not None and tuple(size) != (w, h):
            raise RigError(f"{calibration_name or 'the calibration'}: made for {size[0]}x{size[1]} "
                           f"frames, but the camera gives {w}x{h}")
    elif (world.width_px, world.height_px) != (w, h):
        raise RigError(f"the camera gives {w}x{h} frames but the world image is "
                       f"{world.width_px}x{world.height_px} px: without --calibration the camera "
                       f"must be square over the arena at the world image's scale (run `terresoro "
                       f"calibrate plane` and give --calibration C.yaml)")


class HardwareRig:
    kind = "hardware"
    clock_mode = "realtime"     # the robot walks on while the host computes (SimRig: "lockstep")

    def __init__(self, port: str, camera, library, world, calibration: Calibration | None = None,
                 calibration_name: str = "", fps: float = 30.0):
        self.port, self.camera_src, self.library, self.world = port, str(camera), library, world
        self.camera_name = describe_camera(self.camera_src)
        self.calibration = calibration
        self.calibration_name = calibration_name
        self.fps = fps
        self.px_per_cm = 1.0 / world.resolution_cm
        if calibration is not None:
            self.to_world = calibration.plane
            self.camera_model = calibration.camera
            self.px_per_cm = calibration.plane.px_per_cm
        else:
            self.to_world = ScaleMapping(self.px_per_cm, world.height_px)
            self.camera_model = None
        self.speed = 1
        self.link = None
        self._grabber = None
        self._first = None
        self._t0 = None
        self._events = []

    def start(self) -> None:
        self.link = RobotLink.open(self.port, library=self.library)
        try:
            self._open_camera()
        except BaseException:
            self.close()          # the robot is stopped and the link closed, once
            raise

    def _open_camera(self) -> None:
        try:
            source = open_camera(self.camera_src, fps=self.fps)
        except SourceError as exc:
            raise RigError(str(exc)) from None
        self._t0 = source.t0
        self._grabber = LatestFrameGrabber(source)
        first = self._get(FIRST_FRAME_TIMEOUT_S)
        h, w = first[2].shape[:2]
        check_frame_size((w, h), self.calibration, self.world, self.calibration_name)
        self._first = first

    def _get(self, timeout: float):
        try:
            item = self._grabber.get(timeout=timeout)
        except SourceError as exc:
            raise RigError(f"{self.camera_name}: {exc}") from None
        if item is None:
            raise RigError(f"{self.camera_name} delivers no frames (waited {timeout:g} s)")
        if item[2] is None or item[2].ndim != 3:
            raise RigError(f"{self.camera_name} delivers frames that are not colour images")
        return item

    def next_frame(self) -> Frame:
        if self._first is not None:
            item, self._first = self._first, None
        else:
            item = self._get(FRAME_TIMEOUT_S)
        _, t, img = item
        return Frame(t, img)

    def events_until(self, t_s: float) -> list:
        while (ev := self.link.next_event(timeout=0)) is not None:
            self._events.append(ev)
        out = [e for e in self._events if self.event_time_s(e) <= t_s]
        self._events = [e for e in self._events if self.event_time_s(e) > t_s]
        return out

    def event_time_s(self, ev) -> float:
        return ev.host_time - self._t0

    def reconnect(self):
        """After a firmware reset (the board keeps its port): take the link's pending
        FirmwareReset, handshake again (gait library hash checked). Returns Info."""
        try:
            while (ev := self.link.next_event(timeout=0)) is not None:
                self._events.append(ev)
        except FirmwareReset:
            pass
        info = self.link.handshake(self.library, boot_wait=3.0)
        self._events.clear()    # the dead plan's events and the BOOT: not a second reset
        return info

    def close(self) -> None:
        """Stop the limbs and close the link and the camera; safe to call more than once."""
        link, self.link = self.link, None
        if link is not None:
            try:
                link.stop()
            except Exception:     # the link may be what failed; closing it is all that is left
                pass
            finally:
                link.close()
        grabber, self._grabber = self._grabber, None
        if grabber is not None:
            grabber.close()
