"""docs/protocol.md's rules, checked over the pty the way a client written from the document
alone would see them: on the native program, and with TERRESORO_TARGET=avr on the emulated uno
(`make test-avr`) where the uno's real-time clock allows. One test per point of the document.
Expected values come from the document (and from Python's protobuf for the bytes), not from
the firmware's code."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

from terresoro.link import CommandRejected, RobotLink
from terresoro.link.frame import encode_frame
from terresoro.link.messages import encode_command, pb
from terresoro.link.native import DEFAULT_BINARY

from conftest import TARGET

REPO = Path(__file__).resolve().parents[2]
NATIVE_ONLY = pytest.mark.skipif(TARGET == "avr", reason="a property of the native program")


@pytest.fixture
def link(firmware_port):
    with RobotLink.open(firmware_port, timeout=2.0) as lk:
        yield lk


def unknown_field(n: int, fill: int) -> bytes:
    """An unknown length-delimited field 99 of n payload bytes (skipped, as protobuf requires)."""
    length = bytearray()
    v = n
    while True:
        length.append((v & 0x7F) | (0x80 if v > 0x7F else 0))
        v >>= 7
        if not v:
            break
    return bytes([0x9A, 0x06]) + bytes(length) + bytes([fill]) * n


def ping_of_length(seq: int, size: int, fill: int) -> bytes:
    base = encode_command(seq, "ping")
    for n in range(size):
        msg = base + unknown_field(n, fill)
        if len(msg) == size:
            return msg
    raise AssertionError(f"no padding gives {size} bytes")


def raw_replies(link, data: bytes, count: int = 1, timeout: float = 3.0) -> list[pb.Envelope]:
    """Write raw bytes and return the `count` replies they get (replies nobody waited for)."""
    before = len(link.stray)
    link.write_raw(data)
    deadline = time.monotonic() + timeout
    while len(link.stray) < before + count and time.monotonic() < deadline:
        time.sleep(0.005)
    got = list(link.stray)[before:]
    assert len(got) == count, got
    return got


def nack_of(env: pb.Envelope) -> tuple[int, int, int]:
    assert env.WhichOneof("body") == "nack", env
    return env.seq, env.nack.error, env.nack.detail


# ---- "Frame limit" ----------------------------------------------------------------------------

def test_a_message_of_max_frame_bytes_is_accepted_one_more_refused_even_if_zeros(link):
    max_frame = link.info.max_frame
    seq = link.reserve_seq()
    (ok,) = raw_replies(link, encode_frame(ping_of_length(seq, max_frame, 0x55)))
    assert (ok.seq, ok.WhichOneof("body")) == (seq, "ack")
    zeros = ping_of_length(link.reserve_seq(), max_frame + 1, 0x00)
    frame = encode_frame(zeros)
    (refused,) = raw_replies(link, frame)
    assert nack_of(refused)[:2] == (0, pb.ERROR_FRAME_TOO_LONG)
    # Its zeros cost COBS no overhead: the frame fits the receive buffer (detail, delimiter not
    # counted), so it is refused for its message length alone.
    assert len(frame) - 1 <= refused.nack.detail
    assert link.status().frames_too_long == 1


# ---- "Checks, in order" ---------------------------------------------------------------------

def test_a_cut_frame_is_undecodable_or_a_bad_crc_by_where_it_is_cut(link):
    frame = encode_frame(encode_command(5, "ping"))   # 08 05 72 00 | CRC
    assert frame[0] == 0x04
    (a,) = raw_replies(link, frame[:3] + b"\x00")     # inside the first COBS block
    (b,) = raw_replies(link, frame[:4] + b"\x00")     # at its end
    assert nack_of(a) == (0, pb.ERROR_UNDECODABLE, 0)
    assert nack_of(b) == (0, pb.ERROR_BAD_CRC, 0)


# ---- "Link counters" --------------------------------------------------------------------------

def test_every_frame_is_counted_once_and_frames_ok_whatever_its_reply(link):
    s0 = link.status()
    link.ping()                                                          # ok
    raw_replies(link, encode_frame(pb.Envelope(seq=0, ping=pb.Ping()).SerializeToString()))  # ok: not a command
    with pytest.raises(CommandRejected):
        link.send_plan([("NOPE", 1)])                                    # ok: content Nack
    msg = encode_command(link.reserve_seq(), "ping")
    raw_replies(link, encode_frame(msg)[:-3] + b"\x01\x01\x00")          # bad CRC
    raw_replies(link, b"\x05\x11\x00")                                   # undecodable
    link.write_raw(b"\x00\x00")                                          # not frames
    s1 = link.status()                                                   # ok
    assert s1.frames_ok - s0.frames_ok == 4
    assert s1.frames_bad_crc - s0.frames_bad_crc == 1
    assert s1.frames_undecodable - s0.frames_undecodable == 1
    assert s1.frames_too_long == s0.frames_too_long


# ---- "Idempotent resend" and "seq" -----------------------------------------------------------

def test_garbage_between_a_command_and_its_resend_does_not_make_it_run_twice(link):
    seq = link.reserve_seq()
    plan = encode_frame(encode_command(seq, "plan", pb.Plan(plan_id=41, steps=[pb.Step(gait="R", cycles=20)])))
    (ack,) = raw_replies(link, plan)
    assert (ack.seq, ack.WhichOneof("body")) == (seq, "ack")
    raw_replies(link, b"\x05\x11\x00")                                              # undecodable
    raw_replies(link, encode_frame(pb.Envelope(ping=pb.Ping()).SerializeToString()))  # not a command
    (again,) = raw_replies(link, plan)
    assert (again.seq, again.WhichOneof("body")) == (seq, "ack")
    time.sleep(0.05)
    events = []
    while (e := link.next_event(timeout=0)) is not None:
        events.append(e)
    assert not [e for e in events if e.kind == "STOPPED"], events     # not replaced by itself
    assert len([e for e in events if e.kind == "STATE_ENTERED" and e.state == 15]) == 1
    link.stop()


def test_seq_is_not_required_to_increase(link):
    (a,) = raw_replies(link, encode_frame(encode_command(900, "ping")))
    (b,) = raw_replies(link, encode_frame(encode_command(899, "configure", pb.Configure(watchdog_ms=0))))
    assert [(a.seq, a.WhichOneof("body")), (b.seq, b.WhichOneof("body"))] == [(900, "ack"), (899, "ack")]


# ---- "Empty plans" ----------------------------------------------------------------------------

def test_an_empty_plan_while_idle_is_done_at_once(link):
    plan_id = link.send_plan([])
    end, events = link.wait_plan_end(plan_id, timeout=5)
    assert (end.kind, end.plan_id, end.step_index, end.cycle_index) == ("PLAN_DONE", plan_id, 0, 0)
    assert not [e for e in events if e.kind == "STATE_ENTERED"]


# ---- "Status": queued ---------------------------------------------------------------------------

def test_queued_of_a_full_state_buffer_is_max_states_plus_one(start_firmware):
    # At real time (--speed 1; the uno always): 450 ms per state leave time for four commands.
    fw = start_firmware(speed=1)
    with RobotLink.open(fw.port, timeout=2.0) as link:
        info = link.info
        plan_id = 77
        link.command("states", pb.StateSequence(plan_id=plan_id, mode=pb.REPLACE_NOW, states=bytes([3] * 64)))
        link.command("states", pb.StateSequence(plan_id=plan_id, mode=pb.APPEND, states=bytes([3] * 64)))
        # 1 running + 127 waiting: one more fills the buffer
        link.command("states", pb.StateSequence(plan_id=plan_id, mode=pb.APPEND, states=b"\x07"))
        assert link.status().queued == info.max_states + 1
        with pytest.raises(CommandRejected) as err:
            link.command("states", pb.StateSequence(plan_id=plan_id, mode=pb.APPEND, states=b"\x07"))
        assert (err.value.error, err.value.detail) == ("QUEUE_FULL", 0)
        link.stop()


# ---- "Errors": cycles --------------------------------------------------------------------------

def test_more_than_65535_cycles_is_invalid_cycles(link):
    with pytest.raises(CommandRejected) as err:
        link.send_plan([("T1", 1), ("R", 65536)])
    assert (err.value.error, err.value.detail) == ("INVALID_CYCLES", 1)


# ---- "Watchdog" -------------------------------------------------------------------------------

def test_the_watchdog_at_power_up_is_3000_ms_on_boards_and_off_natively(link):
    assert link.info.watchdog_ms == (3000 if TARGET == "avr" else 0)


def test_the_watchdog_fires_at_last_frame_plus_watchdog_ms_plus_1(link):
    wd = 600 if TARGET == "avr" else 2000              # 0.6 s on the uno, 0.1 s wall at --speed 20
    link.configure(watchdog_ms=wd)
    seq = link.reserve_seq()
    # Written raw, so the link's keeper does not know a plan runs and sends no Ping.
    (ack,) = raw_replies(link, encode_frame(encode_command(
        seq, "plan", pb.Plan(plan_id=51, steps=[pb.Step(gait="R", cycles=50)]))))
    assert ack.WhichOneof("body") == "ack"
    first, _ = link.wait_for(lambda e: e.kind == "STATE_ENTERED" and e.plan_id == 51, timeout=5)
    stopped, before = link.wait_for(lambda e: e.kind == "STOPPED", timeout=10)
    assert stopped.reason == "WATCHDOG"
    # t_last (the plan's frame read) is at most a few ms before the run started at first.time_ms
    assert first.time_ms - 3 <= stopped.time_ms - wd - 1 <= first.time_ms
    assert all(e.time_ms <= stopped.time_ms for e in before)
    link.configure(watchdog_ms=0)


# ---- "Trace format": no S 0 on release natively, S 0 from the pins on the uno --------------

def test_release_writes_s0_only_in_the_emulated_unos_trace(link, native_firmware):
    plan_id = link.send_plan([("R", 1)])                       # 15 6 4 10 13, then released
    end, _ = link.wait_plan_end(plan_id, timeout=10)
    assert end.kind == "PLAN_DONE"
    time.sleep(0.2 if TARGET == "avr" else 0.05)              # the unspool pulse's end
    recs = native_firmware.read_trace()
    states = [args[0] for t, kind, args in recs if kind == "S"]
    assert states[-5:] == ([15, 6, 4, 10, 13] if TARGET == "native" else [6, 4, 10, 13, 0])


# ---- "The native program" -----------------------------------------------------------------------

@NATIVE_ONLY
def test_clock_speed_is_the_integer_part_of_a_fractional_speed(start_firmware):
    fw = start_firmware(speed=2.5)
    with RobotLink.open(fw.port, timeout=2.0) as lk:
        assert lk.info.clock_speed == 2
        h0 = time.monotonic()
        a = lk.status().time_ms
        h1 = time.monotonic()
        time.sleep(1.0)
        h2 = time.monotonic()
        b = lk.status().time_ms
        h3 = time.monotonic()
    # firmware time = floor(2.5 x wall ms): bracketed by the host's clock around each Status
    assert 2.5 * (h2 - h1) * 1000 - 1 <= b - a <= 2.5 * (h3 - h0) * 1000 + 1


def test_the_docs_name_the_binary_the_host_finds():
    rel = DEFAULT_BINARY.relative_to(REPO).as_posix()
    assert rel == ".pio/build/native/terresoro-firmware"
    for doc in ("docs/protocol.md", "docs/host-link.md"):
        text = (REPO / doc).read_text()
        assert rel in text, doc
        assert ".pio/build/native/program [" not in text, doc
