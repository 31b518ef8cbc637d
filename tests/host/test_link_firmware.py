"""RobotLink against the real native firmware over a pty (pyserial on the host side).

Every test starts a fresh firmware at --speed 20 (conftest.py): a 450 ms transition takes
22.5 ms of wall time. Expected event sequences come from the firmware's documented semantics
(firmware/core/executor.h, docs/protocol.md).

TERRESORO_TARGET=avr runs them on the emulated uno instead (its Info.clock_speed is 1): timing
bounds come from the handshake's Info (clock_speed, transition_ms), never from TEST_SPEED, and the
tests that run the native program itself are skipped by name (`make test-avr`).
"""
import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
import tty

import pytest

from terresoro import gaitlib
from terresoro.link import (CommandRejected, FirmwareReset, LibraryMismatch, LinkTimeout, PortLost,
                            RobotLink, run_plan)
from cobs import cobs

from terresoro.link.frame import FrameSplitter, crc16, encode_frame
from terresoro.link.messages import decode_envelope, encode_command, pb

from link_events import expected_events, shape

from conftest import TARGET, TEST_SPEED

LIB = gaitlib.load_library()
STATES = {g.name: g.states for g in LIB.gaits}
NATIVE_ONLY = pytest.mark.skipif(TARGET == "avr", reason="runs the native program itself (--stdio)"
                                 " behind a pty or relay; the emulated uno has no such mode")


def wall_transition(link):
    """Wall seconds of one transition at the firmware's clock (Info.clock_speed)."""
    return link.info.transition_ms / (link.info.clock_speed or 1) / 1000.0


def watchdog_ms_for(link, wall_s):
    """A watchdog setting (firmware ms) that lasts wall_s seconds of wall time."""
    return max(1, round(wall_s * (link.info.clock_speed or 1) * 1000))


@pytest.fixture
def link(firmware_port):
    with RobotLink.open(firmware_port, timeout=1.0) as lk:
        yield lk


def test_handshake_reports_firmware_and_library(link):
    info = link.info
    assert info.library_hash == LIB.hash
    assert [g.name for g in info.gaits] == LIB.names()
    assert [tuple(g.states) for g in info.gaits] == [g.states for g in LIB.gaits]
    assert info.transition_ms == LIB.transition_ms
    assert info.clock_speed == (TEST_SPEED if TARGET == "native" else 1)   # the uno: real time
    assert info.firmware_version and info.max_steps >= 1 and info.max_states >= 1


def test_handshake_refuses_another_library(firmware_port, tmp_path):
    doc = json.loads(gaitlib.DEFAULT_LIBRARY.read_text())
    doc["gaits"][1]["states"] = doc["gaits"][1]["states"][::-1]
    other = tmp_path / "other-library.json"
    other.write_text(json.dumps(doc))
    other_hash = gaitlib.load_library(other).hash
    with pytest.raises(LibraryMismatch) as err:
        RobotLink.open(firmware_port, library=other)
    msg = str(err.value)
    assert str(other) in msg and f"0x{other_hash:08x}" in msg and f"0x{LIB.hash:08x}" in msg


def test_plan_runs_with_events_in_order_and_plausible_timing(link):
    steps = [("T1", 2), ("R", 1)]
    t_send = time.monotonic()
    heard = []
    link.add_listener(heard.append)        # the callback sees what the iterator sees
    plan_id = link.send_plan(steps)
    end, events = link.wait_plan_end(plan_id, timeout=10)
    assert end.kind == "PLAN_DONE"
    assert shape(events[:-1]) == expected_events(steps, plan_id)
    assert heard == events
    # Firmware clock: each state starts exactly one transition after the previous one.
    entered = [e for e in events if e.kind == "STATE_ENTERED"]
    gaps = {b.time_ms - a.time_ms for a, b in zip(entered, entered[1:])}
    assert gaps == {LIB.transition_ms}
    assert end.time_ms - entered[0].time_ms == len(entered) * LIB.transition_ms
    # Host clock: the run takes the sped-up wall time, give or take the machine's load.
    wall = end.host_time - t_send
    expect = len(entered) * wall_transition(link)
    assert 0.9 * expect <= wall <= 2.0 * expect + 0.3, (wall, expect)
    assert all(a.host_time <= b.host_time for a, b in zip(events, events[1:]))
    status = link.status()
    assert status.run == pb.RUN_IDLE and status.queued == 0


