#!/usr/bin/env python3
"""How fast the emulated uno runs in lockstep against paced to real time (docs/avr-emulation.md,
"Lockstep").

    .venv/bin/python bench/avr_lockstep.py [--cycles 2] [--repeats 2]

The same plan (T1 and R, --cycles cycles each: 4 x cycles states) runs on a fresh emulated uno
in each mode, one after another, --repeats times (alternating, so a change in the machine's load
hits all modes alike):
- paced: `--speed 1` (real time, the baseline), the host waits for PLAN_DONE;
- lockstep, big steps: ADVANCE 1000 ms at a time;
- lockstep, frame steps: ADVANCE 33 ms at a time (a 30 fps harness), to show what the control
  round trips cost.
Printed per mode: AVR ms per wall ms from the plan's send to its end (median over the repeats)
and that figure as a ratio to the paced baseline measured in the same run; and AVR ms per CPU
ms of the runner process (its whole life, from getrusage of the waited child and its own count
of cycles): what one free core would give, which a loaded machine's wall figure hides.
"""
from __future__ import annotations

import argparse
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from terresoro import gaitlib                    # noqa: E402
from terresoro.link import RobotLink             # noqa: E402
from terresoro.link.avr import AvrEmulator       # noqa: E402

RX_TIMEOUT_S = 60.0


def cpu_s_of_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def runner_avr_ms(fw: AvrEmulator) -> float:
    """The runner's own count at exit: 'avr-emulator: <cycles> cycles (<ms> ms AVR time) ...'."""
    deadline = time.monotonic() + 5   # the drain thread copies the last of stderr
    while time.monotonic() < deadline:
        for line in fw.stderr_tail.splitlines():
            if line.startswith("avr-emulator:") and " ms AVR time)" in line:
                return float(line.split("(")[1].split()[0])
        time.sleep(0.02)
    raise SystemExit(f"avr_lockstep: no cycle count in the runner's stderr: {fw.stderr_tail[-300:]!r}")


def run_paced(plan, n_states, transition_ms, d: Path) -> tuple[float, float]:
    cpu0 = cpu_s_of_children()
    with AvrEmulator(speed=1, trace=d / "paced.txt") as fw:
        with RobotLink.open(fw.port, first_seq=1) as link:
            t0, w0 = link.status().time_ms, time.monotonic()
            pid = link.send_plan(plan)
            end, _ = link.wait_plan_end(pid, timeout=n_states * transition_ms / 1000.0 * 3 + 30)
            w1 = time.monotonic()
    cpu_ms = (cpu_s_of_children() - cpu0) * 1000.0
    return (end.time_ms - t0) / ((w1 - w0) * 1000.0), runner_avr_ms(fw) / cpu_ms


def run_lockstep(plan, n_states, transition_ms, step_ms: int, d: Path) -> tuple[float, float]:
    cpu0 = cpu_s_of_children()
    with AvrEmulator(lockstep=True, trace=d / f"lockstep{step_ms}.txt") as fw:
        with RobotLink.open(fw.port, first_seq=1) as link:
            rx_base = link.rx_bytes - fw.now()[1]
            t0, w0 = fw.now()[0], time.monotonic()
            pid = link.send_plan(plan)
            end = fw.now()[0] + n_states * transition_ms
            t = t0
            while t < end:
                t, tx = fw.advance(min(end, t + step_ms))
                link.wait_rx_bytes(rx_base + tx, RX_TIMEOUT_S)
            w1 = time.monotonic()
            done = [e for e in iter(lambda: link.next_event(timeout=0), None) if e.plan_id == pid]
            if not done or done[-1].kind != "PLAN_DONE":
                raise SystemExit("avr_lockstep: the plan did not end where the schedule says")
    cpu_ms = (cpu_s_of_children() - cpu0) * 1000.0
    return (t - t0) / ((w1 - w0) * 1000.0), runner_avr_ms(fw) / cpu_ms


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=2, help="cycles of each gait (default 2)")
    ap.add_argument("--repeats", type=int, default=2, help="runs of each mode (default 2)")
    args = ap.parse_args()
    if args.cycles < 1 or args.repeats < 1:
        ap.error("--cycles and --repeats must be >= 1")
    lib = gaitlib.load_library()
    plan = [("T1", args.cycles), ("R", args.cycles)]
    states = {g.name: g.states for g in lib.gaits}
    n_states = sum(len(states[g]) * c for g, c in plan)
    modes = {"paced (--speed 1)": lambda d: run_paced(plan, n_states, lib.transition_ms, d),
             "lockstep, 1000 ms steps": lambda d: run_lockstep(plan, n_states, lib.transition_ms, 1000, d),
             "lockstep, 33 ms steps": lambda d: run_lockstep(plan, n_states, lib.transition_ms, 33, d)}
    rates = {m: [] for m in modes}
    with tempfile.TemporaryDirectory(prefix="avr-lockstep-") as tmp:
        for _ in range(args.repeats):
            for m, run in modes.items():
                rates[m].append(run(Path(tmp)))
    print(f"plan {plan}: {n_states} states, {n_states * lib.transition_ms / 1000:.1f} s of AVR time;"
          f" {args.repeats} runs per mode")
    base = statistics.median(w for w, _ in rates["paced (--speed 1)"])
    for m, r in rates.items():
        med = statistics.median(w for w, _ in r)
        cpu = statistics.median(c for _, c in r)
        print(f"  {m:26s} {med:6.2f} AVR ms per wall ms  x{med / base:5.2f} the paced baseline"
              f"  | {cpu:6.2f} AVR ms per runner CPU ms"
              f"  (wall runs: {' '.join(f'{w:.2f}' for w, _ in r)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
