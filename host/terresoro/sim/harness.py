"""The simulator rig: native firmware + simulated robot + overhead camera, on simulated time.

    rig = SimRig(world, library_path, robot, seed=1)
    rig.start()                       # firmware on a pty, RobotLink handshaken
    frame = rig.next_frame()          # the clock moved to the frame's time, rendered at 30 Hz
    events = rig.events_until(frame.t_s)

Frame k shows the robot at t = k / fps of simulated time: the harness brings the firmware to t
(sim/clock.py: in lockstep, the default, it moves the firmware's clock there itself; in real time
it waits for the free-running clock), feeds the limb trace up to t to the SimRobot, and renders
the true pose there. In lockstep the loop then gets the frame ``HostLatency.frame_ms`` later
(the clock is moved on by that much before the frame is handed over, so the loop's commands
land then), and a replan costs ``HostLatency.plan_ms`` of simulated time (``host_delay``).
In real time, a loop slower than the firmware sees frames late instead (``lag_s``).
``speed='auto'`` (real time only) measures render + localize cost first and picks the fastest
integer speed the CPU keeps up with.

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
from .clock import HostLatency, LockstepTime, WallClockTime
from .collision import CollisionChecker
from .motion import TruthModel
from .reboot import RebootableFirmware
from .robot import SimRobot
from .trace import TraceTail


# The collision judge looks at the true pose at least this often, whatever the camera's frame
# rate: a loop fed at the paper's 6 Hz feedback (--fps 6), or frames skipped while a replan ran,
# must not blind it. 30 Hz, the camera's default rate, at which it always looked.
JUDGE_PERIOD_MS = 1000.0 / 30.0


@dataclass
class Frame:
    t_s: float                       # time of the frame (firmware clock in simulation)
    image: np.ndarray                # BGR
    truth: tuple | None = None       # (x_cm, y_cm, theta_deg) true pose, simulation only
    state: int | None = None         # true curl state, simulation only
    collided: bool = False           # footprint on an obstacle since the last frame, simulation only
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class CameraFault:
    """Between t0_s and t1_s the camera is dark ('dark') or every marker is covered ('cover')."""
    t0_s: float
    t1_s: float
    kind: str = "dark"


def make_camera(world, robot, seed: int, scale: float = 1.0, reuse_buffers: bool = False):
    """An OverheadCamera over the world at ``scale`` times the world image's resolution."""
    mask = world.obstacle_mask
    if scale != 1.0:
        import cv2
        w, h = int(round(world.width_px * scale)), int(round(world.height_px * scale))
        mask = cv2.resize(mask.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
    px_per_cm = scale / world.resolution_cm
    cam = OverheadCamera(robot, mask, px_per_cm=px_per_cm, size=(mask.shape[1], mask.shape[0]),
                         target_cm=world.goal, seed=seed, reuse_buffers=reuse_buffers)
    return cam, px_per_cm


class SimRig:
    """See the module docstring. ``library`` is what the firmware is checked against (hash)."""

    kind = "sim"

    def __init__(self, world, library, robot, *, seed: int = 0, speed="auto", fps: float = 30.0,
                 camera_scale: float = 1.0, primitives=None, motion_noise: float = 1.0,
                 faults=(), trace_path=None, binary=None, start_pose=None,
                 firmware_resets_s=(), avr: bool = False, elf=None, realtime: bool = False,
                 latency: HostLatency | None = None):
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
        # The emulated uno is in lockstep too (the runner steps its cycle counter to the
        # harness's times, docs/avr-emulation.md "Lockstep"); --realtime paces it to the wall.
        self.realtime = bool(realtime)
        self.clock_mode = "realtime" if self.realtime else "lockstep"
        self.latency = latency or HostLatency()
        if self.avr and self.resets_s:
            raise ValueError("firmware resets are simulated with the native firmware only, not with --avr")
        ss = np.random.SeedSequence(self.seed)
        truth_seed, cam_seed = (int(s.generate_state(1)[0]) for s in ss.spawn(2))
        self.truth_model = TruthModel(primitives, seed=truth_seed, noise=motion_noise)
        # The loop localizes a frame before it asks for the next, so the camera may draw each
        # frame into arrays of its own (no full-frame copy; whoever keeps a frame copies it).
        self.camera, self.px_per_cm = make_camera(world, robot, cam_seed, camera_scale,
                                                  reuse_buffers=True)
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
        self._judged_tick = None        # the last JUDGE_PERIOD_MS tick the collision judge saw
        self._pending_trace: deque = deque()
        self._tail: TraceTail | None = None     # the current boot's trace, opened on first read
        self._events: list = []
        self.time = None                # sim/clock.py: LockstepTime or WallClockTime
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
        if self.realtime:
            self._start_realtime()
        else:
            self._start_lockstep()
        # The loop's frames start now.
        self._k = int(math.ceil(self.fw_now_ms() / 1000.0 * self.fps))
        self.t_wall0 = time.monotonic()
        self.link.add_listener(self._on_event)

    def _start_lockstep(self) -> None:
        self.speed = None
        if self.avr:
            from terresoro.link.avr import AvrEmulator
            self.fw = AvrEmulator(self.elf, trace=self.trace_path, lockstep=True)
        elif self.resets_s:
            self.fw = RebootableFirmware(self.binary, trace=self.trace_path, lockstep=True)
        else:
            self.fw = NativeFirmware(self.binary, trace=self.trace_path, lockstep=True)
        self.fw.start()
        # seq from 1, not from the wall clock: the same run sends the same bytes.
        self.link = RobotLink.open(self.fw.port, library=self.library, first_seq=1)
        self.time = LockstepTime(self.fw.clock)
        self.time.attach(self.link)

    def _start_realtime(self) -> None:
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
        self.time = WallClockTime(self.speed, avr=self.avr)
        self.time.attach(self.link)

    @property
    def clock_resyncs(self) -> int:
        return getattr(self.time, "clock_resyncs", 0)

    @property
    def clock_correction_ms_max(self) -> float:
        return getattr(self.time, "clock_correction_ms_max", 0.0)

    def _on_event(self, ev) -> None:
        self.time.on_event(ev)

    def fw_now_ms(self) -> float:
        return self.time.now_ms()

    def elapse(self, ms: float) -> None:
        """Let ``ms`` of simulated time pass (the firmware runs; no frame is taken)."""
        if self.realtime:
            time.sleep(ms / 1000.0 / self.speed)
        else:
            self.time.elapse(ms)

    def host_delay(self, kind: str) -> None:
        """The loop spent host time on ``kind`` ('plan'): in lockstep the robot walks on for the
        modelled latency (HostLatency); in real time the time really passed."""
        if kind == "plan":
            self.time.elapse(self.latency.plan_ms)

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
        if self.realtime:
            time.sleep(0.03)             # what the dead firmware wrote is read and dispatched
        self._pull_events()
        self._pending_trace.extend(self._trace_records())
        now_ms = self.fw_now_ms()
        self._pending_trace.extend((now_ms, "L", (limb, "C")) for limb in range(4))
        # Every byte of the dead boot has been read (run_to waits for them, commands for their
        # replies): count from here, before the fresh boot writes its BOOT, which the reader may
        # take before or after rebooted() runs.
        rx_dead = self.link.rx_bytes
        trace = self.fw.reboot()
        # The fresh firmware's clock starts now: its time 0 is the reset's simulated time.
        self.time.rebooted(getattr(self.fw, "clock", None), rx_dead)
        if self._tail is not None:
            self._tail.close()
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
        self.time.reconnected()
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
        if self._tail is not None:
            self._tail.close()
            self._tail = None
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
        self._k += 1
        t_ms = t_s * 1000.0
        if self.realtime:
            alive = lambda: self.fw is None or self.fw.alive()   # noqa: E731
            lag = self.time.run_to(t_ms, alive)
        else:
            # One move to where the loop will act on this frame (its latency later): the trace
            # and events up to t_ms come with it, and what lies beyond waits in the queues.
            lag = self.time.run_to(t_ms + self.latency.frame_ms)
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
        collided = self._collided_until(t_ms, state)
        return Frame(t_s, image, pose, state, collided, {"lag_s": lag})

    def _collided_until(self, t_ms, state) -> bool:
        """Whether the footprint touched an obstacle at t_ms (in ``state``) or at any judge tick
        (a multiple of JUDGE_PERIOD_MS) since the last frame."""
        hit = self.collisions.hits(self.robot.pose_at(t_ms), state)
        last = math.floor(t_ms / JUDGE_PERIOD_MS + 1e-9)      # the latest tick at or before t_ms
        tick = last if self._judged_tick is None else self._judged_tick + 1
        self._judged_tick = max(last, tick - 1)
        while not hit and tick * JUDGE_PERIOD_MS < t_ms - 1e-6:
            t = tick * JUDGE_PERIOD_MS
            hit = self.collisions.hits(self.robot.pose_at(t), self.robot.state_at(t))
            tick += 1
        return hit

    def _trace_records(self):
        """New trace lines of the current boot, on the simulated clock."""
        if self._tail is None:
            self._tail = TraceTail(self.trace_path)
        recs = self._tail.read()
        if self.time.epoch_ms:
            recs = [(t + self.time.epoch_ms, kind, args) for t, kind, args in recs]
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
            if self.time.epoch_ms:
                ev = dataclasses.replace(ev, time_ms=ev.time_ms + self.time.epoch_ms)
            self._events.append(ev)

    def events_until(self, t_s: float) -> list:
        """Link events stamped at or before t_s on the simulated clock, in order."""
        self._pull_events()
        out = [e for e in self._events if e.time_ms <= t_s * 1000.0]
        self._events = [e for e in self._events if e.time_ms > t_s * 1000.0]
        return out

    def event_time_s(self, ev) -> float:
        return ev.time_ms / 1000.0