def test_replace_after_cycle_finishes_the_running_cycle(link):
    first = link.send_plan([("T1", 20)])
    _, before = link.wait_for(lambda e: e.kind == "STATE_ENTERED" and e.cycle_index == 1, timeout=5)
    second = link.send_plan([("R", 1)], mode="after_cycle")
    end, after = link.wait_plan_end(second, timeout=10)
    events = before + after
    assert end.kind == "PLAN_DONE"
    old = [e for e in events if e.plan_id == first]
    new = [e for e in events if e.plan_id == second]
    # The old plan ends at the first cycle boundary: its remaining T1 states, CYCLE_DONE,
    # STEP_DONE, and nothing after the new plan starts.
    assert events.index(new[0]) > events.index(old[-1])
    assert old[-2].kind == "CYCLE_DONE" and old[-1].kind == "STEP_DONE"
    t1 = STATES["T1"]
    old_states = [e.state for e in old if e.kind == "STATE_ENTERED"]
    assert len(old_states) % len(t1) == 0 and old_states == [t1[i % len(t1)] for i in range(len(old_states))]
    assert shape(new[:-1]) == expected_events([("R", 1)], second)
    assert not any(e.kind == "STOPPED" for e in events)


def test_append_continues_the_same_plan(link):
    plan_id = link.send_plan([("T1", 1)])
    assert link.send_plan([("R", 2)], mode="append") == plan_id
    end, events = link.wait_plan_end(plan_id, timeout=10)
    assert end.kind == "PLAN_DONE"
    assert shape(events[:-1]) == expected_events([("T1", 1), ("R", 2)], plan_id)


def test_stop_releases_all_limbs(link, native_firmware):
    plan_id = link.send_plan([("R", 50)])
    link.wait_for(lambda e: e.kind == "STATE_ENTERED" and e.cycle_index == 1, timeout=5)
    link.stop()
    end, _ = link.wait_plan_end(plan_id, timeout=2)
    assert (end.kind, end.reason) == ("STOPPED", "HOST")
    time.sleep(0.1)  # the unspool pulse (50 firmware ms) ends
    status = link.status()
    assert status.run == pb.RUN_IDLE and status.queued == 0
    assert last_limb_drives(native_firmware) == ["C"] * 4


def last_limb_drives(fw):
    last = {}
    for t, kind, arg in fw.read_trace():
        if kind == "L":
            last[arg[0]] = arg[1]
    return [last.get(i, "C") for i in range(4)]


def test_unknown_gait_is_nacked_with_its_step_index(link):
    with pytest.raises(CommandRejected) as err:
        link.send_plan([("T1", 1), ("NOPE", 2)])
    assert (err.value.error, err.value.detail) == ("UNKNOWN_GAIT", 1)
    assert link.status().run == pb.RUN_IDLE


def test_oversized_plan_is_nacked(link):
    cap = link.info.max_steps
    with pytest.raises(CommandRejected) as err:
        link.send_plan([("T1", 1)] * (cap + 1))
    assert err.value.error in ("PLAN_TOO_LONG", "UNDECODABLE", "FRAME_TOO_LONG")
    if err.value.error == "PLAN_TOO_LONG":
        assert err.value.detail == cap
    assert link.status().run == pb.RUN_IDLE


