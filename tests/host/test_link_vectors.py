"""The protocol's hex test vectors (docs/protocol-vectors.json, also checked by the firmware's
C tests in tests/firmware/test_framing) decode to the same messages in Python."""
import json
from pathlib import Path

import pytest
from google.protobuf import json_format, text_format

from terresoro.link.frame import FrameSplitter, decode_frame, encode_frame
from terresoro.link.messages import decode_envelope, encode_command, pb

VECTORS_FILE = Path(__file__).resolve().parents[2] / "docs" / "protocol-vectors.json"
VECTORS = json.loads(VECTORS_FILE.read_text())["vectors"]


def test_there_are_vectors_both_ways():
    assert {v["from"] for v in VECTORS} == {"host", "firmware"}


@pytest.mark.parametrize("v", VECTORS, ids=[v["name"] for v in VECTORS])
def test_vector_decodes_to_the_documented_message(v):
    frame = bytes.fromhex(v["frame_hex"])
    message = bytes.fromhex(v["message_hex"])
    assert frame.endswith(b"\x00") and b"\x00" not in frame[:-1]
    assert decode_frame(frame[:-1]) == message
    assert FrameSplitter().feed(frame) == [message]
    env = decode_envelope(message)
    assert env == json_format.ParseDict(v["message_json"], pb.Envelope())
    assert env == text_format.Parse(v["message_text"], pb.Envelope())
    # ... and Python produces the very same bytes the C side does.
    assert env.SerializeToString() == message
    assert encode_frame(message) == frame


@pytest.mark.parametrize("v", [v for v in VECTORS if v["from"] == "host"],
                         ids=[v["name"] for v in VECTORS if v["from"] == "host"])
def test_host_vectors_are_what_the_link_sends(v):
    env = json_format.ParseDict(v["message_json"], pb.Envelope())
    body = env.WhichOneof("body")
    assert encode_command(env.seq, body, getattr(env, body)) == bytes.fromhex(v["message_hex"])
