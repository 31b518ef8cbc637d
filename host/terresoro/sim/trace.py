"""Reading the native firmware's limb trace as it grows.

Trace lines (docs/protocol.md, "Trace format"), on the firmware clock:
``<t_ms> L <limb> <F|R|C>`` for every limb output change (F = curled/driven forward,
R = unspool pulse, C = coast) and ``<t_ms> S <state>`` for every curl state entered.
The firmware writes the file line-buffered while it runs; :class:`TraceTail` reads what has been
appended since the last call and keeps a partial last line for the next one.
"""
from __future__ import annotations

from pathlib import Path

from terresoro.link.native import parse_trace


class TraceTail:
    """``read() -> [(t_ms, 'L', (limb, drive)) | (t_ms, 'S', (state,))]`` new since the last read.

    The file stays open between reads once it exists (a read is then one system call, not an
    open, seek and close: it runs every simulated frame); ``close()`` lets it go."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._f = None
        self._partial = b""
        self.lines = 0

    def read(self) -> list[tuple[int, str, tuple]]:
        if self._f is None:
            try:
                self._f = open(self.path, "rb", buffering=0)
            except FileNotFoundError:
                return []
        data = self._partial + self._f.readall()
        cut = data.rfind(b"\n") + 1
        self._partial = data[cut:]
        text = data[:cut].decode(errors="replace")
        self.lines += text.count("\n")
        return parse_trace(text)

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
