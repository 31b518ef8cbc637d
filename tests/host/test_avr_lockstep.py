"""The emulated uno in lockstep (avr-emulator --lockstep-fd, docs/avr-emulation.md "Lockstep"):
the AVR's cycle clock moves only when the host says so, through RobotLink over pyserial as to a
board.

One plan, T1 x 2 + R x 2 (16 states, 7.2 s of AVR time), started at an odd time and driven by
ADVANCEs that share nothing with the 450 ms transition. The expected times come from the
schedule alone: state k starts at T_0 + k x transition_ms, T_0 the plan's start, which the
first STATE_ENTERED event reports and which lies between the clock before the Plan was sent and
the clock once its Ack was in.

Tolerances (why they are not zero on the trace; the events are exact):
- the events carry the firmware's millis(): STATE_ENTERED k is T_0 + k x 450 exactly, PLAN_DONE
  T_0 + n x 450 (the executor's deadlines are absolute);
- the trace is the pins on the cycle clock: millis() on a 16 MHz ATmega lags the cycle clock by
  up to 1.024 ms (timer-0 overflow steps), and the executor writes a cycle's CYCLE_DONE /
  STEP_DONE frames before the next state's pins (Serial.write waits once its 64-byte buffer is
  full): each pin change is 0..LATE_MAX_MS after T_0 + k x 450 on the cycle clock, the same
  bound tests/host/test_avr_emulator.py holds the paced emulation to;
- none of it depends on the wall: two runs give the same trace, events and UART byte cycles.
"""
from __future__ import annotations

import socket
import subprocess
import time

import pytest
import serial

from link_events import STATES, expected_events, shape
from terresoro import gaitlib
from terresoro.link import RobotLink
from terresoro.link.avr import AVR_HZ, LOCKSTEP_BOOT_MS, AvrEmulator
from terresoro.link.errors import LinkError
from terresoro.link.frame import FrameSplitter, encode_frame
from terresoro.link.lockstep import LockstepClock, LockstepError
from terresoro.link.messages import decode_envelope, encode_command
from terresoro.link.trace_timing import state_starts

LIB = gaitlib.load_library()
PLAN = [("T1", 2), ("R", 2)]
PLAN_START_MS = 777      # the board's time when the plan is sent: nothing special about it
STEP_MS = 137            # ADVANCE steps, unrelated to the 450 ms transition
LATE_MAX_MS = 3.0        # pin change after the firmware's own (millis) time of the state
RX_TIMEOUT_S = 30.0      # wall: the reader takes what the board wrote (a bound on a hang only)


def plan_states():
    return [s for gait, cycles in PLAN for _ in range(cycles) for s in STATES[gait]]


def run_plan(avr_files, d, step_ms):
    """PLAN on a fresh emulated uno in lockstep, advanced in steps of step_ms (None: one
    ADVANCE to the end); everything the tests look at."""
    emulator, elf = avr_files
    fw = AvrEmulator(elf, emulator=emulator, lockstep=True, trace=d / "trace.txt",
                     uart_log=d / "uart.txt")
    fw.start()
    try:
        with RobotLink.open(fw.port, first_seq=1, retries=0) as link:
            rx_base = link.rx_bytes - fw.now()[1]   # nothing in flight after the handshake

            def advance(t):
                reached, tx = fw.advance(t)
                link.wait_rx_bytes(rx_base + tx, RX_TIMEOUT_S)
                return reached

            t_sent = advance(PLAN_START_MS)
            plan_id = link.send_plan(PLAN)
            t_acked = fw.now()[0]
            end = t_acked + len(plan_states()) * LIB.transition_ms + 500
            t = t_acked
            while t < end:
                t = advance(end if step_ms is None else min(end, t + step_ms))
            events = []
            while (ev := link.next_event(timeout=0)) is not None:
                events.append(ev)
            reached, tx = fw.now()
    finally:
        fw.stop()
    return {"plan_id": plan_id, "t_sent": t_sent, "t_acked": t_acked, "events": events,
            "end": end, "reached": reached, "tx": tx, "trace_text": fw.trace.read_text(),
            "trace": fw.read_trace(), "uart": fw.read_uart_log(), "stderr": fw.stderr_tail}


@pytest.fixture(scope="module")
def runs(avr_files, tmp_path_factory):
    out = {}
    for name, step in (("a", STEP_MS), ("b", STEP_MS), ("one_step", None)):
        out[name] = run_plan(avr_files, tmp_path_factory.mktemp(f"lockstep_{name}"), step)
    return out


def test_the_plan_runs_with_its_events_and_ends_where_the_host_stopped_the_clock(runs):
    r = runs["a"]
    got = [e for e in r["events"] if e.plan_id == r["plan_id"]]
    assert shape(got[:-1]) == expected_events(PLAN, r["plan_id"])
    assert got[-1].kind == "PLAN_DONE"
    assert r["reached"] == r["end"]     # NOW after the last ADVANCE: the clock stood there


