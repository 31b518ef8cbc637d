"""The simulator rig: native firmware + simulated robot + overhead camera, on the firmware clock.

    rig = SimRig(world, library_path, seed=1)
    rig.start()                       # firmware on a pty, RobotLink handshaken
    frame = rig.next_frame()          # waits for the firmware clock, renders at 30 Hz sim time
    events = rig.events_until(frame.t_s)

Time is the firmware's clock (``--speed S`` times wall time). Frame k shows the robot at
t = k / fps: the harness waits until the firmware clock has passed t by a margin (so every trace
line and event up to t has been written), feeds the trace up to t to the SimRobot, and renders
the true pose there. If rendering is slower than the firmware, frames fall behind the firmware
clock instead of being dropped (``lag_s`` says by how much): the loop then reacts late, as a
slow camera pipeline would, but still sees every frame. ``speed='auto'`` measures render +
localize cost first and picks the fastest integer speed the CPU keeps up with.

The loop receives only ``Frame.image``; ``Frame.truth`` is for collision checks and logs.
"""
from __future__ import annotations

import dataclasses
import math
import tempfile
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from terresoro.link import NativeFirmware, RobotLink
from terresoro.link.errors import FirmwareReset
from terresoro.localize.localizer import Localizer

from .camera import OverheadCamera
from .collision import CollisionChecker
from .motion import TruthModel
from .reboot import RebootableFirmware
from .robot import SimRobot
from .trace import TraceTail


AVR_RESYNC_S = 0.5     # wall seconds between clock re-syncs from Status with the emulated AVR


@dataclass
class Frame:
    t_s: float                       # time of the frame (firmware clock in simulation)
    image: np.ndarray                # BGR
    truth: tuple | None = None       # (x_cm, y_cm, theta_deg) true pose, simulation only
    state: int | None = None         # true curl state, simulation only
    collided: bool = False           # footprint on an obstacle, simulation only
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class CameraFault:
    """Between t0_s and t1_s the camera is dark ('dark') or every marker is covered ('cover')."""
    t0_s: float
    t1_s: float
    kind: str = "dark"


