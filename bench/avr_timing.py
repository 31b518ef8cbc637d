#!/usr/bin/env python3
"""Timing of the flashed uno image under simavr (docs/avr-emulation.md, "Figures").

    .venv/bin/python bench/avr_timing.py [--cycles 3] [--repeats 20]

1. One plan of every gait in the library, --cycles cycles each, with no host traffic while it
   runs: each state's start on the AVR cycle clock against t_0 + k x 450 ms (error, jitter) and
   against the firmware's own scheduled time (lateness), and every unspool pulse's length.
2. On the idle board, --repeats of each frame kind (Hello, GetStatus, a 1-step Plan, a Plan of
   max_steps steps, each plan then stopped): cycles from the firmware's UDR0 read of the frame's
   closing 0x00 to its UDR0 write of the reply's first byte.
3. The stack's high-water mark: Status.stack_free (painted RAM never touched) at boot, after the
   plan and after the frames.
Also the emulation speed: AVR time over wall time (the baseline: 1.0 = real time), same run.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from terresoro import gaitlib                                           # noqa: E402
from terresoro.link import RobotLink                                    # noqa: E402
from terresoro.link.avr import AVR_HZ, AvrEmulator, ram_layout                     # noqa: E402
from terresoro.link.trace_timing import (frame_handling, start_errors, state_starts,  # noqa: E402
                                         summary, unspool_pulses)


def fmt(s: dict, unit: str, digits: int = 3) -> str:
    if not s.get("n"):
        return "n=0"
    f = f"{{:.{digits}f}}"
    return (f"n={s['n']:4d}  mean {f.format(s['mean'])}  std {f.format(s['std'])}"
            f"  min {f.format(s['min'])}  max {f.format(s['max'])} {unit}")


def wait_trace_quiet(fw: AvrEmulator, after_ms: float, timeout: float = 30.0) -> list:
    """The trace once it has a line later than after_ms (the last pulse's end), without
    talking to the board (a frame in flight would delay the executor)."""
    deadline = time.monotonic() + timeout
    while True:
        recs = fw.read_trace()
        if recs and recs[-1][0] >= after_ms or time.monotonic() > deadline:
            return recs
        time.sleep(0.05)


def events_before_state(events, i: int) -> bool:
    """Whether a CYCLE_DONE came between STATE_ENTERED number i - 1 and number i."""
    n, prev_cycle_done = -1, False
    for e in events:
        if e.kind == "STATE_ENTERED":
            n += 1
            if n == i:
                return prev_cycle_done
            prev_cycle_done = False
        elif e.kind == "CYCLE_DONE":
            prev_cycle_done = True
    return False


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--cycles", type=int, default=3, help="cycles of every gait in the plan")
    ap.add_argument("--repeats", type=int, default=20, help="frames of each kind for frame timing")
    args = ap.parse_args()
    lib = gaitlib.load_library()
    steps = [(g.name, args.cycles) for g in lib.gaits]

    with tempfile.TemporaryDirectory(prefix="avr-timing-") as tmp:
        fw = AvrEmulator(speed="max", trace=Path(tmp) / "trace.txt", uart_log=Path(tmp) / "uart.txt")
        fw.start()
        try:
            with RobotLink.open(fw.port, timeout=3.0) as link:
                boot = link.status()
                w0, t0 = time.monotonic(), boot.time_ms
                pid = link.send_plan(steps)
                end, events = link.wait_plan_end(pid, timeout=600)
                recs = wait_trace_quiet(fw, end.time_ms + 45.0)
                plan_wall = time.monotonic() - w0
                after_plan = link.status()
                plan_avr_ms = after_plan.time_ms - t0

                kinds = ["hello", "status", "plan 1 step", f"plan {link.info.max_steps} steps"]
                for _ in range(args.repeats):
                    link.hello()
                    link.status()
                    for n in (1, link.info.max_steps):
                        link.send_plan([("T1", 1)] * n)
                        link.stop()
                time.sleep(0.1)
                after_frames = link.status()
        finally:
            fw.stop()
        uart = fw.read_uart_log()

    starts = state_starts(recs)
    reported = [e.time_ms for e in events if e.kind == "STATE_ENTERED"]
    n_states = len(reported)
    errors = start_errors(starts[:n_states], lib.transition_ms)
    late = [t - r for (t, _), r in zip(starts, reported)]
    pulses = [n for _, _, n in unspool_pulses(recs)]

    by_kind: dict[str, list[float]] = {k: [] for k in kinds + ["stop"]}
    for a, b, env in frame_handling(uart):
        body = env.WhichOneof("body")
        if body == "plan":
            key = f"plan {len(env.plan.steps)} step{'s' if len(env.plan.steps) > 1 else ''}"
        else:
            key = {"get_status": "status"}.get(body, body)
        by_kind.setdefault(key, []).append((b - a) * 1e6 / AVR_HZ)

    print(f"AVR emulator: uno image, ATmega328P at {AVR_HZ / 1e6:g} MHz, speed max")
    print(f"emulation speed        {plan_avr_ms / 1000:.1f} s AVR time in {plan_wall:.1f} s wall:"
          f" {plan_avr_ms / 1000 / plan_wall:.2f} x real time (baseline 1.00 = real time)")
    print(f"plan                   {' + '.join(f'{g} x{c}' for g, c in steps)}: {n_states} states,"
          f" {end.kind} at {end.time_ms} ms")
    print(f"state start error      t_k - t_0 - k x {lib.transition_ms} ms: {fmt(summary(errors), 'ms')}")
    print(f"state start jitter     std of the above: {summary(errors)['std']:.3f} ms;"
          f" max |error| {max(map(abs, errors)):.3f} ms")
    print(f"lateness vs schedule   pin change - firmware's time_ms: {fmt(summary(late), 'ms')}")
    # The first state of each cycle comes after the CYCLE_DONE (and STEP_DONE) frames are written.
    firsts = {i for i, e in enumerate(x for x in events if x.kind == "STATE_ENTERED")
              if i == 0 or events_before_state(events, i)}
    print(f"  ... first of a cycle {fmt(summary([x for i, x in enumerate(late) if i in firsts]), 'ms')}")
    print(f"  ... within a cycle   {fmt(summary([x for i, x in enumerate(late) if i not in firsts]), 'ms')}")
    print(f"unspool pulse          {fmt(summary(pulses), 'ms')}  (nominal 50 ms)")
    for k, v in by_kind.items():
        if v:
            print(f"frame handling {k:<14s} {fmt(summary(v), 'us', 1)}")
    ram = ram_layout(fw.elf)
    print(f"RAM                    {ram['ram_end'] - ram['ram_start'] + 1} B: {ram['static']} B static"
          f" (.data + .bss), {ram['painted']} B painted at reset for the stack")
    print(f"stack never touched    boot {boot.stack_free} B, after the plan {after_plan.stack_free} B,"
          f" after {args.repeats} x {len(kinds) + 1} frames {after_frames.stack_free} B")
    print(f"stack high-water mark  {ram['painted'] - after_frames.stack_free} B used at most;"
          f" headroom {after_frames.stack_free} B ({after_frames.stack_free / ram['painted']:.0%} of the"
          f" painted RAM)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
