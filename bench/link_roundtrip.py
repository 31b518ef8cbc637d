#!/usr/bin/env python3
"""Link figures: command round trip over the pty and frames per second both ways.

    .venv/bin/python bench/link_roundtrip.py [-n 2000] [--binary PATH]

Measured in one run, so the ratios compare like with like on this machine:
  baseline  raw byte echo over a pty pair, no framing (a Python thread echoes the master side):
            the floor any request/response over a pty pays here;
            encode+decode of one Ping frame in Python alone (COBS + CRC + protobuf)
  link      RobotLink.ping() against the native firmware (Ping -> Ack, one at a time);
            a burst of N Pings written back to back, until all N Acks are back (frames/s
            host->firmware, and the same number of Acks firmware->host).
"""
from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

import serial

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "host"))

from terresoro.link import NativeFirmware, RobotLink          # noqa: E402
from terresoro.link.frame import FrameSplitter, decode_frame, encode_frame  # noqa: E402
from terresoro.link.messages import decode_envelope, encode_command  # noqa: E402


def percentiles(samples_s):
    xs = sorted(samples_s)
    return xs[len(xs) // 2], xs[min(len(xs) - 1, int(0.99 * len(xs)))]


class RawEcho:
    """A pty pair whose master side a Python thread echoes: the no-framing baseline."""

    def __enter__(self):
        self.master, self.slave = os.openpty()
        self.port = serial.Serial(os.ttyname(self.slave), timeout=1.0)  # raw mode, as the link's
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._echo, daemon=True)
        self.thread.start()
        return self

    def _echo(self):
        while not self.stop.is_set():
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            os.write(self.master, data)

    def exchange(self, payload: bytes, expect: int) -> None:
        self.port.write(payload)
        got = 0
        while got < expect:
            got += len(self.port.read(expect - got))

    def __exit__(self, *exc):
        self.stop.set()
        os.write(self.slave, b"x")    # wake the echo thread so it sees stop
        self.thread.join(timeout=1)
        self.port.close()
        os.close(self.master)
        os.close(self.slave)


def raw_echo_roundtrip(n: int, size: int) -> list[float]:
    """Round trip of `size` bytes through the echoed pty pair, one at a time."""
    payload = bytes(range(1, size + 1))
    out = []
    with RawEcho() as echo:
        for _ in range(n):
            t0 = time.perf_counter()
            echo.exchange(payload, size)
            out.append(time.perf_counter() - t0)
    return out


def raw_echo_burst(n: int, size: int) -> float:
    """Seconds to push n payloads of `size` bytes through the echo and read them all back."""
    payload = bytes(range(1, size + 1))
    with RawEcho() as echo:
        t0 = time.perf_counter()
        reader = threading.Thread(target=lambda: _read_exactly(echo.port, n * size))
        reader.start()
        for _ in range(n):
            echo.port.write(payload)
        reader.join()
        return time.perf_counter() - t0


def _read_exactly(port, total: int) -> None:
    got = 0
    while got < total:
        got += len(port.read(min(65536, total - got)))


def codec_time(n: int) -> float:
    """Seconds to build, frame, unframe and parse one Ping envelope, averaged."""
    t0 = time.perf_counter()
    for seq in range(1, n + 1):
        frame = encode_frame(encode_command(seq, "ping"))
        decode_envelope(decode_frame(frame[:-1]))
    return (time.perf_counter() - t0) / n


def link_roundtrip(link: RobotLink, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        link.ping()
        out.append(time.perf_counter() - t0)
    return out


def burst(port_path: str, n: int, first_seq: int, window: int) -> tuple[float, int, int]:
    """Write n Ping frames keeping at most `window` unanswered (the native firmware, like a UART,
    drops what does not fit the pty's buffer); a reader thread collects the Acks.
    Returns (seconds until the last Ack, bytes sent, bytes received)."""
    port = serial.Serial(port_path, timeout=0.05)
    frames = [encode_frame(encode_command(first_seq + i, "ping")) for i in range(n)]
    acked, rx_bytes = 0, 0
    cond = threading.Condition()
    done = threading.Event()

    def reader():
        nonlocal acked, rx_bytes
        splitter = FrameSplitter()
        while not done.is_set():
            data = port.read(port.in_waiting or 1)
            rx_bytes += len(data)
            got = sum(1 for item in splitter.feed(data)
                      if isinstance(item, bytes) and decode_envelope(item).WhichOneof("body") == "ack")
            if got:
                with cond:
                    acked += got
                    cond.notify_all()
                if acked >= n:
                    done.set()

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    t0 = time.perf_counter()
    for i, f in enumerate(frames):
        with cond:
            if not cond.wait_for(lambda: i - acked < window, timeout=5):
                raise RuntimeError(f"burst: Acks stopped at {acked} of {i} sent")
        port.write(f)
    if not done.wait(timeout=10):
        raise RuntimeError(f"burst: only {acked} of {n} Acks came back")
    elapsed = time.perf_counter() - t0
    t.join(timeout=1)
    port.close()
    return elapsed, sum(map(len, frames)), rx_bytes


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=2000, help="round trips per measurement (>= 1000)")
    ap.add_argument("--burst", type=int, default=20000, help="frames in the throughput burst")
    ap.add_argument("--window", type=int, default=32, help="Pings in flight during the burst")
    ap.add_argument("--binary", help="native firmware program (default: the build output)")
    args = ap.parse_args()
    n = args.n

    ping_frame = encode_frame(encode_command(1_000_000, "ping"))
    echo = raw_echo_roundtrip(n, len(ping_frame))
    echo_burst_s = raw_echo_burst(args.burst, len(ping_frame))
    codec = codec_time(n)
    with NativeFirmware(args.binary) as fw:
        with RobotLink.open(fw.port, library=None) as link:
            for _ in range(50):                      # warm up
                link.ping()
            rt = link_roundtrip(link, n)
            first_seq = link.reserve_seq() + 10
        burst_s, tx, rx = burst(fw.port, args.burst, first_seq, args.window)

    e50, e99 = percentiles(echo)
    l50, l99 = percentiles(rt)
    print(f"link round trip and throughput, N = {n}, frame = {len(ping_frame)} bytes (Ping), pty")
    print(f"  baseline  raw {len(ping_frame)}-byte echo over a pty pair  median {e50 * 1e6:8.1f} us"
          f"   p99 {e99 * 1e6:8.1f} us")
    print(f"  baseline  Python encode+decode of one frame    mean   {codec * 1e6:8.1f} us")
    print(f"  link      Ping -> Ack (RobotLink.ping)          median {l50 * 1e6:8.1f} us"
          f"   p99 {l99 * 1e6:8.1f} us   ({l50 / e50:.2f}x / {l99 / e99:.2f}x the raw echo)")
    nb = args.burst
    print(f"  baseline  raw burst of {nb} x {len(ping_frame)} bytes, all echoed  {nb / echo_burst_s:8.0f} payloads/s")
    print(f"  link      burst of {nb} Pings, {args.window} in flight   {nb / burst_s:8.0f} frames/s each way"
          f"   ({tx / burst_s / 1e3:.0f} kB/s out, {rx / burst_s / 1e3:.0f} kB/s in;"
          f" {(nb / burst_s) / (nb / echo_burst_s):.2f}x the raw burst)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