def make_camera(world, robot, seed: int, scale: float = 1.0):
    """An OverheadCamera over the world at ``scale`` times the world image's resolution."""
    mask = world.obstacle_mask
    if scale != 1.0:
        import cv2
        w, h = int(round(world.width_px * scale)), int(round(world.height_px * scale))
        mask = cv2.resize(mask.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
    px_per_cm = scale / world.resolution_cm
    cam = OverheadCamera(robot, mask, px_per_cm=px_per_cm, size=(mask.shape[1], mask.shape[0]),
                         target_cm=world.goal, seed=seed)
    return cam, px_per_cm


class SimRig:
    """See the module docstring. ``library`` is what the firmware is checked against (hash)."""

    kind = "sim"

    def __init__(self, world, library, robot, *, seed: int = 0, speed="auto", fps: float = 30.0,
                 camera_scale: float = 1.0, primitives=None, motion_noise: float = 1.0,
                 faults=(), trace_path=None, binary=None, start_pose=None,
                 firmware_resets_s=(), avr: bool = False, elf=None):
        self.world = world
        self.library = library
        self.robot_def = robot
        self.seed = int(seed)
        self.fps = float(fps)
        self.requested_speed = speed
        self.faults = list(faults)
        # Simulated times at which the board resets (a rig hook: the firmware process is killed
        # and a fresh one boots behind the same port), and whether the firmware is the emulated
        # uno image (terresoro.link.avr) instead of the native program.
        self.resets_s = sorted(float(t) for t in firmware_resets_s)
        self.resets_done = 0
        self.avr = bool(avr)
        self.elf = elf
        self.firmware = "avr" if self.avr else "native"
        if self.avr and self.resets_s:
            raise ValueError("firmware resets are simulated with the native firmware only, not with --avr")
        ss = np.random.SeedSequence(self.seed)
        truth_seed, cam_seed = (int(s.generate_state(1)[0]) for s in ss.spawn(2))
        self.truth_model = TruthModel(primitives, seed=truth_seed, noise=motion_noise)
        self.camera, self.px_per_cm = make_camera(world, robot, cam_seed, camera_scale)
        self.collisions = CollisionChecker(world, robot.body)
        self.start_pose = tuple(start_pose if start_pose is not None else world.start)
        self.robot = SimRobot(self.truth_model, self.start_pose, transition_ms=library.transition_ms)
        self._tmp = None
        if trace_path is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="terresoro-sim-")
            trace_path = Path(self._tmp.name) / "trace.txt"
        self.trace_path = Path(trace_path)
        self.binary = binary
        self.fw: NativeFirmware | None = None
        self.link: RobotLink | None = None
        self.speed = None
        self._k = 0
        self._pending_trace: deque = deque()
        self._events: list = []
        self._offset_ms = None          # simulated time (ms) minus speed x wall clock (ms)
        self._epoch_ms = 0.0            # simulated time at the current boot's firmware time 0
        self._synced_wall = None        # when the clock was last re-synced from a Status (AVR)
        self.clock_resyncs = 0
        self.clock_correction_ms_max = 0.0   # largest step a re-sync made (how far it drifted)
        self.lag_s_max = 0.0
        self.frames_skipped = 0
        self.lag_s_sum = 0.0
        self.frame_cost_s = None
        self.t_wall0 = None

    # ---- start and stop -------------------------------------------------------------------
    def calibrate(self, frames: int = 12) -> float:
        """Wall seconds to render and localize one tracked frame (a throw-away localizer; the
        first two frames, searched whole, are not timed)."""
        loc = Localizer(self.robot_def, self.px_per_cm)
        x, y, th = self.start_pose
        for k in range(frames + 2):
            if k == 2:
                t0 = time.perf_counter()
            img = self.camera.render((x, y, th), 0, t_s=0.0)
            loc.update(img, k / self.fps)
        return (time.perf_counter() - t0) / frames

    def start(self) -> None:
        self.frame_cost_s = self.calibrate()
        if self.avr:
            # The emulated uno paces its cycle counter to real time (Info.clock_speed is 1);
            # a faster pace is not something the emulation can promise on a loaded machine.
            self.speed = 1
        elif self.requested_speed in (None, "auto"):
            # Frames cost fps * cost wall seconds per simulated second; keep 40 % headroom for
            # the loop, planning and the firmware itself.
            self.speed = max(1, int(0.6 / (self.fps * self.frame_cost_s)))
        else:
            self.speed = max(1, int(self.requested_speed))
        if self.avr:
            from terresoro.link.avr import AvrEmulator
            self.fw = AvrEmulator(self.elf, speed=1, trace=self.trace_path)
        elif self.resets_s:
            self.fw = RebootableFirmware(self.binary, speed=self.speed, trace=self.trace_path)
        else:
            self.fw = NativeFirmware(self.binary, speed=self.speed, trace=self.trace_path)
        self.fw.start()
        self.link = RobotLink.open(self.fw.port, library=self.library)
        self._sync_clock()
        # The loop's frames start now: frame times are on the firmware clock.
        self._k = int(math.ceil(self.fw_now_ms() / 1000.0 * self.fps))
        self.t_wall0 = time.monotonic()
        self.link.add_listener(self._on_event)

    def _sync_clock(self) -> None:
        t0 = time.monotonic()
        st = self.link.status()
        t1 = time.monotonic()
        # The status was stamped somewhere between sending and receiving: take the midpoint.
        self._offset_ms = self._epoch_ms + st.time_ms - self.speed * 1000.0 * 0.5 * (t0 + t1)
        self._synced_wall = t1

    def _on_event(self, ev) -> None:
        # Events are stamped on arrival, never early: each one bounds the clock offset from below.
        off = self._epoch_ms + ev.time_ms - self.speed * 1000.0 * ev.host_time
        if off > self._offset_ms:
            self._offset_ms = off
        elif self.avr and off < self._offset_ms - 50.0:
            # The emulated AVR's clock is its own: paced emulation runs at 0.5-1.03x wall time,
            # so its clock falls behind the wall-clock estimate, and the lower bound above never
            # moves it back. An event that says the clock is 50 ms behind is believed (it was
            # stamped before it was received, so the true offset is at least this late).
            self._offset_ms = off

    def fw_now_ms(self) -> float:
        return self._offset_ms + self.speed * 1000.0 * time.monotonic()

    # ---- the board resets (rig hook) --------------------------------------------------------
    def reset_firmware(self) -> None:
        """Reset the board now: kill the firmware process, release the limbs (a resetting MCU's
        pins let go of the motor drivers), boot a fresh firmware behind the same port.

        Simulated time goes on: the new boot's clock starts at 0, so its events and trace lines
        are shifted by the simulated time of the reset (the epoch). The loop notices the
        reset from the BOOT event (or the link's FirmwareReset) and calls reconnect()."""
        if not isinstance(self.fw, RebootableFirmware):
            raise RuntimeError("this rig's firmware cannot be reset (no firmware_resets_s given)")
        self.fw.kill()
        time.sleep(0.03)                 # what the dead firmware wrote is read and dispatched
        self._pull_events()
        self._pending_trace.extend(self._trace_records())
        now_ms = self.fw_now_ms()
        self._pending_trace.extend((now_ms, "L", (limb, "C")) for limb in range(4))
        # The fresh firmware's clock starts about now: its time 0 is the reset's simulated time
        # (reconnect() re-syncs the rest from its Status, a few ms of startup later).
        self._epoch_ms = now_ms
        trace = self.fw.reboot()
        self._tail = TraceTail(trace)
        self.resets_done += 1

    def reconnect(self):
        """After a reset: take the link's pending FirmwareReset, handshake again (Hello, the
        gait library's hash checked, plan ids from Status) and re-sync the clock. Returns Info."""
        try:
            self._pull_events()
        except FirmwareReset:
            pass
        info = self.link.handshake(self.library)
        # Like the handshake's own queue: what came before it is the dead plan's or the BOOT
        # (which may be stamped after the current frame, and must not count as a second reset).
        self._events.clear()
        self._sync_clock()
        return info

    def close(self) -> None:
        if self.link is not None:
            try:
                self.link.stop()
            except Exception:   # the firmware may be gone already; we are shutting down
                pass
            self.link.close()
            self.link = None
        if self.fw is not None:
            self.fw.stop()
            self.fw = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()

    # ---- frames and events ----------------------------------------------------------------
    def next_frame(self) -> Frame:
        t_s = self._k / self.fps
        if self.resets_done < len(self.resets_s) and t_s >= self.resets_s[self.resets_done]:
            self.reset_firmware()
        if self.avr and time.monotonic() - self._synced_wall > AVR_RESYNC_S:
            # The emulated AVR keeps its own time (its cycle counter, paced to about wall time
            # but 0.5-1.03x of it under load), so the wall-clock estimate drifts from it, most
            # while the robot stands and no events come. A Status puts it right.
            before = self.fw_now_ms()
            self._sync_clock()
            self.clock_resyncs += 1
            self.clock_correction_ms_max = max(self.clock_correction_ms_max,
                                               abs(self.fw_now_ms() - before))
        self._k += 1
        t_ms = t_s * 1000.0
        margin_ms = max(5.0, 0.015 * self.speed * 1000.0)   # 15 ms of wall time for pty + trace
        while True:
            wait_ms = t_ms + margin_ms - self.fw_now_ms()
            if wait_ms <= 0:
                break
            time.sleep(min(wait_ms / self.speed / 1000.0, 0.05))
            if self.fw is not None and not self.fw.alive():
                break
        lag = max(0.0, (self.fw_now_ms() - margin_ms - t_ms) / 1000.0)
        self.lag_s_max = max(self.lag_s_max, lag)
        self.lag_s_sum += lag
        self._pending_trace.extend(self._trace_records())
        upto = []
        while self._pending_trace and self._pending_trace[0][0] <= t_ms:
            upto.append(self._pending_trace.popleft())
        self.robot.feed(upto)
        self.robot.advance_to(t_ms)
        pose = self.robot.pose_deg(t_ms)
        state = self.robot.state
        image = self._render(pose, state, t_ms, t_s)
        collided = self.collisions.hits(self.robot.pose_at(t_ms), state)
        return Frame(t_s, image, pose, state, collided, {"lag_s": lag})

    def _trace_records(self):
        """New trace lines of the current boot, on the simulated clock."""
        if not hasattr(self, "_tail"):
            self._tail = TraceTail(self.trace_path)
        recs = self._tail.read()
        if self._epoch_ms:
            recs = [(t + self._epoch_ms, kind, args) for t, kind, args in recs]
        return recs

    def _render(self, pose, state, t_ms, t_s):
        fault = next((f for f in self.faults if f.t0_s <= t_s < f.t1_s), None)
        occlude = range(self.robot_def.n_markers) if fault is not None and fault.kind == "cover" else ()
        image = self.camera.render(pose, state, motion=self.robot.velocity_at(t_ms),
                                   occlude=occlude, t_s=t_s)
        if fault is not None and fault.kind == "dark":
            image = (image // 16).astype(np.uint8)   # lens cap / light off: almost black
        return image

    def catch_up(self) -> int:
        """Skip the frames the firmware clock has already passed (after a long pause of the loop,
        e.g. planning): a live camera shows now, not a backlog. Returns the frames skipped."""
        now_k = int(math.floor(self.fw_now_ms() / 1000.0 * self.fps))
        skipped = max(0, now_k - self._k)
        self._k += skipped
        self.frames_skipped += skipped
        return skipped

    def _pull_events(self) -> None:
        while True:
            ev = self.link.next_event(timeout=0)
            if ev is None:
                break
            if self._epoch_ms:
                ev = dataclasses.replace(ev, time_ms=ev.time_ms + self._epoch_ms)
            self._events.append(ev)

    def events_until(self, t_s: float) -> list:
        """Link events stamped at or before t_s on the simulated clock, in order."""
        self._pull_events()
        out = [e for e in self._events if e.time_ms <= t_s * 1000.0]
        self._events = [e for e in self._events if e.time_ms > t_s * 1000.0]
        return out

    def event_time_s(self, ev) -> float:
        return ev.time_ms / 1000.0
