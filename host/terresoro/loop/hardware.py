"""The real robot as a rig for the closed loop: a RobotLink on a serial port and a camera thread.

Frames and events share the host's monotonic clock (seconds since start). The capture thread
keeps only the newest frame, so a slow loop skips frames rather than falling behind the robot.
Not testable here beyond construction; it runs the same ClosedLoop as the simulator.
"""
from __future__ import annotations

import threading
import time

from dataclasses import dataclass, field

import numpy as np

from terresoro.link import RobotLink
from terresoro.link.errors import FirmwareReset


@dataclass
class Frame:
    """A camera frame as the loop takes it (the simulator's Frame has the same fields)."""
    t_s: float
    image: np.ndarray
    truth: tuple | None = None
    state: int | None = None
    collided: bool = False
    info: dict = field(default_factory=dict)


class HardwareRig:
    kind = "hardware"

    def __init__(self, port: str, camera: int, library, world, fps: float = 30.0):
        self.port, self.camera_index, self.library, self.world = port, camera, library, world
        self.fps = fps
        self.px_per_cm = 1.0 / world.resolution_cm   # the camera is calibrated to the world image
        self.speed = 1
        self.link = None
        self._cap = None
        self._latest = None
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._t0 = None
        self._events = []

    def start(self) -> None:
        import cv2
        self.link = RobotLink.open(self.port, library=self.library)
        self._cap = cv2.VideoCapture(self.camera_index)
        if not self._cap.isOpened():
            self.link.close()
            self.link = None        # closed: close() must not send Stop on it
            raise RuntimeError(f"cannot open camera {self.camera_index}")
        self._t0 = time.monotonic()
        threading.Thread(target=self._capture, name="terresoro-capture", daemon=True).start()

    def _capture(self) -> None:
        while not self._stop.is_set():
            ok, img = self._cap.read()
            t = time.monotonic() - self._t0
            with self._cond:
                self._latest = (t, img) if ok else (t, None)
                self._cond.notify_all()

    def next_frame(self) -> Frame:
        with self._cond:
            self._cond.wait_for(lambda: self._latest is not None, timeout=5.0)
            if self._latest is None or self._latest[1] is None:
                raise RuntimeError(f"camera {self.camera_index} delivers no frames")
            (t, img), self._latest = self._latest, None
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
        self._stop.set()
        if self.link is not None:
            try:
                self.link.stop()
            finally:
                self.link.close()
        if self._cap is not None:
            self._cap.release()
