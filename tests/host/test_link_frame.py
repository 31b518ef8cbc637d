"""Framing and message helpers of terresoro.link, on their own (no firmware needed)."""
import pytest
from hypothesis import given, strategies as st

from terresoro.link.frame import FrameError, FrameSplitter, crc16, decode_frame, encode_frame
from terresoro.link.messages import LinkEvent, decode_envelope, encode_command, mode_value, pb


def bitwise_crc16_ccitt_false(data: bytes) -> int:
    """The standard's definition, bit by bit (poly 0x1021, init 0xFFFF, MSB first, no xor out):
    the judge of crc16(), which uses binascii's table-driven crc_hqx."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def test_crc16_is_ccitt_false():
    # The catalogue check value of CRC-16/CCITT-FALSE: crc("123456789") = 0x29B1; the bitwise
    # definition agrees, and with "A" (0xB915) and nothing (the init value).
    assert bitwise_crc16_ccitt_false(b"123456789") == 0x29B1
    for data, want in ((b"123456789", 0x29B1), (b"A", 0xB915), (b"", 0xFFFF)):
        assert crc16(data) == want == bitwise_crc16_ccitt_false(data)


@given(st.binary(max_size=64))
def test_crc16_matches_the_bitwise_definition(data):
    assert crc16(data) == bitwise_crc16_ccitt_false(data)


def test_frame_layout_is_cobs_of_message_and_little_endian_crc():
    msg = b"\x08\x01\x72\x00"          # Envelope{seq: 1, ping {}}
    frame = encode_frame(msg)
    assert frame.endswith(b"\x00") and b"\x00" not in frame[:-1]
    from cobs import cobs
    body = cobs.decode(frame[:-1])
    assert body[:-2] == msg
    assert int.from_bytes(body[-2:], "little") == bitwise_crc16_ccitt_false(msg)


@given(st.binary(max_size=300))
def test_frame_roundtrip(msg):
    assert decode_frame(encode_frame(msg)[:-1]) == msg


@given(st.lists(st.binary(min_size=1, max_size=80), max_size=8), st.integers(1, 7))
def test_splitter_reassembles_frames_cut_anywhere(msgs, step):
    stream = b"".join(encode_frame(m) for m in msgs)
    splitter, got = FrameSplitter(), []
    for i in range(0, len(stream), step):
        got += splitter.feed(stream[i:i + step])
    assert got == msgs


def test_splitter_reports_bad_frames_and_recovers():
    good = encode_frame(b"hello")
    flipped = bytearray(good)
    flipped[2] ^= 0x01
    out = FrameSplitter().feed(bytes(flipped) + good[:3] + b"\x00" + good)
    assert isinstance(out[0], FrameError) and out[0].reason == "crc"
    assert isinstance(out[1], FrameError)             # truncated frame
    assert out[2] == b"hello"


def test_splitter_drops_overlong_frames():
    splitter = FrameSplitter(max_frame=16)
    out = splitter.feed(b"\x01" * 40 + b"\x00" + encode_frame(b"ok"))
    assert isinstance(out[0], FrameError) and out[0].reason == "too_long"
    assert out[1] == b"ok"


def test_command_envelope_roundtrip():
    plan = pb.Plan(plan_id=7, mode=pb.REPLACE_AFTER_CYCLE, steps=[pb.Step(gait="T1", cycles=3)])
    env = decode_envelope(encode_command(42, "plan", plan))
    assert env.seq == 42 and env.WhichOneof("body") == "plan"
    assert env.plan.steps[0].gait == "T1" and env.plan.steps[0].cycles == 3
    assert decode_envelope(encode_command(3, "ping")).WhichOneof("body") == "ping"


def test_bad_inputs_name_the_problem():
    with pytest.raises(ValueError, match="not a host command"):
        encode_command(1, "ack")
    with pytest.raises(ValueError, match="unknown replace mode 'sideways'"):
        mode_value("sideways")
    with pytest.raises(ValueError, match="not a terresoro Envelope"):
        decode_envelope(b"\xff\xff\xff")
    assert mode_value("after-step") == pb.REPLACE_AFTER_STEP and mode_value("APPEND") == pb.APPEND


def test_event_names():
    ev = LinkEvent.from_pb(pb.Event(kind=pb.EVENT_STOPPED, reason=pb.STOP_WATCHDOG, plan_id=2), 1.5)
    assert (ev.kind, ev.reason, ev.plan_id, ev.host_time) == ("STOPPED", "WATCHDOG", 2, 1.5)
