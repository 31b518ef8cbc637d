"""RobotLink: the host's end of the serial line to the TerreSoRo firmware.

One background thread reads the port, cuts it into frames and sorts what arrives: the reply to
the command in flight, firmware events (queued with their host receive time, and handed to
listeners), and stray frames. A second thread feeds the firmware's watchdog with Pings while a
plan runs. Commands go one at a time: each waits for its reply and is resent with the *same*
seq if the reply does not come, so the firmware can tell a resend from a new command and never
executes one twice.

Failure is always an exception, never a hang: LinkTimeout (no reply after the resends),
CommandRejected (a Nack), FirmwareReset (BOOT while a plan runs), PortLost (EOF, I/O error,
the firmware process died), LibraryMismatch (handshake).
"""
from __future__ import annotations

import collections
import logging
import threading
import time

import serial

from terresoro import gaitlib
from terresoro.link.errors import (CommandRejected, FirmwareReset, LibraryMismatch, LinkError,
                                   LinkTimeout, PortLost)
from terresoro.link.frame import FrameError, FrameSplitter, encode_frame
from terresoro.link.messages import LinkEvent, decode_envelope, encode_command, mode_value, pb

log = logging.getLogger("terresoro.link")

DEFAULT_LIBRARY = object()   # sentinel: the repo's gaits/reference.json
TERMINAL_EVENTS = ("PLAN_DONE", "STOPPED")
# Nacks the firmware sends with seq 0 because it could not read the frame at all: the command in
# flight was damaged on the way (resend it) or is one the firmware can never take (too long).
_LINE_ERRORS = (pb.ERROR_BAD_CRC, pb.ERROR_UNDECODABLE)
MAX_CHUNK_STATES = 64   # proto/terresoro.options: StateSequence.states max_size
# The watchdog keeper pings every quarter of the watchdog's wall time, but never more often than
# this: below it Pings would crowd out real commands (and a 1 ms Python timer is not reliable).
FEED_FLOOR_S = 0.002
# While a plan runs the firmware sends at least one event per transition (STATE_ENTERED). When
# none has come for two transitions plus this slack, the end event is overdue: ask Status.
END_OVERDUE_SLACK_S = 0.25
END_LOST = "END_LOST"   # LinkEvent.reason of an end the host concluded from Status


def _steps_pb(steps) -> list:
    """[('T1', 3), {'gait': 'R', 'cycles': 2}, pb.Step] -> [pb.Step]; checks only the types."""
    out = []
    for i, s in enumerate(steps):
        if isinstance(s, pb.Step):
            out.append(s)
            continue
        if isinstance(s, dict):
            gait, cycles = s.get("gait"), s.get("cycles")
        else:
            gait, cycles = s
        if not isinstance(gait, str) or isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 0:
            raise ValueError(f"step {i}: expected a gait name and a whole number of cycles, got {s!r}")
        out.append(pb.Step(gait=gait, cycles=cycles))
    return out


