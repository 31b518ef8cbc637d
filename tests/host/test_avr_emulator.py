"""The flashed uno image under simavr (terresoro.link.avr.AvrEmulator), driven through RobotLink.

One emulated board (module fixture) runs one plan, T1 x 2 then R x 2 (16 states, 7.2 s of AVR
time), at speed "max" (as fast as the emulation goes, about 2 x real time here): every figure
below is on the AVR's cycle clock, so it does not depend on how fast the emulation ran.

Tolerances, from the firmware's design (docs/avr-emulation.md):
- state starts: the executor's deadlines are absolute (T_0 + k x 450 ms on millis(), T_0 the
  time it reports for the first state), millis() on a 16 MHz ATmega lags the cycle clock by up
  to 1.024 ms (timer-0 overflow steps) and the loop adds its latency (the CYCLE_DONE /
  STEP_DONE frames of a cycle's end are held until the next state's pins have switched, so
  they add none); the first start waits for the
  plan frame's handling (1.4-2.9 ms). So each pin change is 0..LATE_MAX_MS after
  T_0 + k x 450, nothing drifts, and against the first start |t_k - t_0 - k x 450| <= START_TOL_MS;
- unspool pulse: 50 ms on millis() from the release's scheduled time, so on the cycle clock it
  is shorter by the release's lateness (<= LATE_MAX_MS) and longer by at most one millis() step
  (MILLIS_STEP_MS) while the host sends nothing (a frame being handled delays the executor: up
  to 12.5 ms for a 32-step plan);
- stack: at least STACK_MARGIN bytes of the painted RAM never touched after the whole plan.
"""
from __future__ import annotations

import time

import pytest

from terresoro import gaitlib
from terresoro.link import RobotLink
from terresoro.link.avr import AVR_HZ, AvrEmulator
from terresoro.link.errors import FirmwareNotFound, LinkError
from terresoro.link.native import parse_trace
from terresoro.link.trace_timing import frame_handling, start_errors, state_starts, unspool_pulses

LIB = gaitlib.load_library()
STATES = {g.name: g.states for g in LIB.gaits}
PLAN = [("T1", 2), ("R", 2)]
START_TOL_MS = 2.5
LATE_MAX_MS = 3.0       # pin change after the firmware's own (millis) time of the state
MILLIS_STEP_MS = 1.1     # 1.024 ms timer-0 overflow, plus loop latency
STACK_MARGIN = 400      # bytes: the budget of scripts/firmware_size.sh (2048 B of RAM, ~1120 B static)
FRAME_MAX_US = 5000     # frame end read -> first reply byte written


@pytest.fixture(scope="module")
def plan_run(avr_files, tmp_path_factory):
    """Run PLAN once on a fresh emulated uno; everything the tests look at."""
    emulator, elf = avr_files
    d = tmp_path_factory.mktemp("avr")
    fw = AvrEmulator(elf, emulator=emulator, speed="max", trace=d / "trace.txt", uart_log=d / "uart.txt")
    fw.start()
    try:
        with RobotLink.open(fw.port, timeout=2.0) as link:
            before = link.status()
            plan_id = link.send_plan(PLAN)
            end, events = link.wait_plan_end(plan_id, timeout=60)
            # The last release's unspool pulse ends 50 AVR ms after PLAN_DONE. Watch the trace,
            # not the board: a frame being handled would delay the executor (bench/avr_timing.py).
            deadline = time.monotonic() + 20
            while fw.read_trace()[-1][0] < end.time_ms + 45 and time.monotonic() < deadline:
                time.sleep(0.02)
            after = link.status()
            info = link.info
    finally:
        fw.stop()
    return {"info": info, "before": before, "after": after, "plan_id": plan_id, "end": end,
            "events": events, "trace": fw.read_trace(), "uart": fw.read_uart_log()}


def plan_states():
    return [s for gait, cycles in PLAN for _ in range(cycles) for s in STATES[gait]]


def test_the_emulated_board_is_the_uno_image(plan_run):
    info = plan_run["info"]
    assert info.board == "uno"
    assert info.clock_speed == 1
    assert info.library_hash == LIB.hash


def test_plan_runs_with_the_right_events(plan_run):
    pid = plan_run["plan_id"]
    expected = []
    for i, (gait, cycles) in enumerate(PLAN):
        for c in range(cycles):
            expected += [("STATE_ENTERED", i, c, s) for s in STATES[gait]]
            expected.append(("CYCLE_DONE", i, c, None))
        expected.append(("STEP_DONE", i, cycles - 1, None))
    got = [(e.kind, e.step_index, e.cycle_index, e.state if e.kind == "STATE_ENTERED" else None)
           for e in plan_run["events"] if e.plan_id == pid]
    assert got[:-1] == expected
    assert plan_run["end"].kind == "PLAN_DONE"


def test_pins_go_through_the_plan_states_and_end_released(plan_run):
    starts = state_starts(plan_run["trace"])
    released = [0] if plan_states()[-1] != 0 else []   # PLAN_DONE releases every limb
    assert [s for _, s in starts] == plan_states() + released
    last = {}
    for _, kind, args in plan_run["trace"]:
        if kind == "L":
            last[args[0]] = args[1]
    assert [last[i] for i in range(4)] == ["C"] * 4