def test_state_times_from_the_events_are_the_schedule_exactly(runs):
    r = runs["a"]
    entered = [e.time_ms for e in r["events"] if e.kind == "STATE_ENTERED"]
    t0 = entered[0]
    # The plan started while its frame was handled: after it was sent, before its Ack was in.
    assert r["t_sent"] <= t0 <= r["t_acked"]
    n = len(plan_states())
    assert entered == [t0 + k * LIB.transition_ms for k in range(n)]
    done = [e.time_ms for e in r["events"] if e.kind == "PLAN_DONE"]
    assert done == [t0 + n * LIB.transition_ms]


def test_state_times_from_the_trace_are_the_schedule_to_the_millis_step(runs):
    r = runs["a"]
    t0 = next(e.time_ms for e in r["events"] if e.kind == "STATE_ENTERED")
    starts = state_starts(r["trace"])
    released = [0] if plan_states()[-1] != 0 else []   # PLAN_DONE releases every limb
    assert [s for _, s in starts] == plan_states() + released
    late = [t - (t0 + k * LIB.transition_ms) for k, (t, _) in enumerate(starts)]
    assert all(0 <= x <= LATE_MAX_MS for x in late), " ".join(f"{x:.4f}" for x in late)


def test_the_same_plan_twice_gives_the_same_trace_events_and_uart_cycles(runs):
    a, b = runs["a"], runs["b"]
    assert a["trace_text"] == b["trace_text"]
    assert [(e.kind, e.time_ms, e.state) for e in a["events"]] == \
        [(e.kind, e.time_ms, e.state) for e in b["events"]]
    assert a["uart"] == b["uart"]          # every byte read and written, on the same cycle
    assert (a["t_sent"], a["t_acked"], a["tx"]) == (b["t_sent"], b["t_acked"], b["tx"])


def test_one_big_advance_gives_what_small_steps_give(runs):
    """Not paced and not cut by the host's steps: one ADVANCE over the whole plan (7.7 s of AVR
    time) lands on the same cycles as 137 ms steps."""
    a, one = runs["a"], runs["one_step"]
    assert one["trace_text"] == a["trace_text"]
    assert one["uart"] == a["uart"]
    assert [(e.kind, e.time_ms) for e in one["events"]] == [(e.kind, e.time_ms) for e in a["events"]]


def test_the_runner_ran_exactly_the_cycles_the_host_asked_for(runs):
    """The AVR time is the host's, not the wall's: at exit the runner counted the cycles of the
    last time reached (plus < 1 ms to finish a limb update the stop fell into), whatever the
    wall time the run took."""
    r = runs["a"]
    line = next(ln for ln in r["stderr"].splitlines() if ln.startswith("avr-emulator:") and "cycles" in ln)
    cycles = int(line.split()[1])
    assert r["reached"] * AVR_HZ // 1000 <= cycles < (r["reached"] + 1) * AVR_HZ // 1000, line


@pytest.fixture
def lockstep_uno(avr_files, tmp_path):
    emulator, elf = avr_files
    fw = AvrEmulator(elf, emulator=emulator, lockstep=True, trace=tmp_path / "trace.txt",
                     uart_log=tmp_path / "uart.txt")
    fw.start()
    yield fw
    fw.stop()


def test_the_clock_stands_still_while_the_host_waits(lockstep_uno):
    fw = lockstep_uno
    assert fw.lockstep
    t0, tx0 = fw.now()
    assert t0 > LOCKSTEP_BOOT_MS          # booted, then start()'s Configure link's frames ran
    time.sleep(0.3)                       # wall time passes; the AVR's must not
    assert fw.now() == (t0, tx0)
    assert fw.advance(t0 + 5000) == (t0 + 5000, tx0)   # 5 s of AVR time, nothing sent
    assert fw.advance(10) == (t0 + 5000, tx0)          # never backwards


def test_a_32_step_plan_is_acked_while_the_clock_stands(lockstep_uno):
    """The firmware computes 12.4 ms on a full Plan before its Ack: the settling run waits for
    it (LOCKSTEP_IDLE_MS), so send_plan returns without an ADVANCE and without a resend."""
    fw = lockstep_uno
    with RobotLink.open(fw.port, first_seq=1, retries=0, timeout=RX_TIMEOUT_S) as link:
        t_before = fw.now()[0]
        link.send_plan([("T1", 1), ("R", 1)] * 16)
        t_after = fw.now()[0]
        # 24 ms of plan bytes on the wire, 12.4 ms to the Ack, the queuing pass, the events,
        # then LOCKSTEP_IDLE_MS (20 ms) of idle line
        assert 6 < t_after - t_before < 120
        assert link.plan_running


