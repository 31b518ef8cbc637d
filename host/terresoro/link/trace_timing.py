"""Timing figures from a limb trace and a UART log (the AVR emulator's, terresoro.link.avr).

    starts = state_starts(records)               # [(t_ms, state)] from the trace's S lines
    errors = start_errors(starts, 450)           # t_k - t_0 - k * 450, ms
    pulses = unspool_pulses(records)             # [(limb, t_ms, length_ms)]: each R until its C
    frames = frame_handling(uart_log)            # [(frame_end_cycle, reply_cycle, frame)]

Used by tests/host/test_avr_*.py and bench/avr_timing.py; works on the native trace too (integer
times, so its figures are exact by construction).
"""
from __future__ import annotations

import statistics

from terresoro.link.frame import FrameError, decode_frame
from terresoro.link.messages import decode_envelope


def state_starts(records) -> list[tuple[float, int]]:
    """The trace's S lines in order: [(t_ms, state)]."""
    return [(t, args[0]) for t, kind, args in records if kind == "S"]


def start_errors(starts, transition_ms: float) -> list[float]:
    """How far each state start is from the first start + k x transition_ms (ms)."""
    if not starts:
        return []
    t0 = starts[0][0]
    return [t - t0 - k * transition_ms for k, (t, _) in enumerate(starts)]


def unspool_pulses(records) -> list[tuple[int, float, float]]:
    """Every reverse pulse: (limb, start t_ms, length ms) from its R line to the limb's next line."""
    began: dict[int, float] = {}
    out = []
    for t, kind, args in records:
        if kind != "L":
            continue
        limb, drive = args
        if limb in began:
            start = began.pop(limb)
            out.append((limb, start, t - start))
        if drive == "R":
            began[limb] = t
    return out


def frame_handling(uart_log) -> list[tuple[int, int, object]]:
    """For every command the host sent that the firmware answered: (cycle the firmware read the
    command frame's closing 0x00, cycle it wrote the first byte of the reply frame, the command
    Envelope). The reply is the frame carrying the command's seq (events in between, e.g. the
    tail of a STOPPED event, are not replies). Cycles / AVR_HZ = seconds.

    uart_log: [(cycle, 'R'|'T', byte)] as AvrEmulator.read_uart_log() returns it."""
    commands = []                                   # (end cycle, envelope)
    replies = []                                    # (first byte cycle, envelope)
    for direction, frames in (("R", commands), ("T", replies)):
        buf, first = bytearray(), None
        for cycle, d, byte in uart_log:
            if d != direction:
                continue
            if byte != 0:
                if not buf:
                    first = cycle
                buf.append(byte)
                continue
            if buf:                                 # 0x00 after 0x00: an empty frame, a resync
                try:
                    env = decode_envelope(decode_frame(bytes(buf)))
                except (FrameError, ValueError):
                    env = None                      # a damaged frame answers nothing
                if env is not None:
                    frames.append((cycle if direction == "R" else first, env))
            buf.clear()
    out = []
    j = 0
    for end, cmd in commands:
        while j < len(replies) and replies[j][0] < end:
            j += 1
        for first, rep in replies[j:]:
            if rep.seq == cmd.seq and rep.seq != 0:
                out.append((end, first, cmd))
                break
    return out


def summary(values) -> dict:
    """n, mean, standard deviation, min, max of a list of numbers (empty -> n = 0)."""
    values = list(values)
    if not values:
        return {"n": 0}
    return {"n": len(values), "mean": statistics.fmean(values),
            "std": statistics.pstdev(values), "min": min(values), "max": max(values)}
