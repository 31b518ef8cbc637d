"""Faults on the serial link, against the real native firmware program on a pty.

- random bytes on the line for a minute of firmware time while a plan runs (the firmware clock
  at --speed 30, so the minute takes 2 s of wall time): the plan completes, or is stopped with a
  reason; its events come in order at exact k * 450 ms times; the Status frame counters account
  for every frame that reached the firmware; the firmware then runs the next plan normally;
- the host vanishes mid-plan: the watchdog stops the robot within its setting (measured on the
  firmware's own clock: from the last frame the host sent to the STOPPED event and the release
  of the limbs in the trace);
- the firmware resets mid-plan (the same serial port, a fresh firmware behind it): the host
  notices (FirmwareReset), reconnects (handshake), and replans what was left, which completes.
  The closed loop has no reconnect path of its own (see docs/robustness.md): this is the link.
"""
import os
import random
import subprocess
import threading
import time
import tty

import pytest

from terresoro import gaitlib
from terresoro.link import FirmwareReset, NativeFirmware, RobotLink
from terresoro.link.frame import encode_frame
from terresoro.link.messages import encode_command, pb
from terresoro.link.runner import run_plan

from link_events import expected_events, shape

LIB = gaitlib.load_library()
STATES = {g.name: g.states for g in LIB.gaits}
T_MS = LIB.transition_ms


def frames_in(stream: bytes) -> int:
    """Non-empty 0x00-terminated frames in a byte stream (what the firmware counts)."""
    return sum(1 for piece in stream.split(b"\x00")[:-1] if piece)


def counted(status) -> int:
    return (status.frames_ok + status.frames_bad_crc + status.frames_undecodable
            + status.frames_too_long)


