"""Framing on the serial line: COBS(message + CRC-16/CCITT-FALSE, little-endian) + 0x00.

The 0x00 delimiter lets a receiver that joins mid-stream, or loses bytes, find the next frame
start; the CRC catches bytes that were flipped on the way. This module knows only bytes; the
protobuf messages inside are terresoro.link.messages' business.
"""
from __future__ import annotations

import binascii

from cobs import cobs

DELIMITER = b"\x00"
CRC_LEN = 2
# The host accepts far larger frames than the firmware ever sends (Info with eight gaits is the
# largest, well under 300 bytes); this bound only stops a babbling line from eating memory.
MAX_FRAME = 4096


class FrameError(ValueError):
    """A frame that arrived but cannot be used; `reason` is 'cobs', 'crc', 'short' or 'too_long'."""

    def __init__(self, reason: str, raw: bytes, message: str):
        super().__init__(message)
        self.reason = reason
        self.raw = raw


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor)."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode_frame(message: bytes) -> bytes:
    """The bytes to write for one message, delimiter included."""
    body = bytes(message) + crc16(message).to_bytes(CRC_LEN, "little")
    return cobs.encode(body) + DELIMITER


def decode_frame(raw: bytes) -> bytes:
    """One frame's bytes (without the 0x00 delimiter) -> the message; FrameError if unusable."""
    try:
        body = cobs.decode(raw)
    except cobs.DecodeError as exc:
        raise FrameError("cobs", raw, f"COBS decoding failed ({exc})") from None
    if len(body) < CRC_LEN:
        raise FrameError("short", raw, f"frame of {len(body)} bytes is shorter than its CRC")
    message, crc = body[:-CRC_LEN], int.from_bytes(body[-CRC_LEN:], "little")
    if crc16(message) != crc:
        raise FrameError("crc", raw, f"CRC mismatch: frame says 0x{crc:04x},"
                                     f" message hashes to 0x{crc16(message):04x}")
    return message


class FrameSplitter:
    """Cuts a byte stream into frames at each 0x00.

    feed() returns a list whose items are either the message bytes of a good frame or a
    FrameError for a bad one, in arrival order. Empty frames (two delimiters in a row, used by
    senders to resynchronise a receiver) are skipped silently.
    """

    def __init__(self, max_frame: int = MAX_FRAME):
        self.max_frame = max_frame
        self._buf = bytearray()
        self._overflow = False

    def feed(self, data: bytes) -> list:
        out = []
        for chunk_end in _split_keep(data):
            piece, ends = chunk_end
            if not self._overflow:
                self._buf += piece
                if len(self._buf) > self.max_frame:
                    self._overflow = True
                    self._buf.clear()
            if not ends:
                continue
            if self._overflow:
                out.append(FrameError("too_long", b"", f"frame longer than {self.max_frame} bytes dropped"))
                self._overflow = False
            elif self._buf:
                raw = bytes(self._buf)
                try:
                    out.append(decode_frame(raw))
                except FrameError as exc:
                    out.append(exc)
            self._buf.clear()
        return out


def _split_keep(data: bytes):
    """Yield (piece, ends_with_delimiter) for each delimiter-separated piece of data."""
    start = 0
    while True:
        i = data.find(DELIMITER, start)
        if i < 0:
            if start < len(data):
                yield data[start:], False
            return
        yield data[start:i], True
        start = i + 1
