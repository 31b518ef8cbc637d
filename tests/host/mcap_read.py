"""Reading run.mcap back in the tests with the mcap library and its protobuf decoder: a code path
apart from the writer's (foxglove-sdk's Rust MCAP writer and its message encoders)."""
from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


@dataclass
class Msg:
    topic: str
    schema: str | None
    encoding: str
    log_time: int
    data: bytes
    decoded: object      # protobuf message, or the JSON object


def read_mcap(path) -> dict[str, list[Msg]]:
    """Messages by topic, in file order."""
    factory, decoders = DecoderFactory(), {}
    out = defaultdict(list)
    with open(path, "rb") as f:
        for schema, channel, m in make_reader(f).iter_messages():
            if channel.message_encoding == "json":
                decoded = json.loads(m.data)
            else:
                key = schema.id
                if key not in decoders:
                    decoders[key] = factory.decoder_for(channel.message_encoding, schema)
                decoded = decoders[key](m.data)
            out[channel.topic].append(Msg(channel.topic, schema.name if schema else None,
                                          channel.message_encoding, m.log_time, m.data, decoded))
    return dict(out)