class NoisyLine:
    """The native firmware (--stdio) behind a pty, with a relay in between that puts hostile
    bytes on the line, seeded: random bursts (zeros among them), corrupted and truncated copies
    of real frames, and now and then a run without 0x00 longer than the firmware's receive
    buffer. Towards the firmware the noise lands anywhere, glued to the host's frames too (a
    damaged command is Nacked or unanswered, and the host resends it). Towards the host it lands
    only between the firmware's frames: the protocol does not resend events, so a damaged event
    is lost for good (docs/robustness.md), and that is not what this test is about.
    Every byte the firmware receives is recorded, in order."""

    def __init__(self, binary, speed, trace, seed):
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        self.proc = subprocess.Popen([str(binary), "--stdio", "--speed", str(speed), "--trace", str(trace)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, bufsize=0)
        self.rng = random.Random(seed)
        self.to_firmware = bytearray()
        self.bursts = 0
        self.noisy = threading.Event()
        self._up_lock, self._down_lock = threading.Lock(), threading.Lock()
        self._good = [encode_frame(encode_command(99, "ping")),
                      encode_frame(encode_command(98, "plan", pb.Plan(plan_id=5, steps=[pb.Step(gait="R", cycles=1)])))]
        self._closing = threading.Event()
        for fn in (self._up, self._down, self._noise):
            threading.Thread(target=fn, daemon=True).start()

    @property
    def port(self):
        return os.ttyname(self.slave)

    def _to_firmware(self, data):
        with self._up_lock:
            self.to_firmware += data
            self.proc.stdin.write(data)

    def _up(self):
        try:
            while data := os.read(self.master, 4096):
                self._to_firmware(data)
        except (OSError, ValueError):
            pass

    def _down(self):
        pending = b""
        try:
            while data := os.read(self.proc.stdout.fileno(), 4096):
                pending += data
                cut = pending.rfind(b"\x00") + 1
                if cut:
                    with self._down_lock:
                        os.write(self.master, pending[:cut])
                    pending = pending[cut:]
        except OSError:
            pass

    def burst(self) -> bytes:
        r, kind = self.rng, self.rng.random()
        if kind < 0.6:
            n = r.randint(1, 64)
            return bytes(0 if r.random() < 1 / 16 else r.randint(1, 255) for _ in range(n))
        if kind < 0.85:
            f = bytearray(r.choice(self._good))
            i = r.randrange(len(f) - 1)
            f[i] ^= 1 << r.randrange(8)
            return bytes(f)
        if kind < 0.98:
            f = r.choice(self._good)
            return f[: r.randrange(1, len(f) - 1)]
        return bytes(r.randint(1, 255) for _ in range(1500))

    def _noise(self):
        while not self._closing.wait(0.002):
            if not self.noisy.is_set():
                continue
            try:
                self._to_firmware(self.burst())
                if self.rng.random() < 0.3:
                    with self._down_lock:
                        os.write(self.master, self.burst().replace(b"\x00", b"") + b"\x00")
            except (OSError, ValueError):
                return
            self.bursts += 1

    def quiet(self):
        self.noisy.clear()
        time.sleep(0.01)
        self._to_firmware(b"\x00")   # end whatever half frame the noise left

    def close(self):
        self._closing.set()
        self.proc.kill()
        self.proc.wait(timeout=5)
        os.close(self.master)
        os.close(self.slave)


def test_a_minute_of_random_bytes_while_a_plan_runs(firmware_binary, tmp_path):
    trace = tmp_path / "trace.txt"
    line = NoisyLine(firmware_binary, speed=30, trace=trace, seed=8)
    steps = [("R", 20), ("T1", 10), ("T2", 10)]   # 100 + 30 + 30 transitions = 72 s of firmware time
    try:
        with RobotLink.open(line.port, timeout=0.3, retries=8) as link:
            link.configure(watchdog_ms=3000)
            line.noisy.set()
            t0 = time.monotonic()
            run = run_plan(link, steps)
            wall = time.monotonic() - t0
            print("noise run:", run.end, f"{wall:.2f} s wall,", line.bursts, "bursts")
            line.quiet()
            time.sleep(0.1)               # the firmware's Nacks to the last noise drain
            after = link.status()
            # noise really went in (a count, not a rate: a loaded machine runs the relay less often)
            assert line.bursts >= 50, (line.bursts, wall)

            # The plan completed, or stopped with a reason (a noise frame can be a valid Stop
            # with a chance of 1 in 65536; a starved watchdog would be WATCHDOG).
            assert run.end.kind in ("PLAN_DONE", "STOPPED"), run.end
            if run.end.kind == "STOPPED":
                assert run.end.reason in ("HOST", "WATCHDOG"), run.end
            want = expected_events(steps, run.plan_id) + [("PLAN_DONE", run.plan_id, len(steps), 0, None)]
            got = shape(run.events)
            if run.end.kind == "PLAN_DONE":
                assert got == want
            else:
                assert got[:-1] == want[:len(got) - 1]
            entered = [e.time_ms for e in run.events if e.kind == "STATE_ENTERED"]
            assert [t - entered[0] for t in entered] == [k * T_MS for k in range(len(entered))]

            # No frame lost to the count, none counted twice: every frame the firmware received
            # since it booted is in exactly one counter, the final GetStatus included.
            assert counted(after) == frames_in(bytes(line.to_firmware))
            assert after.frames_bad_crc + after.frames_undecodable > 20, (run.end, after)
            assert after.run == pb.RUN_IDLE and after.queued == 0
            assert link.rx_bad_frames > 0     # the host saw (and skipped) the noise too

            # And it goes on working normally.
            again = run_plan(link, [("T3", 2)])
            assert again.done and shape(again.events) == expected_events([("T3", 2)], again.plan_id) + [
                ("PLAN_DONE", again.plan_id, 1, 0, None)]
    finally:
        line.close()
    from terresoro.link.native import parse_trace
    starts = [t for t, kind, _ in parse_trace(trace.read_text()) if kind == "S"]
    assert starts[:len(entered)] == entered   # the limb trace agrees with the events


# On the lockstep clock (docs/simulator.md, "The clock") the firmware's time moves only when the
# test moves it, so the watchdog's moment is asserted to the millisecond, whatever the machine's
# load: docs/protocol.md, "Watchdog": STOPPED at t_last + watchdog_ms + 1.
@pytest.mark.parametrize("watchdog_ms", [2000, 5000])
def test_host_vanishes_mid_plan_watchdog_stops_at_its_moment(firmware_binary, tmp_path, watchdog_ms):
    fw = NativeFirmware(firmware_binary, trace=tmp_path / "trace.txt", lockstep=True)
    fw.start()
    try:
        with RobotLink.open(fw.port, first_seq=1) as link:
            link.configure(watchdog_ms=watchdog_ms)
            plan_id = link.send_plan([("R", 200)])          # 1000 transitions: 450 s of firmware time
            fw.clock.advance(1000)
            # The host goes silent: its watchdog keeper sees no watchdog to feed any more (a
            # host that hangs; test_link_firmware kills one outright). One last command fixes the
            # firmware time of the last frame the host sent; the link still listens.
            link.info.watchdog_ms = 0
            last = link.status()
            assert last.run == pb.RUN_GAITS
            fw.clock.advance(last.time_ms + watchdog_ms)          # the last moment it may run
            assert link.status().run == pb.RUN_GAITS            # (a Status feeds it again, so:)
            last = link.status()
            fw.clock.advance(last.time_ms + watchdog_ms + 200)
            stop, _ = link.wait_for(lambda e: e.kind == "STOPPED", timeout=5)
            assert stop.reason == "WATCHDOG" and stop.plan_id == plan_id
            assert stop.time_ms == last.time_ms + watchdog_ms + 1
            assert link.status().run == pb.RUN_IDLE
        # The limbs were released at that moment: no limb is driven forward from the stop on,
        # and each ends in coast after its 50 ms unspool pulse.
        ends = {}
        for t, kind, args in fw.read_trace():
            if kind == "L":
                assert not (t >= stop.time_ms and args[1] == "F"), (t, args)
                ends[args[0]] = (t, args[1])
        assert all(drive == "C" for _, drive in ends.values()), ends
        assert max(t for t, _ in ends.values()) <= stop.time_ms + 50
    finally:
        fw.stop()


def test_firmware_reset_mid_plan_host_reconnects_and_replans(firmware_binary):
    """A board that reboots keeps its serial port: a pty whose master side is handed to one
    native program (--stdio), then, after killing it, to a fresh one (which sends BOOT)."""
    speed = 30
    master, slave = os.openpty()
    tty.setraw(master)

    def boot():
        return subprocess.Popen([str(firmware_binary), "--stdio", "--speed", str(speed)],
                                stdin=master, stdout=master, stderr=subprocess.DEVNULL)

    steps = [("T1", 6), ("R", 10), ("T4", 4)]
    procs = [boot()]
    try:
        with RobotLink.open(os.ttyname(slave)) as link:
            plan_id = link.send_plan(steps)
            seen = []
            link.add_listener(seen.append)
            link.wait_for(lambda e: e.kind == "STEP_DONE", timeout=10)   # T1 done, into R
            link.wait_for(lambda e: e.kind == "CYCLE_DONE", timeout=10)
            procs[0].kill()
            procs[0].wait(timeout=5)
            procs.append(boot())
            # the host notices ...
            with pytest.raises(FirmwareReset, match=f"plan {plan_id}"):
                link.wait_plan_end(plan_id, timeout=5)
            assert not link.plan_running
            # ... reconnects ...
            info = link.handshake()
            assert info.library_hash == LIB.hash
            # ... and replans what the events say is left.
            done = [(e.step_index, e.cycle_index) for e in seen
                    if e.kind == "CYCLE_DONE" and e.plan_id == plan_id]
            rest = remaining(steps, done)
            assert 0 < sum(c for _, c in rest) < sum(c for _, c in steps) - 6   # T1 was done
            run = run_plan(link, rest)
            assert run.done, run.end
            # (the fresh firmware numbers plans from 1 again: the handshake reads its Status)
            assert any(e.kind == "BOOT" for e in seen)
            assert shape(run.events) == expected_events(rest, run.plan_id) + [
                ("PLAN_DONE", run.plan_id, len(rest), 0, None)]
            cycles = len(done) + sum(1 for e in run.events if e.kind == "CYCLE_DONE")
            assert cycles == sum(c for _, c in steps)
            assert link.status().run == pb.RUN_IDLE
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=5)
        os.close(master)
        os.close(slave)


def remaining(steps, done_cycles):
    """The steps still to run after the (step, cycle) pairs that completed, in order."""
    left = [c for _, c in steps]
    for step, _ in done_cycles:
        left[step] -= 1
    return [(g, n) for (g, _), n in zip(steps, left) if n > 0]