def test_corrupted_and_truncated_frames_change_nothing(link):
    plan_id = link.send_plan([("R", 40)])
    link.wait_for(lambda e: e.kind == "CYCLE_DONE", timeout=5)
    before = link.status()
    msg = encode_command(link.reserve_seq(), "stop")
    wrong_crc = (crc16(msg) ^ 0x0100).to_bytes(2, "little")
    link.write_raw(cobs.encode(msg + wrong_crc) + b"\x00")   # a Stop with a damaged CRC
    whole = encode_frame(encode_command(link.reserve_seq(), "stop"))
    link.write_raw(whole[:len(whole) // 2] + b"\x00")  # truncated, then a delimiter
    time.sleep(0.05)
    after = link.status()
    assert after.run == pb.RUN_GAITS and after.plan_id == plan_id == before.plan_id
    assert after.frames_bad_crc + after.frames_undecodable == before.frames_bad_crc + before.frames_undecodable + 2
    nacks = [e.nack.error for e in link.stray if e.WhichOneof("body") == "nack" and e.seq == 0]
    assert len(nacks) == 2 and set(nacks) <= {pb.ERROR_BAD_CRC, pb.ERROR_UNDECODABLE}
    assert not any(e.kind == "STOPPED" for e in drain(link))
    link.stop()


def drain(link):
    out = []
    while (e := link.next_event(timeout=0)) is not None:
        out.append(e)
    return out


def test_a_resent_command_runs_once(link):
    """Same seq twice (what a resend after a lost Ack looks like): two Acks, one effect."""
    plan_id = link.send_plan([("R", 30)])
    seq = link.reserve_seq()
    frame = encode_frame(encode_command(seq, "plan", pb.Plan(plan_id=plan_id, mode=pb.APPEND,
                                                             steps=[pb.Step(gait="T1", cycles=1)])))
    link.write_raw(frame)
    link.write_raw(frame)
    time.sleep(0.05)
    acks = [e for e in link.stray if e.seq == seq]
    assert [e.WhichOneof("body") for e in acks] == ["ack", "ack"]
    assert link.status().queued == 2   # the R step and ONE appended T1 step
    link.stop()


def test_watchdog_is_fed_while_a_plan_runs(link):
    # The keeper feeds on wall time (what it is for), so the watchdog is set in wall time, with
    # room for a loaded machine's scheduling: 0.5 s (10 s of firmware time at --speed 20).
    link.configure(watchdog_ms=watchdog_ms_for(link, 0.5))
    # T1 for about 3 s of wall time (six watchdog periods); at least 2 cycles in real time.
    cycles = max(2, round(3.0 / (len(STATES["T1"]) * wall_transition(link))))
    steps = [("T1", cycles)]
    plan_id = link.send_plan(steps)
    end, _ = link.wait_plan_end(plan_id, timeout=5 + 2 * link.plan_wall_time(steps))
    assert end.kind == "PLAN_DONE", end


HOST_SCRIPT = textwrap.dedent("""
    import sys, time
    from terresoro.link import RobotLink
    link = RobotLink.open(sys.argv[1])
    link.configure(watchdog_ms=max(1, round(float(sys.argv[2]) * (link.info.clock_speed or 1) * 1000)))
    link.send_plan([("R", 200)])
    link.wait_for(lambda e: e.kind == "CYCLE_DONE", timeout=5)
    print("running", flush=True)
    time.sleep(60)
""")


def test_host_killed_mid_plan_watchdog_stops_the_limbs(native_firmware, tmp_path):
    script = tmp_path / "host.py"
    script.write_text(HOST_SCRIPT)
    # The watchdog in wall seconds (the host's keeper feeds on wall time), with room for a loaded
    # machine: 0.5 s = 10 s of firmware time at --speed 20.
    wd_wall = 0.5
    host = subprocess.Popen([sys.executable, str(script), native_firmware.port, str(wd_wall)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert host.stdout.readline().strip() == "running", host.stderr.read()
        time.sleep(3 * wd_wall)              # three watchdog periods: the host keeps it fed
        assert host.poll() is None
        host.send_signal(signal.SIGKILL)
        host.wait(timeout=5)
        t_kill = time.monotonic()
        time.sleep(4 * wd_wall + 0.1)        # the watchdog fires, then the unspool pulse (50 fw ms)
    finally:
        if host.poll() is None:
            host.kill()
    with RobotLink.open(native_firmware.port, timeout=1.0) as lk:
        status = lk.status()
    # R x 200 is 1000 transitions, 22 s of wall time at --speed 20, 450 s in real time: only the
    # watchdog can have ended it (about 4 s after the start).
    assert status.run == pb.RUN_IDLE, "the plan of 200 cycles still runs after the host died"
    assert time.monotonic() - t_kill < 5
    assert last_limb_drives(native_firmware) == ["C"] * 4


def _running(pid: int) -> bool:
    """Whether process ``pid`` runs (an exited one not yet reaped is a zombie: not running)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


STARTER = """
import subprocess, sys, time
fw = subprocess.Popen([sys.argv[1], "--pty"], stdout=subprocess.PIPE, text=True)
print(fw.pid, fw.stdout.readline().strip(), flush=True)
time.sleep(60)
"""


@NATIVE_ONLY
def test_the_pty_firmware_ends_when_the_process_that_started_it_is_killed(firmware_binary):
    # A host killed outright (SIGKILL, as a test's timeout kills) signals nothing on, and the pty
    # firmware it had started served on for hours: found after a twin test timed out.
    starter = subprocess.Popen([sys.executable, "-c", STARTER, str(firmware_binary)],
                               stdout=subprocess.PIPE, text=True)
    pid = None
    try:
        pid, word, port = starter.stdout.readline().split()       # "PID PTY /dev/pts/N"
        pid = int(pid)
        assert word == "PTY" and port.startswith("/dev/"), port
        time.sleep(0.3)
        assert _running(pid), "the firmware ended while its starter lived"
        starter.kill()
        starter.wait(timeout=5)
        deadline = time.monotonic() + 3.0        # it looks every 100 passes of about 1 ms
        while _running(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _running(pid), "the firmware still runs 3 s after its starter was killed"
    finally:
        if starter.poll() is None:
            starter.kill()
        if isinstance(pid, int) and _running(pid):
            os.kill(pid, signal.SIGKILL)


def test_firmware_killed_mid_plan_raises_port_lost(link, native_firmware):
    plan_id = link.send_plan([("R", 100)])
    link.wait_for(lambda e: e.kind == "CYCLE_DONE", timeout=5)
    native_firmware.kill()
    t0 = time.monotonic()
    with pytest.raises(PortLost):
        link.wait_plan_end(plan_id, timeout=10)
    assert time.monotonic() - t0 < 1.0
    with pytest.raises(PortLost):
        link.ping()


@pytest.mark.skipif(TARGET == "avr", reason="2 x Info.max_states + 37 states are 293 transitions on"
                    " the uno, over 2 minutes paced to real time; the native program runs them at --speed 100")
def test_long_state_sequence_is_streamed_in_chunks(start_firmware):
    fw = start_firmware(speed=100)
    with RobotLink.open(fw.port) as link:
        n = link.info.max_states * 2 + 37
        seq = bytes((i * 7 + i // 16) % 16 for i in range(n))
        plan_id = link.send_states(seq)
        end, events = link.wait_plan_end(plan_id, timeout=20)
        assert end.kind == "PLAN_DONE", end
        entered = [e for e in events if e.kind == "STATE_ENTERED" and e.plan_id == plan_id]
        assert bytes(e.state for e in entered) == seq
        assert [e.cycle_index for e in entered] == list(range(n))
        gaps = {b.time_ms - a.time_ms for a, b in zip(entered, entered[1:])}
        assert gaps == {link.info.transition_ms}   # never ran dry between chunks


@NATIVE_ONLY
def test_firmware_restart_mid_plan_raises_firmware_reset(firmware_binary):
    """A board that reboots keeps its serial port: here a pty pair whose master side we hand to
    one native program (--stdio), then, after killing it, to a fresh one that sends BOOT."""
    master, slave = os.openpty()
    tty.setraw(master)

    def boot():
        return subprocess.Popen([str(firmware_binary), "--stdio", "--speed", str(TEST_SPEED)],
                                stdin=master, stdout=master, stderr=subprocess.DEVNULL)

    first = boot()
    second = None
    try:
        with RobotLink.open(os.ttyname(slave)) as link:
            plan_id = link.send_plan([("R", 100)])
            link.wait_for(lambda e: e.kind == "CYCLE_DONE", timeout=5)
            first.kill()
            first.wait(timeout=5)
            second = boot()
            with pytest.raises(FirmwareReset, match=f"plan {plan_id}"):
                link.wait_plan_end(plan_id, timeout=5)
            assert not link.plan_running
            assert link.handshake().library_hash == LIB.hash   # the new firmware answers
    finally:
        for p in (first, second):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(timeout=5)
        os.close(master)
        os.close(slave)


class LossyLine:
    """The native firmware (--stdio) behind a pty, with a relay in between that can lose the
    next Ack, or damage events of chosen kinds, on their way to the host: a bad cable, not a
    fake firmware."""

    def __init__(self, binary):
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        self.proc = subprocess.Popen([str(binary), "--stdio", "--speed", str(TEST_SPEED)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, bufsize=0)
        self.drop_next_ack = False
        self.dropped = []
        self.damage_events = set()   # event kinds ('PLAN_DONE', ...) whose frames arrive damaged
        self.damaged = []
        self.seen_by_firmware = []
        threading.Thread(target=self._up, daemon=True).start()
        threading.Thread(target=self._down, daemon=True).start()

    @property
    def port(self):
        return os.ttyname(self.slave)

    def _up(self):        # host -> firmware, passed through, frames recorded
        splitter = FrameSplitter()
        try:
            while data := os.read(self.master, 4096):
                self.seen_by_firmware += [decode_envelope(m) for m in splitter.feed(data) if isinstance(m, bytes)]
                self.proc.stdin.write(data)
        except OSError:
            pass

    def _down(self):      # firmware -> host, frame by frame, maybe losing one Ack
        splitter = FrameSplitter()
        while data := os.read(self.proc.stdout.fileno(), 4096):
            for msg in splitter.feed(data):
                env = decode_envelope(msg)
                if self.drop_next_ack and env.WhichOneof("body") == "ack":
                    self.drop_next_ack = False
                    self.dropped.append(env.seq)
                    continue
                frame = encode_frame(msg)
                if (env.WhichOneof("body") == "event"
                        and pb.EventKind.Name(env.event.kind).removeprefix("EVENT_") in self.damage_events):
                    self.damaged.append(env.event)
                    i = len(frame) // 2           # one bit flipped mid-frame: the CRC fails
                    frame = frame[:i] + bytes([frame[i] ^ 0x01 or 0x02]) + frame[i + 1:]
                os.write(self.master, frame)

    def close(self):
        self.proc.kill()
        self.proc.wait(timeout=5)
        os.close(self.master)
        os.close(self.slave)


@NATIVE_ONLY
def test_a_lost_ack_is_resent_with_the_same_seq_and_runs_once(firmware_binary):
    line = LossyLine(firmware_binary)
    try:
        with RobotLink.open(line.port, timeout=1.0) as link:
            plan_id = link.send_plan([("T1", 1)])
            line.drop_next_ack = True
            link.send_plan([("R", 1)], mode="append")
            end, events = link.wait_plan_end(plan_id, timeout=10)
        assert len(line.dropped) == 1
        # Resent at least once (a loaded machine may hold the resent Ack past the 1 s reply
        # timeout, and the link resends again): every copy is the same frame, and R runs once.
        sent = [e for e in line.seen_by_firmware if e.seq == line.dropped[0]]
        assert len(sent) >= 2 and all(e == sent[0] for e in sent) and sent[0].WhichOneof("body") == "plan"
        assert end.kind == "PLAN_DONE"
        assert shape(events[:-1]) == expected_events([("T1", 1), ("R", 1)], plan_id)  # R once
    finally:
        line.close()


def test_a_silent_port_times_out_and_a_missing_one_is_named():
    master, slave = os.openpty()          # a line with nothing on the other end
    try:
        t0 = time.monotonic()
        with pytest.raises(LinkTimeout, match="no reply to hello"):
            RobotLink.open(os.ttyname(slave), timeout=0.1, retries=1, boot_wait=0)
        assert time.monotonic() - t0 < 1.0
    finally:
        os.close(master)
        os.close(slave)
    with pytest.raises(PortLost, match="/dev/nonexistent-tty"):
        RobotLink.open("/dev/nonexistent-tty")


# ---- findings of the robustness review (docs/robustness.md, "host link") -------------------

# A watchdog of a few tens of ms of wall time is the point here, and a loaded machine's
# scheduler can hold the keeper back that long: make test-realtime, not make test.
@pytest.mark.realtime
def test_a_watchdog_shorter_than_50_ms_wall_is_fed_from_the_first_transition(link):
    """The keeper used to look every 50 ms of wall time while idle: a watchdog of 20 ms wall
    fired before its first Ping. Now it pings on the watchdog's period from the plan's Ack."""
    # 20 ms of wall time (400 ms at --speed 20); 40 ms on the emulated uno, whose UART and
    # simavr's pty add milliseconds to every Ping's way (docs/avr-emulation.md).
    link.configure(watchdog_ms=watchdog_ms_for(link, 0.020 if TARGET == "native" else 0.040))
    for _ in range(4):          # each plan starts after an idle gap, at a new keeper phase
        plan_id = link.send_plan([("T1", 3)])
        end, _ = link.wait_plan_end(plan_id, timeout=5 + link.plan_wall_time([("T1", 3)]) * 3)
        assert (end.kind, end.reason) == ("PLAN_DONE", "NONE"), end
        time.sleep(0.03)


def test_raw_bytes_do_not_count_as_feeding_the_watchdog(link):
    before = link._last_tx
    link.write_raw(b"\x00")
    assert link._last_tx == before, "write_raw counted as a command"


@pytest.mark.realtime      # a watchdog of 40 ms wall, as the test above it: make test-realtime
def test_the_keeper_pings_through_a_stream_of_raw_bytes(link):
    # Lone delimiters every 2 ms (frames the firmware discards) while a plan runs with a
    # watchdog of 40 ms wall: the keeper must still ping, or the watchdog stops the plan.
    link.configure(watchdog_ms=watchdog_ms_for(link, 0.040))
    steps = [("T1", 6)]
    plan_id = link.send_plan(steps)
    done = threading.Event()

    def noise():
        while not done.is_set():
            link.write_raw(b"\x00")
            time.sleep(0.002)

    t = threading.Thread(target=noise, daemon=True)
    t.start()
    try:
        end, _ = link.wait_plan_end(plan_id, timeout=5 + link.plan_wall_time(steps) * 3)
    finally:
        done.set()
        t.join()
    assert (end.kind, end.reason) == ("PLAN_DONE", "NONE"), end


@NATIVE_ONLY
@pytest.mark.parametrize("how", ["wait_plan_end", "run_plan"])
def test_a_damaged_plan_done_is_recovered_from_status(firmware_binary, how):
    line = LossyLine(firmware_binary)
    line.damage_events = {"PLAN_DONE"}
    steps = [("T1", 1), ("R", 1)]
    try:
        with RobotLink.open(line.port, timeout=0.5) as link:
            t0 = time.monotonic()
            if how == "run_plan":
                run = run_plan(link, steps)
                end, events = run.end, run.events
                assert run.done and run.end_lost
            else:
                plan_id = link.send_plan(steps)
                end, events = link.wait_plan_end(plan_id, timeout=10, total_steps=len(steps))
            waited = time.monotonic() - t0
            assert (end.kind, end.reason) == ("PLAN_DONE", "END_LOST")
            assert len(line.damaged) == 1 and link.rx_bad_frames == 1 and link.lost_end_events == 1
            assert not link.plan_running
            # Found within the plan's time plus the overdue bound, not after a long timeout.
            assert waited < link.plan_wall_time(steps) + link.end_overdue_s() + 1.0, waited
            assert shape(events[:-1]) == expected_events(steps, end.plan_id)
    finally:
        line.close()


@NATIVE_ONLY
def test_a_damaged_stopped_is_recovered_from_status(firmware_binary):
    line = LossyLine(firmware_binary)
    line.damage_events = {"STOPPED"}
    try:
        with RobotLink.open(line.port, timeout=0.5) as link:
            plan_id = link.send_plan([("R", 50)])
            link.wait_for(lambda e: e.kind == "CYCLE_DONE", timeout=5)
            link.stop()                   # the firmware's STOPPED is damaged on the way
            end, _ = link.wait_plan_end(plan_id, timeout=5, total_steps=1)
            assert (end.kind, end.reason) == ("STOPPED", "END_LOST")
            assert len(line.damaged) == 1 and link.lost_end_events == 1
    finally:
        line.close()


def test_recover_end_keeps_waiting_for_a_running_or_a_queued_plan(link):
    running = link.send_plan([("R", 50)])
    queued = link.send_plan([("T1", 1)], mode="after_step")   # waits for R's step to end
    assert link.recover_end(running, total_steps=1) is None
    assert link.recover_end(queued, total_steps=1) is None
    assert link.lost_end_events == 0 and link.plan_running
    link.stop()