def time_after_replies(fw, writes, seqs):
    """Write `writes` (byte strings) to the board's pty, 50 ms of wall apart (so the runner
    sees them apart), read until the replies to `seqs` are in; the board's time then."""
    splitter, answered = FrameSplitter(), set()
    with serial.serial_for_url(fw.port, baudrate=115200, timeout=0.05) as port:
        for data in writes:
            port.write(data)
            port.flush()
            time.sleep(0.05)
        deadline = time.monotonic() + RX_TIMEOUT_S
        while answered != set(seqs) and time.monotonic() < deadline:
            for item in splitter.feed(port.read(256)):
                answered.add(decode_envelope(item).seq)
    assert answered == set(seqs)
    return fw.now()[0]   # answered after the settling run that wrote the last reply ended


def test_frames_settle_one_by_one_however_the_host_cut_its_writes(avr_files, tmp_path):
    """A frame split over two writes, or two frames in one write, cost the AVR the same time as
    whole frames one at a time: the settling run delivers frame by frame (0x00 delimiters), so
    the board's time depends on the bytes only."""
    emulator, elf = avr_files
    hello = encode_frame(encode_command(7, "hello"))
    status = encode_frame(encode_command(8, "get_status"))
    cuts = {"whole": [b"\x00", hello, status],
            "split": [b"\x00", hello[:5], hello[5:] + status],
            "joined": [b"\x00" + hello + status]}
    ends = {}
    for name, writes in cuts.items():
        fw = AvrEmulator(elf, emulator=emulator, lockstep=True, trace=tmp_path / f"{name}.txt")
        fw.start()
        try:
            ends[name] = time_after_replies(fw, writes, {7, 8})
        finally:
            fw.stop()
    assert ends["split"] == ends["whole"] == ends["joined"], ends
    assert ends["whole"] > LOCKSTEP_BOOT_MS   # the frames did take AVR time


def test_eof_on_the_control_channel_ends_the_runner(lockstep_uno):
    fw = lockstep_uno
    fw.clock.close()
    assert fw.proc.wait(timeout=10) == 0


def test_a_bad_control_line_ends_the_runner_and_names_the_line(lockstep_uno):
    fw = lockstep_uno
    fw.clock.sock.sendall(b"ADVANCE soon\n")
    with pytest.raises(LockstepError, match="lockstep clock"):   # closed, or a broken pipe
        fw.clock.now()
    fw.proc.wait(timeout=10)
    deadline = time.monotonic() + 5          # the drain thread copies the last of stderr
    while "bad control line" not in fw.stderr_tail and time.monotonic() < deadline:
        time.sleep(0.02)
    assert "bad control line 'ADVANCE soon'" in fw.stderr_tail


@pytest.mark.parametrize("args, message", [
    (["--lockstep-fd", "99"], "--lockstep-fd must name an open descriptor"),
    (["--lockstep-fd", "x"], "--lockstep-fd must name an open descriptor"),
    (["--lockstep-idle-ms", "0"], "--lockstep-idle-ms must be an integer 1..1000"),
])
def test_bad_lockstep_options_are_refused_by_name(avr_files, args, message):
    fw = AvrEmulator(avr_files[1], emulator=avr_files[0], extra_args=args)
    with pytest.raises(LinkError, match=message):
        fw.start()


def test_lockstep_and_a_speed_do_not_go_together(avr_files):
    with pytest.raises(ValueError, match="speed is for the paced mode"):
        AvrEmulator(avr_files[1], emulator=avr_files[0], lockstep=True, speed="max")


def test_a_paced_emulator_has_no_host_clock(avr_files):
    fw = AvrEmulator(avr_files[1], emulator=avr_files[0], speed="max")
    assert not fw.lockstep
    with pytest.raises(LinkError, match="started without lockstep"):
        fw.advance(100)



def test_at_a_clock_1000_does_not_divide_the_time_reached_is_never_short(avr_files):
    """14.7456 MHz: T ms is 14745.6 cycles; the runner stops at the first whole cycle at or
    after T x F / 1000, so its floor(cycle ms) is T, never T - 1."""
    emulator, elf = avr_files
    mine, theirs = socket.socketpair()
    proc = subprocess.Popen([str(emulator), str(elf), "--freq", "14745600", "--lockstep-fd",
                             str(theirs.fileno())], pass_fds=[theirs.fileno()],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    theirs.close()
    clock = LockstepClock(mine, who="avr-emulator")
    try:
        assert proc.stdout.readline().startswith(b"PTY ")
        for t in (1, 2, 3, 7, 13, 999, 1001):
            assert clock.advance(t)[0] == t
    finally:
        clock.close()
        assert proc.wait(timeout=10) == 0
        proc.stdout.close()
