"""The one set of argparse value types of the CLI: every numeric option is range-checked here,
when it is parsed, so a bad value is one line naming the option before any work starts.

Each type raises argparse.ArgumentTypeError; argparse prefixes the option's name
(`argument --seed: must be a whole number >= 0, got '-1'`).
"""
from __future__ import annotations

import argparse
import math

# Upper bounds with their reasons; a value above one is refused before it can allocate.
MAX_CAMERA_SCALE = 4.0       # 4 x the world image (1920x1080 -> 7680x4320, ~100 MB per frame)
MAX_FPS = 1000.0             # simulated camera frames per second of simulated time
MAX_CYCLES = 100_000         # gait cycles per gait or step (the paper ran 120)
MAX_TRIALS = 1000            # Euler-tour trials


def _number(text: str, kind):
    try:
        value = kind(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(
            f"expected {'a whole number' if kind is int else 'a number'}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def int_range(lo: int | None = None, hi: int | None = None):
    """A whole number in [lo, hi] (either end open when None)."""
    def parse(text: str) -> int:
        value = _number(text, int)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be a whole number {_span(lo, hi)}, got {text!r}")
        return value
    parse.__name__ = "whole number"
    return parse


def float_range(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                hi_open: bool = False, allow_inf: bool = False):
    """A finite number in [lo, hi] (an end left out with lo_open / hi_open); allow_inf also
    takes 'inf' (= never)."""
    def parse(text: str) -> float:
        if allow_inf and text.strip().lower() in ("inf", "+inf"):
            return math.inf
        value = _number(text, float)
        if ((lo is not None and (value <= lo if lo_open else value < lo))
                or (hi is not None and (value >= hi if hi_open else value > hi))):
            raise argparse.ArgumentTypeError(f"must be a number {_span(lo, hi, lo_open, hi_open)}, got {text!r}")
        return value
    parse.__name__ = "number"
    return parse


def _span(lo, hi, lo_open=False, hi_open=False) -> str:
    low = None if lo is None else (f"> {lo:g}" if lo_open else f">= {lo:g}")
    if hi is None:
        return low or ""
    if lo is None:
        return f"< {hi:g}" if hi_open else f"<= {hi:g}"
    return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def point(n: int, what: str):
    """n finite comma-separated numbers, e.g. point(2, "X,Y") takes '-5,62'."""
    def parse(text: str) -> tuple[float, ...]:
        parts = text.split(",")
        try:
            values = tuple(float(p) for p in parts)
        except ValueError:
            values = ()
        if len(values) != n:
            raise argparse.ArgumentTypeError(f"must be {what} ({n} comma-separated numbers), got {text!r}")
        if not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"must be finite numbers ({what}), got {text!r}")
        return values
    parse.__name__ = what
    return parse


seed = int_range(0)                      # random seeds and indices: >= 0
count = int_range(1)                     # how many of something: >= 1
positive = float_range(0.0, lo_open=True)
non_negative = float_range(0.0)
finite = float_range()
# a direction in degrees: past a turn each way it is a typo (gaits synthesize --direction 1e300
# left HiGHS searching for minutes)
heading_deg = float_range(-360.0, 360.0)
xy = point(2, "X,Y")                     # a world point in cm
uv = point(2, "U,V")                     # a pixel position
pose = point(3, "X,Y,THETA")             # cm, cm, degrees
