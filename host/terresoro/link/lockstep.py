"""The host's end of a board program's lockstep clock (`--lockstep-fd N`, docs/simulator.md).

In lockstep the board's clock stands still until the host moves it: ``advance(t_ms)`` runs the
board to t_ms of its own time and returns once every serial byte and trace line of that time
has been written, with the board's count of serial bytes sent so far (so the host can wait until
its reader has them all). The native program and the AVR emulator runner speak the same lines:

    host -> board   ADVANCE <t_ms>\\n    |   NOW\\n
    board -> host   AT <t_ms> <tx_bytes>\\n
"""
from __future__ import annotations

import socket

from terresoro.link.errors import LinkError

REPLY_TIMEOUT_S = 60.0   # wall seconds; an ADVANCE of minutes of board time takes well under that


class LockstepError(LinkError):
    """The board's clock control channel closed or answered something else than `AT t tx`."""


class LockstepClock:
    def __init__(self, sock: socket.socket, who: str = "board"):
        self.sock = sock
        self.who = who
        self._buf = b""
        self.t_ms = 0
        self.tx_bytes = 0
        sock.settimeout(REPLY_TIMEOUT_S)

    def advance(self, t_ms: int) -> tuple[int, int]:
        """Run the board to t_ms (nothing runs if it is there already): (t_ms reached, tx)."""
        return self._ask(f"ADVANCE {int(t_ms)}\n")

    def now(self) -> tuple[int, int]:
        return self._ask("NOW\n")

    def _ask(self, line: str) -> tuple[int, int]:
        try:
            self.sock.sendall(line.encode())
            while b"\n" not in self._buf:
                chunk = self.sock.recv(256)
                if not chunk:
                    raise LockstepError(f"{self.who}: the lockstep clock channel closed "
                                        f"(after {line.strip()!r})")
                self._buf += chunk
        except OSError as exc:   # timeout, broken pipe
            raise LockstepError(f"{self.who}: lockstep clock: {exc} (after {line.strip()!r})") from None
        reply, _, self._buf = self._buf.partition(b"\n")
        words = reply.decode(errors="replace").split()
        if len(words) != 3 or words[0] != "AT" or not words[1].isdigit() or not words[2].isdigit():
            raise LockstepError(f"{self.who}: lockstep clock answered {reply!r} to {line.strip()!r}")
        self.t_ms, self.tx_bytes = int(words[1]), int(words[2])
        return self.t_ms, self.tx_bytes

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
