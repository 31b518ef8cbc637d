"""Property tests of the host's framing and messages (hypothesis).

- any message survives encode_frame -> decode_frame, and any stream of frames survives the
  FrameSplitter however the serial port cuts it into reads;
- a frame corrupted on the line (a byte changed, dropped or added) never yields a good message:
  every piece of it the splitter returns is a FrameError;
- any Plan / StateSequence command the host can build decodes back to itself.

derandomize=True: the examples are the same on every run (CI never sees a new random case;
CRC-16 misses one corruption in 65536 of the kinds COBS can cause, so a fixed set is what we can
promise to be stable). max_examples stays modest to keep the suite fast.
"""
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from cobs import cobs

from terresoro.link.frame import FrameError, FrameSplitter, crc16, decode_frame, encode_frame
from terresoro.link.messages import decode_envelope, encode_command, pb

PROPS = settings(max_examples=100, derandomize=True, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow])

# Messages with plenty of zeros (COBS's hard case) and runs past 254 bytes (its block limit).
messages = st.one_of(
    st.binary(min_size=0, max_size=80),
    st.lists(st.sampled_from([0, 1, 0xFF, 0x7F]), min_size=250, max_size=520).map(bytes),
    st.binary(min_size=254, max_size=600),
)


@PROPS
@given(messages)
def test_frame_round_trip(msg):
    frame = encode_frame(msg)
    assert frame.endswith(b"\x00") and b"\x00" not in frame[:-1]
    assert decode_frame(frame[:-1]) == msg


@PROPS
@given(st.lists(messages, min_size=1, max_size=6), st.data())
def test_splitter_round_trip_any_read_sizes(msgs, data):
    stream = b"".join(encode_frame(m) for m in msgs)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=12)))
    splitter, got = FrameSplitter(), []
    for a, b in zip([0] + cuts, cuts + [len(stream)]):
        got += splitter.feed(stream[a:b])
    assert got == msgs


def _corrupt(frame: bytes, data) -> bytes:
    """The frame (delimiter included) with one byte changed, dropped or added in its body."""
    body = frame[:-1]
    kind = data.draw(st.sampled_from(["change", "drop", "add"]))
    if kind == "change":
        i = data.draw(st.integers(0, len(body) - 1))
        new = data.draw(st.integers(0, 255).filter(lambda v: v != body[i]))
        body = body[:i] + bytes([new]) + body[i + 1:]
    elif kind == "drop":
        i = data.draw(st.integers(0, len(body) - 1))
        body = body[:i] + body[i + 1:]
    else:
        # a 0x00 before or after the frame is only a delimiter: added bytes go strictly inside
        i = data.draw(st.integers(1, len(body) - 1))
        body = body[:i] + bytes([data.draw(st.integers(0, 255))]) + body[i:]
    return body + b"\x00"


@PROPS
@given(st.binary(min_size=1, max_size=300), st.data())
def test_any_single_byte_corruption_is_rejected(msg, data):
    bad = _corrupt(encode_frame(msg), data)
    # what comes before and after is intact and still decodes: the corruption stays contained
    stream = encode_frame(b"before") + bad + encode_frame(b"after")
    out = FrameSplitter().feed(stream)
    assert out[0] == b"before" and out[-1] == b"after"
    middle = out[1:-1]
    assert all(isinstance(x, FrameError) for x in middle), middle
    for x in middle:
        assert x.reason in ("cobs", "crc", "short")


@PROPS
@given(st.binary(min_size=0, max_size=200))
def test_garbage_never_decodes_to_an_envelope_silently(noise):
    # Random bytes on the line: every delimited piece is one item, either a FrameError with a
    # known reason or a message whose CRC matched (then decode_envelope accepts it or raises
    # ValueError, never another exception).
    items = FrameSplitter().feed(noise + b"\x00")
    pieces = [p for p in (noise + b"\x00").split(b"\x00")[:-1] if p]
    assert len(items) == len(pieces)
    for item, piece in zip(items, pieces):
        if isinstance(item, FrameError):
            assert item.reason in ("cobs", "crc", "short", "too_long")
            continue
        assert isinstance(item, bytes)
        body = cobs.decode(piece)                      # it was valid COBS, and its CRC matched
        assert crc16(body[:-2]) == int.from_bytes(body[-2:], "little") and item == body[:-2]
        try:
            assert decode_envelope(item) is not None
        except ValueError:
            pass


gait_names = st.sampled_from(["R", "T1", "T2", "T3", "T4"])
steps = st.lists(st.tuples(gait_names, st.integers(1, 0xFFFF)), max_size=32)
seqs = st.integers(1, 2**32 - 1)
modes = st.sampled_from([pb.REPLACE_NOW, pb.REPLACE_AFTER_CYCLE, pb.REPLACE_AFTER_STEP, pb.APPEND])


@PROPS
@given(seqs, st.integers(0, 2**32 - 1), modes, steps)
def test_plan_command_round_trip_through_a_frame(seq, plan_id, mode, plan_steps):
    msg = pb.Plan(plan_id=plan_id, mode=mode,
                  steps=[pb.Step(gait=g, cycles=c) for g, c in plan_steps])
    wire = encode_frame(encode_command(seq, "plan", msg))
    env = decode_envelope(decode_frame(wire[:-1]))
    assert env.seq == seq and env.WhichOneof("body") == "plan"
    assert env.plan == msg


@PROPS
@given(seqs, st.integers(0, 2**32 - 1), modes, st.lists(st.integers(0, 15), max_size=64))
def test_states_command_round_trip_through_a_frame(seq, plan_id, mode, states):
    msg = pb.StateSequence(plan_id=plan_id, mode=mode, states=bytes(states))
    wire = encode_frame(encode_command(seq, "states", msg))
    env = decode_envelope(decode_frame(wire[:-1]))
    assert env.seq == seq and env.states == msg