class RobotLink:
    """A handshaken connection to the firmware. Use RobotLink.open(port, ...)."""

    def __init__(self, port: serial.SerialBase, *, timeout: float = 1.0, retries: int = 3,
                 first_seq: int | None = None):
        self.port = port
        self.port_name = getattr(port, "name", None) or getattr(port, "port", "?")
        self.timeout = timeout
        self.retries = retries
        self.info: pb.Info | None = None
        # Seq numbers only need to differ from the last command the firmware saw; starting from
        # the wall clock keeps a new session's first seq away from the previous session's last.
        self._seq = first_seq if first_seq is not None else (int(time.time() * 1000) % 0x3FFF_FFFF) + 1
        self._next_plan_id = 1
        self._cmd_lock = threading.Lock()
        self._cond = threading.Condition()
        self._pending: int | None = None      # seq of the command in flight
        self._reply: pb.Envelope | None = None
        self._line_nack: pb.Nack | None = None
        self._events: collections.deque[LinkEvent] = collections.deque()
        self._event_count = 0
        self._listeners: list = []
        self.stray: collections.deque[pb.Envelope] = collections.deque(maxlen=64)
        self.rx_bad_frames = 0
        self.rx_bytes = 0                      # bytes read from the port (all dispatched)
        # Called before every write (a lockstep clock brings the board to the simulated time).
        self.before_write = None
        self._lost: PortLost | None = None     # sticky: the port is gone
        self._reset: FirmwareReset | None = None  # raised once, then cleared
        self._active_plan: int | None = None
        self._last_ended: int | None = None    # plan_id of the last PLAN_DONE / STOPPED
        self._stream_error: LinkError | None = None
        self._stream_cancel = threading.Event()
        self._streamer: threading.Thread | None = None
        self._last_tx = time.monotonic()      # last well-formed command written (feeds the watchdog)
        self.lost_end_events = 0               # plan ends concluded from Status (end event lost)
        self._closing = threading.Event()
        self._keeper_wake = threading.Event()  # a plan started, the watchdog changed, or closing
        self._reader = threading.Thread(target=self._read_loop, name="terresoro-link-reader", daemon=True)
        self._keeper = threading.Thread(target=self._keep_alive, name="terresoro-link-watchdog", daemon=True)
        self._reader.start()
        self._keeper.start()

    # ---- opening and closing -----------------------------------------------------------
    @classmethod
    def open(cls, port: str, library=DEFAULT_LIBRARY, *, timeout: float = 1.0, retries: int = 3,
             baudrate: int = 115200, boot_wait: float = 3.0, first_seq: int | None = None) -> "RobotLink":
        """Open a device path or pyserial URL, handshake, and check the gait library.

        library: a path to a gait library file, a gaitlib.GaitLibrary, DEFAULT_LIBRARY (the
        repo's gaits/reference.json) or None to skip the check (e.g. to just read Info).
        boot_wait: seconds the handshake keeps asking: opening an Arduino's port resets it, and
        its bootloader swallows what arrives in the first ~2 s.
        """
        try:
            ser = serial.serial_for_url(port, baudrate=baudrate, timeout=0.05, write_timeout=timeout)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise PortLost(f"cannot open serial port {port}: {exc}") from None
        link = cls(ser, timeout=timeout, retries=retries, first_seq=first_seq)
        try:
            link.handshake(library, boot_wait=boot_wait)
        except BaseException:
            link.close()
            raise
        return link

    def handshake(self, library=DEFAULT_LIBRARY, boot_wait: float = 0.0) -> pb.Info:
        """Hello -> Info, the library check, and the next plan_id from Status."""
        deadline = time.monotonic() + boot_wait
        while True:
            # A lone delimiter ends whatever half frame the firmware's receiver may hold.
            self._write(b"\x00")
            try:
                info = self.hello()
                break
            except LinkTimeout:
                if time.monotonic() >= deadline:
                    raise
        if library is not None:
            if library is DEFAULT_LIBRARY:
                library = gaitlib.DEFAULT_LIBRARY
            lib = library if isinstance(library, gaitlib.GaitLibrary) else gaitlib.load_library(library)
            source = f"host gait library file {lib.path}" if lib.path else f"host gait library {lib.name!r}"
            if lib.hash != info.library_hash:
                raise LibraryMismatch(source, lib.hash, info.library_hash)
        status = self.status()
        self._next_plan_id = status.plan_id + 1 if status.plan_id < 0xFFFF_FFFF else 1
        with self._cond:
            self._events.clear()   # BOOT and whatever came before we were listening
        return info

    def close(self) -> None:
        self._stream_cancel.set()
        self._closing.set()
        self._keeper_wake.set()
        for t in (self._reader, self._keeper, self._streamer):
            if t is not None and t.is_alive() and t is not threading.current_thread():
                t.join(timeout=1.0)
        try:
            self.port.close()
        except Exception:  # closing a port that is already gone
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ---- the reader thread -------------------------------------------------------------
    def _read_loop(self) -> None:
        splitter = FrameSplitter()
        while not self._closing.is_set():
            try:
                data = self.port.read(self.port.in_waiting or 1)
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                # TypeError/AttributeError: pyserial's fd is gone because close() raced us.
                if not self._closing.is_set():
                    self._fail(PortLost(f"serial port {self.port_name} lost: {exc}"))
                return
            if not data:
                continue
            now = time.monotonic()
            for item in splitter.feed(data):
                if isinstance(item, FrameError):
                    self.rx_bad_frames += 1
                    log.warning("bad frame from firmware: %s", item)
                    continue
                try:
                    env = decode_envelope(item)
                except ValueError as exc:
                    self.rx_bad_frames += 1
                    log.warning("%s", exc)
                    continue
                self._dispatch(env, now)
            with self._cond:
                self.rx_bytes += len(data)
                self._cond.notify_all()

    def wait_rx_bytes(self, n: int, timeout: float) -> None:
        """Return once ``n`` bytes from the port have been read and every frame in them
        dispatched (a lockstep board says how many it wrote); LinkTimeout after timeout s."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self.rx_bytes < n:
                self._check()
                left = deadline - time.monotonic()
                if left <= 0:
                    raise LinkTimeout(f"{self.port_name}: read {self.rx_bytes} of the {n} bytes the"
                                      f" firmware wrote within {timeout:g} s")
                self._cond.wait(left)

    def _dispatch(self, env: pb.Envelope, now: float) -> None:
        body = env.WhichOneof("body")
        if body == "event":
            ev = LinkEvent.from_pb(env.event, now)
            with self._cond:
                if ev.kind == "BOOT" and self._active_plan is not None:
                    self._reset = FirmwareReset(f"firmware on {self.port_name} restarted while plan"
                                                f" {self._active_plan} was running; the plan is lost")
                    self._active_plan = None
                elif ev.kind in TERMINAL_EVENTS:
                    self._last_ended = ev.plan_id
                    if ev.plan_id == self._active_plan:
                        self._active_plan = None
                self._events.append(ev)
                self._event_count += 1
                self._cond.notify_all()
            for fn in list(self._listeners):
                try:
                    fn(ev)
                except Exception:  # a listener's bug must not kill the reader
                    log.exception("event listener %r failed", fn)
            return
        with self._cond:
            if self._pending is not None and env.seq == self._pending:
                self._reply = env
                self._cond.notify_all()
            elif (self._pending is not None and env.seq == 0 and body == "nack"):
                self._line_nack = env.nack
                self._cond.notify_all()
            else:
                self.stray.append(env)   # a late duplicate reply, or a Nack for raw bytes
                self._cond.notify_all()

    def _fail(self, exc: PortLost) -> None:
        with self._cond:
            if self._lost is None:
                self._lost = exc
            self._cond.notify_all()

    def _check(self) -> None:
        """Raise what went wrong in the background (called with self._cond held or not)."""
        if self._lost is not None:
            raise self._lost
        if self._reset is not None:
            exc, self._reset = self._reset, None
            raise exc
        if self._stream_error is not None:
            exc, self._stream_error = self._stream_error, None
            raise exc

    # ---- commands ----------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        if self.before_write is not None:
            self.before_write()
        try:
            self.port.write(data)
        except (serial.SerialException, OSError) as exc:
            self._fail(PortLost(f"serial port {self.port_name} lost while writing: {exc}"))
            raise self._lost from None

    def _take_seq(self) -> int:
        seq = self._seq
        self._seq = seq + 1 if seq < 0xFFFF_FFFF else 1
        return seq

    def reserve_seq(self) -> int:
        """A seq number no command of this link will use (tools writing raw frames)."""
        with self._cmd_lock:
            return self._take_seq()

    def write_raw(self, data: bytes) -> None:
        """Write bytes as they are (tests: corrupted or truncated frames). They do not count as
        feeding the watchdog: the firmware may discard them."""
        with self._cmd_lock:
            self._write(data)

    def command(self, body: str, msg=None, *, timeout: float | None = None) -> pb.Envelope:
        """Send one command and return its reply envelope; raises on Nack, timeout, lost port."""
        timeout = self.timeout if timeout is None else timeout
        with self._cond:
            if self._lost is not None:
                raise self._lost
        with self._cmd_lock:
            seq = self._take_seq()
            frame = encode_frame(encode_command(seq, body, msg))
            line_nack = None
            for attempt in range(1 + self.retries):
                with self._cond:
                    self._pending, self._reply, self._line_nack = seq, None, None
                self._write(frame)
                self._last_tx = time.monotonic()   # a well-formed command: it feeds the watchdog
                reply, line_nack = self._wait_reply(seq, timeout)
                if reply is not None:
                    break
                if line_nack is not None and line_nack.error not in _LINE_ERRORS:
                    break     # e.g. FRAME_TOO_LONG: the same bytes will never fit
                if attempt < self.retries:
                    log.info("resending %s seq %d (%s)", body, seq,
                             "line error" if line_nack is not None else "no reply")
            with self._cond:
                self._pending = None
        if reply is None:
            if line_nack is not None:
                raise CommandRejected(body, line_nack.error, line_nack.detail, 0)
            raise LinkTimeout(f"no reply to {body} (seq {seq}) on {self.port_name} within"
                              f" {timeout:g} s, sent {1 + self.retries} times")
        if reply.WhichOneof("body") == "nack":
            raise CommandRejected(body, reply.nack.error, reply.nack.detail, seq)
        return reply

    def _wait_reply(self, seq: int, timeout: float):
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                if self._lost is not None:
                    raise self._lost
                if self._reply is not None:
                    return self._reply, None
                if self._line_nack is not None:
                    return None, self._line_nack
                left = deadline - time.monotonic()
                if left <= 0:
                    return None, None
                self._cond.wait(left)

    def hello(self) -> pb.Info:
        reply = self.command("hello")
        if reply.WhichOneof("body") != "info":
            raise LinkError(f"firmware answered Hello with {reply.WhichOneof('body')}, not Info")
        self.info = reply.info
        return reply.info

    def status(self) -> pb.Status:
        reply = self.command("get_status")
        if reply.WhichOneof("body") != "status":
            raise LinkError(f"firmware answered GetStatus with {reply.WhichOneof('body')}, not Status")
        return reply.status

    def ping(self) -> None:
        self.command("ping")

    def configure(self, watchdog_ms: int) -> None:
        self.command("configure", pb.Configure(watchdog_ms=watchdog_ms))
        if self.info is not None:
            self.info.watchdog_ms = watchdog_ms
        self._keeper_wake.set()   # the feeding period changed

    def _new_plan_id(self, plan_id, mode: int) -> int:
        if plan_id is not None:
            return plan_id
        if mode == pb.APPEND and self._active_plan is not None:
            return self._active_plan
        plan_id = self._next_plan_id
        self._next_plan_id = plan_id + 1 if plan_id < 0xFFFF_FFFF else 1
        return plan_id

    def send_plan(self, steps, mode="now", plan_id: int | None = None) -> int:
        """Send gait steps [(gait, cycles), ...]; mode 'now' | 'after_cycle' | 'after_step' |
        'append'. Returns the plan_id its events will carry (append: the running plan's)."""
        self._check()
        mode = mode_value(mode)
        plan_id = self._new_plan_id(plan_id, mode)
        self.command("plan", pb.Plan(plan_id=plan_id, mode=mode, steps=_steps_pb(steps)))
        self._mark_running(plan_id)
        return plan_id

    def _mark_running(self, plan_id: int) -> None:
        with self._cond:
            # A very short plan may have ended before its Ack was read.
            if self._last_ended != plan_id:
                self._active_plan = plan_id
        # The keeper sleeps while nothing runs; from now on it pings on the watchdog's period,
        # counted from the command just sent (a Ping follows at once if its Ack was slow).
        self._keeper_wake.set()

    def stop(self) -> None:
        """Release all limbs at once and drop the plan (and any state stream)."""
        self._stream_cancel.set()
        self.command("stop")
        with self._cond:
            self._active_plan = None

    # ---- state sequences, streamed in chunks --------------------------------------------
    def send_states(self, states, mode="now", plan_id: int | None = None) -> int:
        """Run an ad-hoc sequence of curl states of any length. The first chunk (what fits the
        firmware's buffer) is sent now; a background thread appends the rest as the buffer
        frees up. Returns the plan_id; errors of the streamer surface from the next call."""
        self._check()
        states = bytes(states)
        if any(s > 15 for s in states):
            i = next(i for i, s in enumerate(states) if s > 15)
            raise ValueError(f"states[{i}] = {states[i]} is not a curl state 0..15")
        if self._streamer is not None and self._streamer.is_alive():
            self._stream_cancel.set()
            self._streamer.join(timeout=2 * self.timeout)
        mode = mode_value(mode)
        plan_id = self._new_plan_id(plan_id, mode)
        first = states[:self.chunk_capacity()]
        self.command("states", pb.StateSequence(plan_id=plan_id, mode=mode, states=first))
        self._mark_running(plan_id)
        if len(first) < len(states):
            self._stream_cancel = threading.Event()
            self._streamer = threading.Thread(target=self._stream, args=(plan_id, states, len(first)),
                                              name="terresoro-link-states", daemon=True)
            self._streamer.start()
        return plan_id

    def chunk_capacity(self) -> int:
        """States per StateSequence frame: the wire schema's 64, or less if the buffer is smaller."""
        return max(1, min(self.buffer_capacity(), MAX_CHUNK_STATES))

    def buffer_capacity(self) -> int:
        """States the firmware's buffer holds (Info.max_states)."""
        return self.info.max_states if self.info and self.info.max_states else MAX_CHUNK_STATES

    @property
    def streaming(self) -> bool:
        return self._streamer is not None and self._streamer.is_alive()

    def _stream(self, plan_id: int, states: bytes, sent: int) -> None:
        cancel = self._stream_cancel
        cap, chunk_max = self.buffer_capacity(), self.chunk_capacity()
        wall_transition = self._wall_transition_s()
        try:
            while sent < len(states) and not cancel.is_set() and not self._closing.is_set():
                st = self.status()
                if st.plan_id != plan_id or st.run != pb.RUN_STATES:
                    log.info("state stream of plan %d ended by the firmware after %d states", plan_id, sent)
                    return
                free = cap - st.queued
                want = min(len(states) - sent, chunk_max)
                # Append in batches of a full frame (or half the buffer): few frames, far ahead.
                if free >= min(want, max(1, cap // 2)):
                    chunk = states[sent:sent + min(free, want)]
                    try:
                        self.command("states", pb.StateSequence(plan_id=plan_id, mode=pb.APPEND, states=chunk))
                    except CommandRejected as exc:
                        if exc.error == "QUEUE_FULL":
                            continue
                        raise
                    sent += len(chunk)
                    continue
                with self._cond:
                    seen = self._event_count
                    self._cond.wait_for(lambda: self._event_count != seen or cancel.is_set(),
                                        timeout=wall_transition)
        except LinkError as exc:
            if not cancel.is_set():
                self._stream_error = exc

    def _wall_transition_s(self) -> float:
        info = self.info
        speed = info.clock_speed if info and info.clock_speed else 1
        return (info.transition_ms if info and info.transition_ms else 450) / speed / 1000.0

    # ---- the watchdog keeper ------------------------------------------------------------
    def feed_interval(self) -> float | None:
        """Wall seconds between Pings: a quarter of the watchdog's wall time
        (watchdog_ms / clock_speed), at least FEED_FLOOR_S; None if the watchdog is off."""
        if self.info is None or not self.info.watchdog_ms:
            return None
        return max(FEED_FLOOR_S, self.info.watchdog_ms / (self.info.clock_speed or 1) / 1000.0 / 4)

    def _keep_alive(self) -> None:
        while not self._closing.is_set():
            # Cleared before looking, so a wake-up that comes while we look is not missed.
            self._keeper_wake.clear()
            interval = self.feed_interval()
            if interval is None or self._active_plan is None or self._lost is not None:
                self._keeper_wake.wait()   # nothing to feed until a plan starts
                continue
            due = self._last_tx + interval - time.monotonic()
            if due > 0:
                self._keeper_wake.wait(due)
                continue
            # Any command feeds the watchdog: if one is in flight, look again shortly.
            if not self._cmd_lock.acquire(blocking=False):
                self._keeper_wake.wait(interval / 4)
                continue
            self._cmd_lock.release()
            try:
                self.command("ping")
            except LinkTimeout as exc:
                log.warning("watchdog ping: %s", exc)
            except LinkError:
                pass   # PortLost is reported by the reader to whoever waits

    # ---- events ------------------------------------------------------------------------
    @property
    def plan_running(self) -> bool:
        """True from a plan's Ack until its PLAN_DONE/STOPPED (what the host knows)."""
        return self._active_plan is not None

    def add_listener(self, fn) -> None:
        """fn(LinkEvent) is called from the reader thread for every event; keep it short."""
        self._listeners.append(fn)

    def next_event(self, timeout: float | None = None) -> LinkEvent | None:
        """The next event, or None after timeout seconds (None: wait as long as it takes).
        Events that arrived before a failure are delivered first, then the failure is raised."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while True:
                if self._events:
                    return self._events.popleft()
                self._check()
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return None
                self._cond.wait(left if left is not None else 0.5)

    def events(self, timeout: float | None = None):
        """Iterate over events; ends when none arrives for `timeout` seconds (None: never)."""
        while True:
            ev = self.next_event(timeout)
            if ev is None:
                return
            yield ev

    def wait_for(self, predicate, timeout: float) -> tuple[LinkEvent, list[LinkEvent]]:
        """Consume events until predicate(event); returns (that event, all events consumed).
        LinkTimeout if it does not come within timeout seconds."""
        deadline = time.monotonic() + timeout
        seen = []
        while True:
            left = deadline - time.monotonic()
            ev = self.next_event(max(0.0, left)) if left > 0 else None
            if ev is None:
                raise LinkTimeout(f"awaited event did not arrive within {timeout:g} s on {self.port_name}"
                                  f" (saw {len(seen)} events, last: {seen[-1] if seen else 'none'})")
            seen.append(ev)
            if predicate(ev):
                return ev, seen

    def wait_plan_end(self, plan_id: int, timeout: float, *,
                      total_steps: int | None = None) -> tuple[LinkEvent, list[LinkEvent]]:
        """Wait for PLAN_DONE or STOPPED of plan_id; returns (that event, all events consumed).

        Events are never resent, so when none has come for end_overdue_s() the firmware's Status
        decides (recover_end): a plan that is no longer running ended and its end event was
        lost; the returned event then has reason END_LOST (see recover_end for its kind).
        LinkTimeout if the plan still runs after timeout seconds."""
        deadline = time.monotonic() + timeout
        seen = []
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise LinkTimeout(f"plan {plan_id} did not end within {timeout:g} s on {self.port_name}"
                                  f" (saw {len(seen)} events, last: {seen[-1] if seen else 'none'})")
            ev = self.next_event(min(left, self.end_overdue_s()))
            if ev is None:
                ev = self.recover_end(plan_id, total_steps)
                if ev is None:
                    continue
            seen.append(ev)
            if ev.plan_id == plan_id and ev.kind in TERMINAL_EVENTS:
                return ev, seen

    def end_overdue_s(self) -> float:
        """Wall seconds without any event after which a running plan's end is overdue."""
        return 2 * self._wall_transition_s() + END_OVERDUE_SLACK_S

    def recover_end(self, plan_id: int, total_steps: int | None = None) -> LinkEvent | None:
        """Ask Status whether plan_id ended although its PLAN_DONE / STOPPED never arrived.

        None: the plan still runs, waits behind the running one (a higher plan_id), or its end
        event is queued after all. Otherwise a stand-in end event with reason END_LOST: kind
        PLAN_DONE if Status shows all total_steps gait steps done (the firmware's step_index
        counts finished steps), else STOPPED, since without the plan's length a completed plan
        and a stopped one look the same in Status."""
        st = self.status()
        with self._cond:
            # Still running, or newer than the running plan: queued behind it (after_cycle/step).
            if st.run != pb.RUN_IDLE and plan_id >= st.plan_id:
                return None
            if any(e.plan_id == plan_id and e.kind in TERMINAL_EVENTS for e in self._events):
                return None   # it came after all, while we asked
            if self._active_plan == plan_id:
                self._active_plan = None
            self._last_ended = plan_id
            self.lost_end_events += 1
        done = (st.plan_id == plan_id and st.run == pb.RUN_IDLE and total_steps is not None
                and st.step_index >= total_steps)
        ev = LinkEvent(kind="PLAN_DONE" if done else "STOPPED", time_ms=st.time_ms, plan_id=plan_id,
                       step_index=st.step_index if st.plan_id == plan_id else 0, cycle_index=0,
                       state=st.state, reason=END_LOST, host_time=time.monotonic())
        log.warning("plan %d ended but its end event was lost (firmware: %s, plan %d); concluded %s",
                    plan_id, "idle" if st.run == pb.RUN_IDLE else "running", st.plan_id, ev.kind)
        return ev

    def plan_wall_time(self, steps) -> float:
        """Wall seconds the steps take at the firmware's clock (needs the library's state counts
        from Info); for timeouts."""
        lengths = {g.name: len(g.states) for g in self.info.gaits}
        ms = sum(lengths.get(s.gait, 0) * s.cycles for s in _steps_pb(steps)) * self.info.transition_ms
        return ms / (self.info.clock_speed or 1) / 1000.0

