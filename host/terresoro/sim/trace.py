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
    """``read() -> [(t_ms, 'L', (limb, drive)) | (t_ms, 'S', (state,))]`` new since the last read."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._pos = 0
        self._partial = b""
        self.lines = 0

    def read(self) -> list[tuple[int, str, tuple]]:
        try:
            with open(self.path, "rb") as f:
                f.seek(self._pos)
                data = f.read()
        except FileNotFoundError:
            return []
        self._pos += len(data)
        data = self._partial + data
        cut = data.rfind(b"\n") + 1
        self._partial = data[cut:]
        text = data[:cut].decode(errors="replace")
        self.lines += text.count("\n")
        return parse_trace(text)
