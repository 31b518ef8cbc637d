"""LockstepClock: the host's end of a board program's lockstep control channel (LOCKSTEP.md,
docs/avr-emulation.md "Lockstep").

A board program started with `--lockstep-fd N` (the native program, the AVR emulator runner)
keeps its clock frozen at 0 and moves it only when told to over one end of a socketpair:

    host -> board   "ADVANCE T\\n"   run the board to T ms of its own time (millis())
    host -> board   "NOW\\n"         report the time without advancing
    board -> host   "AT T TX\\n"     reached T; TX = serial bytes written since start, all of
                                     them (and every trace line up to T) already written

    host_sock, child_sock = lockstep_socketpair()
    proc = subprocess.Popen([..., "--lockstep-fd", str(child_sock.fileno())],
                            pass_fds=[child_sock.fileno()])
    child_sock.close()                       # else EOF from a dead board never reaches us
    clock = LockstepClock(host_sock)
    t_ms, tx = clock.advance(450)

One request is answered before the next is sent (no pipelining), so a reply always belongs to
the last request. A board that ended (EOF) or answered something else raises LockstepError
naming what came; close() (EOF on the board's end) makes the board program exit.
"""
from __future__ import annotations

import socket

from terresoro.link.errors import LinkError

REPLY_MAX_BYTES = 256   # an "AT T TX" line is < 50 bytes; more without a newline is garbage


class LockstepError(LinkError):
    """The board's lockstep channel ended or carried something other than `AT T TX`."""


def lockstep_socketpair() -> tuple[socket.socket, socket.socket]:
    """(host end, board end) of a fresh AF_UNIX stream pair; the board end is inheritable, for
    subprocess's pass_fds. Close the board end in the host after starting the board."""
    host, board = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    board.set_inheritable(True)
    return host, board


class LockstepClock:
    """Drive a lockstep board's clock. `timeout`: seconds of wall time to wait for one reply
    (None = as long as it takes: an ADVANCE of minutes of board time is legitimate and a dead
    board is seen as EOF anyway)."""

    def __init__(self, sock: socket.socket, *, timeout: float | None = None):
        self.sock = sock
        self.sock.settimeout(timeout)
        self._buf = b""
        self.t_ms = 0      # the board's time at the last reply
        self.tx_bytes = 0  # the serial bytes it had written by then

    def advance(self, t_ms: int) -> tuple[int, int]:
        """Run the board to `t_ms` of its time; (time reached, serial bytes written). The time
        reached is >= t_ms (it is the board's own time if that was already past)."""
        if isinstance(t_ms, bool) or not isinstance(t_ms, int) or t_ms < 0:
            raise ValueError(f"lockstep ADVANCE needs an integer number of ms >= 0, got {t_ms!r}")
        t, tx = self._request(f"ADVANCE {t_ms}")
        if t < t_ms:
            raise LockstepError(f"lockstep board answered ADVANCE {t_ms} with time {t} < {t_ms}")
        return t, tx

    def now(self) -> tuple[int, int]:
        """The board's time and serial bytes written, without advancing (the board handles
        the serial input already waiting first)."""
        return self._request("NOW")

    def close(self) -> None:
        """Close the host end: the board program sees EOF and exits."""
        try:
            self.sock.close()
        except OSError:
            pass

    def _request(self, line: str) -> tuple[int, int]:
        try:
            self.sock.sendall(line.encode("ascii") + b"\n")
        except OSError as exc:
            raise LockstepError(f"lockstep board gone: sending {line!r} failed: {exc}") from None
        reply = self._read_line(line)
        parts = reply.split()
        if (len(parts) != 3 or parts[0] != "AT" or not parts[1].isdigit()
                or not parts[2].isdigit()):
            raise LockstepError(f"lockstep board answered {line!r} with {reply!r},"
                                f" not 'AT <ms> <tx bytes>'")
        t, tx = int(parts[1]), int(parts[2])
        if t < self.t_ms or tx < self.tx_bytes:
            raise LockstepError(f"lockstep board went back: {reply!r} after AT {self.t_ms}"
                                f" {self.tx_bytes}")
        self.t_ms, self.tx_bytes = t, tx
        return t, tx

    def _read_line(self, request: str) -> str:
        while b"\n" not in self._buf:
            if len(self._buf) > REPLY_MAX_BYTES:
                raise LockstepError(f"lockstep board answered {request!r} with"
                                    f" {self._buf[:60]!r}... (no line end)")
            try:
                chunk = self.sock.recv(4096)
            except socket.timeout:
                raise LockstepError(f"lockstep board did not answer {request!r} within"
                                    f" {self.sock.gettimeout():g} s") from None
            except OSError as exc:
                raise LockstepError(f"lockstep board gone while waiting for the answer to"
                                    f" {request!r}: {exc}") from None
            if not chunk:
                raise LockstepError(f"lockstep board closed its channel (exited?) before answering"
                                    f" {request!r}" + (f"; partial {self._buf!r}" if self._buf else ""))
            self._buf += chunk
        raw, _, self._buf = self._buf.partition(b"\n")
        return raw.decode("ascii", errors="replace").strip()
