"""The twin's board: the firmware (native program at real time, or the uno image under simavr)
behind a serial port of its own that the host opens like a USB serial adapter.

The host's port is a pty the twin holds; a relay thread copies bytes both ways between it and
the firmware's own pty. The relay is where the twin watches the serial line without touching
it: the arrival time of the first byte of every host frame (for the latency bench), the
command it carries, and the firmware's event times (to tie the firmware clock to the host's).
A real bench has the same hop in its USB serial chip.

The twin keeps the slave side of its pty open, so a host that closes the port and opens it
again (``info``, then ``plan-and-send``) finds the same board still running, as with a board
whose USB serial chip does not reset it.
"""
from __future__ import annotations

import os
import select
import threading
import time
import tty
from collections import deque
from pathlib import Path

from terresoro.link.frame import FrameError, FrameSplitter
from terresoro.link.messages import COMMANDS, decode_envelope
from terresoro.link.native import NativeFirmware

RECENT_COMMANDS = 4096


class TwinBoard:
    """``start() -> port``; ``commands`` holds (t_first_byte_monotonic, kind) of host frames;
    ``take_event_stamps()`` the (t_arrival_monotonic, firmware_time_ms) of firmware events and
    statuses since the last call; ``stop()``."""

    def __init__(self, trace: Path, *, avr: bool = False, elf=None, binary=None):
        self.trace = Path(trace)
        self.avr = bool(avr)
        if self.avr:
            from terresoro.link.avr import AvrEmulator
            self.fw = AvrEmulator(elf, speed=None, trace=self.trace)     # paced to real time
        else:
            self.fw = NativeFirmware(binary, speed=1, trace=self.trace)
        self.commands: deque = deque(maxlen=RECENT_COMMANDS)
        self._stamps: deque = deque(maxlen=RECENT_COMMANDS)
        self.t_started = None
        self.port = None
        self._master = self._slave = self._board = None
        self._stop = threading.Event()
        self._thread = None

    @property
    def firmware(self) -> str:
        return "avr" if self.avr else "native"

    def start(self) -> str:
        self.t_started = time.monotonic()
        board_port = self.fw.start()
        self._board = os.open(board_port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self._board)
        self._master, self._slave = os.openpty()
        tty.setraw(self._master)
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self._thread = threading.Thread(target=self._relay, name="twin-serial", daemon=True)
        self._thread.start()
        return self.port

    def take_event_stamps(self) -> list:
        """(arrival monotonic s, firmware ms) of the events and statuses since the last call."""
        out = []
        while self._stamps:
            out.append(self._stamps.popleft())
        return out

    def alive(self) -> bool:
        return self.fw.alive()

    def _relay(self) -> None:
        from_host, from_board = FrameSplitter(), FrameSplitter()
        starting = True          # the next host byte starts a frame
        starts: deque = deque()  # first-byte times of the frames begun and not yet complete
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master, self._board], [], [], 0.1)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            if self._master in ready:
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    data = b""
                if data:
                    _write_all(self._board, data)
                    for b in data:      # a frame begins with the first byte after a delimiter
                        if starting and b != 0:
                            starts.append(now)
                            starting = False
                        elif b == 0:
                            starting = True
                    for item in from_host.feed(data):
                        t_first = starts.popleft() if starts else now
                        self.commands.append((t_first, _command_kind(item)))
            if self._board in ready:
                try:
                    data = os.read(self._board, 4096)
                except BlockingIOError:
                    data = b""
                except OSError:
                    return               # the firmware is gone
                if data:
                    _write_all(self._master, data)
                    for item in from_board.feed(data):
                        t_ms = _event_time_ms(item)
                        if t_ms is not None:
                            self._stamps.append((now, t_ms))

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.fw.stop()
        for fd in (self._board, self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._board = self._master = self._slave = None


def _write_all(fd, data: bytes) -> None:
    while data:
        try:
            n = os.write(fd, data)
        except BlockingIOError:
            select.select([], [fd], [], 0.05)
            continue
        except OSError:
            return
        data = data[n:]


def _command_kind(item) -> str:
    if isinstance(item, FrameError):
        return "bad_frame"
    try:
        env = decode_envelope(item)
    except ValueError:
        return "not_an_envelope"
    body = env.WhichOneof("body")
    return body if body in COMMANDS else str(body)


def _event_time_ms(item):
    if isinstance(item, FrameError):
        return None
    try:
        env = decode_envelope(item)
    except ValueError:
        return None
    body = env.WhichOneof("body")
    if body == "event":
        return float(env.event.time_ms)
    if body == "status":
        return float(env.status.time_ms)
    return None
