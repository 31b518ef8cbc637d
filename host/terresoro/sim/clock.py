"""Whose time the simulator runs on: the harness's (lockstep, the default) or the wall clock's.

Lockstep (``LockstepTime``): the firmware program's clock stands still until the harness moves
it (terresoro.link.lockstep). The harness moves it to each frame's time, the firmware handles
every millisecond on the way (so state timing is exact), and the harness reads every byte and
trace line of that time before it renders the frame. Nothing waits on wall time, so a run costs
only its rendering, localization and planning, and the same seed gives the same run on an idle
machine or a loaded one. The host's own reaction time is a model (``HostLatency``), applied in
simulated time.

Real time (``WallClockTime``, ``--realtime``): the firmware's free-running clock (``--speed S``
times wall time). The harness estimates that clock from Status and event stamps and waits for it;
if the loop is slower than the firmware, frames fall behind (``lag_s``) and the robot walks on
while the loop decides: what a slow pipeline on a real bench does, but dependent on the machine.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

# Measured on this project's pipeline (docs/simulator.md, "The clock"): render + localize of a
# 1080p frame about 5 ms (bench/loop_frame_cost.py); a replan with the loop's library 15-80 ms on
# the paper worlds (bench/plan_timing.py).
FRAME_LATENCY_MS = 5.0     # [ms] from a frame's exposure to the loop acting on its pose
PLAN_LATENCY_MS = 50.0     # [ms] from the decision to replan to the new plan's first command
RX_TIMEOUT_S = 30.0        # [s wall] for the host's reader to take what the board wrote
AVR_RESYNC_S = 0.5         # [s wall] between clock re-syncs from Status with the emulated AVR


@dataclass(frozen=True)
class HostLatency:
    """The host's reaction time in simulated time (lockstep only; in real time it is real)."""
    frame_ms: float = FRAME_LATENCY_MS
    plan_ms: float = PLAN_LATENCY_MS

    def __post_init__(self):
        for name in ("frame_ms", "plan_ms"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"host latency {name} must be a finite number >= 0 ms, got {v}")


class LockstepTime:
    """Simulated time = the firmware's own clock, moved only by ``run_to``.

    ``epoch_ms`` is the simulated time of the current boot's clock 0 (a board that resets starts
    its clock again). ``rx_base`` ties the board's count of bytes written (its ``AT`` reply) to the
    link's count of bytes read: the reader has everything of a time when
    ``link.rx_bytes == rx_base + tx``.

    A board that says when its next deadline is (the native program: terresoro.link.lockstep)
    writes nothing and changes no output before it unless it is sent something, so time short
    of it passes without a round trip to the board: ``at_ms`` (the current boot's time) runs
    ahead of the board's clock, and the board is brought there before the host writes to it
    (the link's ``before_write``), so every command lands at its simulated time."""

    lockstep = True

    def __init__(self, clock, link=None):
        self.clock = clock
        self.link = link
        self.epoch_ms = 0
        self.rx_base = 0
        self.at_ms = 0

    def attach(self, link) -> None:
        """After the handshake (the board's clock stands still, nothing is in flight)."""
        self.link = link
        _, tx = self.clock.now()
        self.rx_base = link.rx_bytes - tx
        self.at_ms = self.clock.t_ms
        link.before_write = self._before_write

    def now_ms(self) -> float:
        return self.epoch_ms + self.at_ms

    def run_to(self, t_ms: float) -> float:
        """Bring simulated time to t_ms, the board and all it wrote up to then with it (the
        board itself only when something of it is due by then); 0 s lag, always."""
        target = int(math.floor(t_ms - self.epoch_ms + 1e-9))
        due = self.clock.next_ms
        if due is not None and target < due:
            self.at_ms = max(self.at_ms, target)
        else:
            self._move_board(target)
        return 0.0

    def _move_board(self, target: int) -> None:
        _, tx = self.clock.advance(target)
        self.at_ms = max(self.at_ms, self.clock.t_ms)
        if self.link is not None:
            self.link.wait_rx_bytes(self.rx_base + tx, RX_TIMEOUT_S)

    def _before_write(self) -> None:
        """The host is about to write to the board: the board must stand at the simulated time
        (the command lands then), and what it said of its next deadline no longer holds."""
        if self.at_ms > self.clock.t_ms:
            self._move_board(self.at_ms)
        self.clock.written_to()

    def elapse(self, ms: float) -> None:
        self.run_to(self.now_ms() + ms)

    def rebooted(self, clock, rx_dead: int | None = None) -> None:
        """A fresh boot's clock (at 0) replaces the dead one's, now. ``rx_dead``: the link's
        bytes read when the dead boot died, taken before the fresh one started (its BOOT may
        already be read by now); the new boot's bytes follow them."""
        self.epoch_ms = self.now_ms()
        self.clock = clock
        self.at_ms = 0
        self.rx_base = self.link.rx_bytes if rx_dead is None else rx_dead

    def on_event(self, ev) -> None:
        pass

    def reconnected(self) -> None:
        pass


