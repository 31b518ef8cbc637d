"""Where messages go: an MCAP file, a live Foxglove WebSocket server, or both.

Each sink has its own foxglove ``Context``, so one message is encoded once and written to both,
and a live viewer that subscribes late is sent the last message of the channel again (a world
scene logged once at the start, the plan being followed) without that copy landing in the file.
Channels are made on first use: a live viewer is offered only channels that carry something.
"""
from __future__ import annotations

import json
import math
import threading
from pathlib import Path

import foxglove
import foxglove.websocket


class SinkError(Exception):
    """The MCAP file or the live server could not be opened."""


# Loopback only: the live view carries the camera and the robot's state; nothing on the bench
# network should reach it unless the user tunnels it there.
LIVE_HOST = "127.0.0.1"
RESEND_AFTER_S = 0.3


class Sink:
    def __init__(self, mcap_path: str | Path | None = None, live_port: int | None = None,
                 name: str = "terresoro"):
        self.mcap_path = Path(mcap_path) if mcap_path is not None else None
        self._targets = []           # (context, channels by topic)
        self._writer = self._server = None
        self._lock = threading.Lock()
        self._last: dict[str, tuple[bytes, int]] = {}   # topic -> last (payload, log_time_ns)
        self._live_topics: dict[int, str] = {}          # live channel id -> topic
        self.messages = 0
        # The server first: a port in use must leave no file behind.
        if live_port is not None:
            ctx = foxglove.Context()
            try:
                self._server = foxglove.start_server(name=name, host=LIVE_HOST, port=int(live_port),
                                                     context=ctx, server_listener=_Latch(self))
            except Exception as exc:
                raise SinkError(f"--live-port {live_port}: cannot start the live server ({exc})") from None
            self._targets.append((ctx, {}))
            self._live = self._targets[-1]
        if self.mcap_path is not None:
            ctx = foxglove.Context()
            try:
                self._writer = foxglove.open_mcap(str(self.mcap_path), allow_overwrite=True, context=ctx)
            except Exception as exc:     # the SDK raises its own FoxgloveError
                self.close()           # the live server, if it was started
                raise SinkError(f"{self.mcap_path}: cannot write the MCAP file ({exc})") from None
            self._targets.insert(0, (ctx, {}))

    @property
    def live_port(self) -> int | None:
        return self._server.port if self._server is not None else None

    @property
    def live_url(self) -> str | None:
        return f"ws://{LIVE_HOST}:{self.live_port}" if self._server is not None else None

    # ---- logging --------------------------------------------------------------------------
    def log(self, topic: str, message, t_ns: int) -> None:
        """A foxglove well-known message (foxglove.messages.*) on topic at t_ns."""
        self._log(topic, message.encode(), t_ns, lambda: ("protobuf", type(message).get_schema()))

    def log_json(self, topic: str, doc: dict, t_ns: int, schema: dict | None = None) -> None:
        """A JSON object on topic; schema (a JSON schema) is used for the channel's first message."""
        payload = json.dumps(_finite(doc), separators=(",", ":"), allow_nan=False, default=_plain).encode()
        self._log(topic, payload, t_ns, lambda: ("json", foxglove.Schema(
            name=(schema or {}).get("title", topic.strip("/").replace("/", ".")), encoding="jsonschema",
            data=json.dumps(schema or {"type": "object"}).encode())))

    def _log(self, topic, payload: bytes, t_ns: int, schema_of) -> None:
        t_ns = max(0, int(t_ns))
        with self._lock:
            for ctx, channels in self._targets:
                ch = channels.get(topic)
                if ch is None:
                    encoding, schema = schema_of()
                    ch = channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding=encoding,
                                                            context=ctx)
                    if self._server is not None and channels is self._live[1]:
                        self._live_topics[ch.id()] = topic
                ch.log(payload, log_time=t_ns)
            self._last[topic] = (payload, t_ns)
            self.messages += 1

    def _resend(self, channel_id: int) -> None:
        """A live viewer subscribed to a channel: send it the channel's last message again."""
        with self._lock:
            if self._server is None:
                return
            topic = self._live_topics.get(channel_id)
            if topic is None or topic not in self._last:
                return
            payload, t_ns = self._last[topic]
            self._live[1][topic].log(payload, log_time=t_ns)

    def close(self) -> None:
        with self._lock:
            if self._writer is not None:
                self._writer.close()
                self._writer = None
            if self._server is not None:
                self._server.stop()
                self._server = None


class _Latch(foxglove.websocket.ServerListener):
    """Re-sends a channel's last message when a live viewer subscribes to it."""

    def __init__(self, sink: Sink):
        self._sink = sink

    def on_subscribe(self, client, channel) -> None:
        # Runs on the server's thread; Sink's lock orders it with the loop's own logging. The
        # SDK may call this before the client is registered as the channel's sink (a message
        # logged now can be dropped: foxglove-sdk pull request 533), so send it once more a
        # moment later; a viewer given a message twice shows the same thing.
        self._sink._resend(channel.id)
        timer = threading.Timer(RESEND_AFTER_S, self._sink._resend, args=(channel.id,))
        timer.daemon = True
        timer.start()


def _finite(v):
    """JSON has no inf or NaN (a replan threshold of inf, say): null, as log.jsonl writes them."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    return v


def _plain(v):
    if hasattr(v, "item"):          # numpy scalars
        return v.item()
    if hasattr(v, "tolist"):
        return v.tolist()
    raise TypeError(f"not JSON: {type(v).__name__}")
