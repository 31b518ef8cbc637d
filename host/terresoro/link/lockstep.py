"""The host's end of a board program's lockstep clock (`--lockstep-fd N`, docs/simulator.md,
docs/avr-emulation.md "Lockstep").

In lockstep the board's clock stands still until the host moves it: ``advance(t_ms)`` runs the
board to t_ms of its own time and returns once every serial byte and trace line of that time
has been written, with the board's count of serial bytes sent so far (so the host can wait until
its reader has them all). The native program and the AVR emulator runner speak the same lines:

    host -> board   ADVANCE <t_ms>\\n    |   NOW\\n
    board -> host   AT <t_ms> <tx_bytes> [<next_ms> | -]\\n

The native program adds its next deadline (``next_ms``; ``-``: none): until then it writes
nothing and changes no output unless it is sent something, so the host may let simulated time
pass without moving it (sim/clock.py). The emulator runner leaves it out (unknown: the host
moves the board every time). One request is answered before the next is sent, so a reply
always belongs to the last request.
A board that ended (EOF), went silent, answered garbage, or whose clock or byte count went back
raises LockstepError naming what came; close() gives the board EOF, and it exits.
"""
from __future__ import annotations

import math
import operator
import socket

from terresoro.link.errors import LinkError

REPLY_TIMEOUT_S = 60.0   # wall seconds; an ADVANCE of minutes of board time takes well under that
REPLY_MAX_BYTES = 256    # an "AT t tx" line is < 50 bytes; more without a line end is garbage


class LockstepError(LinkError):
    """The board's clock control channel closed or answered something else than `AT t tx`."""


class LockstepClock:
    def __init__(self, sock: socket.socket, who: str = "board", *,
                 timeout: float | None = REPLY_TIMEOUT_S):
        self.sock = sock
        self.who = who
        self._buf = b""
        self.t_ms = 0      # the board's time at its last reply
        self.tx_bytes = 0  # the serial bytes it had written by then
        # Its next deadline then: ms, math.inf (none), or None (not told, or stale: the host
        # has written to the board since, which may have scheduled something).
        self.next_ms: float | None = None
        sock.settimeout(timeout)

    def advance(self, t_ms: int) -> tuple[int, int]:
        """Run the board to t_ms (nothing runs if it is there already): (t_ms reached, tx).
        The time reached is >= t_ms."""
        try:
            t = operator.index(t_ms)
        except TypeError:
            t = None
        if t is None or isinstance(t_ms, bool) or t < 0:
            raise ValueError(f"lockstep ADVANCE needs an integer number of ms >= 0, got {t_ms!r}")
        reached, tx = self._ask(f"ADVANCE {t}\n")
        if reached < t:
            raise LockstepError(f"{self.who}: lockstep clock answered ADVANCE {t} with time"
                                f" {reached} < {t}")
        return reached, tx

    def now(self) -> tuple[int, int]:
        """The board's time and bytes written, without advancing (after the serial input that
        is waiting has been handled)."""
        return self._ask("NOW\n")

    def _ask(self, line: str) -> tuple[int, int]:
        request = line.strip()
        try:
            self.sock.sendall(line.encode())
            while b"\n" not in self._buf:
                if len(self._buf) > REPLY_MAX_BYTES:
                    raise LockstepError(f"{self.who}: lockstep clock answered {self._buf[:60]!r}..."
                                        f" (no line end) to {request!r}")
                chunk = self.sock.recv(256)
                if not chunk:
                    raise LockstepError(f"{self.who}: the lockstep clock channel closed "
                                        f"(after {request!r})"
                                        + (f"; partial {self._buf!r}" if self._buf else ""))
                self._buf += chunk
        except OSError as exc:   # timeout, broken pipe
            raise LockstepError(f"{self.who}: lockstep clock: {exc} (after {request!r})") from None
        reply, _, self._buf = self._buf.partition(b"\n")
        words = reply.decode(errors="replace").split()
        if (len(words) not in (3, 4) or words[0] != "AT" or not words[1].isdigit()
                or not words[2].isdigit() or (len(words) == 4 and not (words[3] == "-" or words[3].isdigit()))):
            raise LockstepError(f"{self.who}: lockstep clock answered {reply!r} to {request!r},"
                                f" not 'AT <ms> <tx bytes> [<next ms> | -]'")
        t, tx = int(words[1]), int(words[2])
        if t < self.t_ms or tx < self.tx_bytes:
            raise LockstepError(f"{self.who}: lockstep clock went back: {reply!r} after"
                                f" AT {self.t_ms} {self.tx_bytes}")
        self.t_ms, self.tx_bytes = t, tx
        self.next_ms = None if len(words) == 3 else math.inf if words[3] == "-" else int(words[3])
        return t, tx

    def written_to(self) -> None:
        """The host is writing to the board: what it knew of the next deadline is stale."""
        self.next_ms = None

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