class WallClockTime:
    """Simulated time = the firmware's free-running clock, estimated on the host.

    The estimate (simulated ms minus speed x wall ms) comes from a Status and is raised by every
    event's stamp (an event is stamped before it is received, never after). The emulated AVR keeps
    its own clock (paced to about wall time, 0.5-1.03x under load), so it is re-synced from a
    Status every AVR_RESYNC_S."""

    lockstep = False

    def __init__(self, speed: float, avr: bool = False):
        self.speed = speed
        self.avr = avr
        self.link = None
        self.epoch_ms = 0.0
        self._offset_ms = None
        self._synced_wall = None
        self.clock_resyncs = 0
        self.clock_correction_ms_max = 0.0   # largest step a re-sync made (how far it drifted)

    def attach(self, link) -> None:
        self.link = link
        self._sync()

    def _sync(self) -> None:
        t0 = time.monotonic()
        st = self.link.status()
        t1 = time.monotonic()
        # The status was stamped somewhere between sending and receiving: take the midpoint.
        self._offset_ms = self.epoch_ms + st.time_ms - self.speed * 1000.0 * 0.5 * (t0 + t1)
        self._synced_wall = t1

    def on_event(self, ev) -> None:
        off = self.epoch_ms + ev.time_ms - self.speed * 1000.0 * ev.host_time
        if off > self._offset_ms:
            self._offset_ms = off
        elif self.avr and off < self._offset_ms - 50.0:
            # The AVR's clock fell behind the wall-clock estimate, which the lower bound above
            # never moves back. An event that says it is 50 ms behind is believed (it was
            # stamped before it was received, so the true offset is at least this late).
            self._offset_ms = off

    def now_ms(self) -> float:
        return self._offset_ms + self.speed * 1000.0 * time.monotonic()

    def run_to(self, t_ms: float, alive=lambda: True) -> float:
        """Wait until the firmware clock has passed t_ms by a margin (every trace line and event
        up to t_ms written); returns how late that was, in simulated seconds."""
        if self.avr and time.monotonic() - self._synced_wall > AVR_RESYNC_S:
            before = self.now_ms()
            self._sync()
            self.clock_resyncs += 1
            self.clock_correction_ms_max = max(self.clock_correction_ms_max, abs(self.now_ms() - before))
        margin_ms = max(5.0, 0.015 * self.speed * 1000.0)   # 15 ms of wall time for pty + trace
        while True:
            wait_ms = t_ms + margin_ms - self.now_ms()
            if wait_ms <= 0:
                break
            time.sleep(min(wait_ms / self.speed / 1000.0, 0.05))
            if not alive():
                break
        return max(0.0, (self.now_ms() - margin_ms - t_ms) / 1000.0)

    def elapse(self, ms: float) -> None:
        pass     # wall time passes by itself

    def rebooted(self, clock=None, rx_dead: int | None = None) -> None:
        # The fresh firmware's clock starts about now; reconnected() re-syncs the rest from its
        # Status, a few ms of startup later.
        self.epoch_ms = self.now_ms()

    def reconnected(self) -> None:
        self._sync()