def test_state_starts_are_k_times_450_ms_on_the_cycle_clock(plan_run):
    starts = state_starts(plan_run["trace"])
    errors = start_errors(starts, LIB.transition_ms)
    assert len(errors) >= 16
    assert max(abs(e) for e in errors) <= START_TOL_MS, ' '.join(f'{e:.3f}' for e in errors)
    # ... and each is just after its slot on the firmware's own schedule, T_0 + k x 450.
    reported = [e.time_ms for e in plan_run["events"] if e.kind == "STATE_ENTERED"]
    assert reported == [reported[0] + k * LIB.transition_ms for k in range(len(reported))]
    late = [t - r for (t, _), r in zip(starts, reported)]
    assert all(0 <= x <= LATE_MAX_MS for x in late), ' '.join(f'{x:.3f}' for x in late)


def test_unspool_pulses_last_50_ms(plan_run):
    pulses = unspool_pulses(plan_run["trace"])
    # every release in the plan is one pulse: count the limbs that go from curled to not
    states = [0] + plan_states() + [0]
    releases = sum(bin(a & ~b & 0xF).count("1") for a, b in zip(states, states[1:]))
    assert len(pulses) == releases
    lengths = [n for _, _, n in pulses]
    assert all(50.0 - LATE_MAX_MS <= n <= 50.0 + MILLIS_STEP_MS for n in lengths), \
        ' '.join(f'{n:.3f}' for n in lengths)


def test_stack_headroom_after_a_full_plan(plan_run):
    before, after = plan_run["before"].stack_free, plan_run["after"].stack_free
    assert after > STACK_MARGIN
    assert after <= before < 2048   # painted bytes only ever get used, and the uno has 2 KB


def test_frames_are_answered_within_a_few_ms(plan_run):
    handled = frame_handling(plan_run["uart"])
    # hello, status, plan, then the status polls: every one answered
    assert len(handled) >= 4
    us = [(b - a) * 1e6 / AVR_HZ for a, b, _ in handled]
    assert all(0 < x <= FRAME_MAX_US for x in us), us


def test_a_missing_image_names_the_file_and_the_build_command(tmp_path, avr_files):
    with pytest.raises(FirmwareNotFound, match=r"nothing\.elf.*pio run -e uno"):
        AvrEmulator(tmp_path / "nothing.elf", emulator=avr_files[0])


def test_a_file_that_is_no_avr_image_is_refused(tmp_path, avr_files):
    bad = tmp_path / "notes.elf"
    bad.write_text("not an ELF file\n")
    fw = AvrEmulator(bad, emulator=avr_files[0])
    with pytest.raises(LinkError, match=r"notes\.elf' is not a readable AVR ELF file"):
        fw.start()


def test_a_bad_speed_is_refused(avr_files):
    with pytest.raises(ValueError, match="speed must be a number > 0 or 'max'"):
        AvrEmulator(avr_files[1], emulator=avr_files[0], speed=0)


@pytest.mark.realtime   # a rate against the wall clock: make test-realtime
def test_paced_to_real_time_the_clock_follows_the_wall(avr_files):
    fw = AvrEmulator(avr_files[1], emulator=avr_files[0], speed=1)
    fw.start()
    try:
        with RobotLink.open(fw.port, timeout=2.0) as link:
            t0, w0 = link.status().time_ms, time.monotonic()
            time.sleep(1.0)
            t1, w1 = link.status().time_ms, time.monotonic()
    finally:
        fw.stop()
    rate = (t1 - t0) / ((w1 - w0) * 1000.0)
    # never faster than the wall; slower only if this machine cannot emulate 16 MHz in real time
    assert rate <= 1.03, rate
    assert rate >= 0.5, f"emulation ran at {rate:.2f} x real time (machine overloaded?)"


def test_trace_times_parse_as_sub_ms_floats():
    recs = parse_trace("# avr\n0.0000 L 0 C\n52.8666 S 2\n52.8666 L 2 F\n1.2.3 L 1 F\n")
    assert recs == [(0.0, "L", (0, "C")), (52.8666, "S", (2,)), (52.8666, "L", (2, "F"))]


def test_the_simulated_robot_reads_the_emulated_pins(plan_run):
    """The simulator's SimRobot takes its limb trace from the AVR's pins: one transition per
    state, at the pin times, and no extra ones from the few us between one limb's two pins."""
    from terresoro.sim.motion import TruthModel
    from terresoro.sim.robot import SimRobot

    robot = SimRobot(TruthModel(seed=0, noise=0.0), (10.0, 20.0, 0.0), transition_ms=LIB.transition_ms)
    robot.feed(plan_run["trace"])
    robot.flush()
    states = plan_states() + ([0] if plan_states()[-1] != 0 else [])
    assert [t.to_state for t in robot.history] == states
    assert [t.t0_ms for t in robot.history] == [t for t, _ in state_starts(plan_run["trace"])]
    assert robot.out_of_order == 0
