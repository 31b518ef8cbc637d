"""The closed loop on the emulated uno: `plan-and-send --sim --avr`.

The flashed firmware image runs under simavr (terresoro.link.avr.AvrEmulator, paced to real
time: Info.clock_speed is 1), the simulated robot takes its limb trace from the emulated pins,
and the camera frames go through the real Localizer. The task is short (about 5 cm, a few gait
cycles) because the emulated board runs at real time: it takes about 10-15 s.
"""
import json

from terresoro.link.native import parse_trace
from terresoro.loop import session


def test_short_task_reaches_the_goal_on_the_emulated_uno(avr_files, tmp_path):
    out = tmp_path / "avr"
    opts = session.Options(world="worlds/world1.yaml", sim=True, seed=3, out=str(out),
                           camera_scale=0.4, progress=False, report=False, goal=(20.0, 68.0),
                           avr=True, elf=str(avr_files[1]))
    summary = session.run(opts)
    assert summary["reached"], summary["failure"]
    assert summary["collisions"] == 0
    assert summary["firmware"] == "avr" and summary["speed"] == 1
    assert summary["gait_cycles"] >= 3
    # real time: the emulated board's clock is paced to the wall clock
    assert 0.5 < summary["realtime_factor"] < 1.1, summary["realtime_factor"]
    # the clock estimate was kept in step with the AVR's own clock, within a few frames
    assert summary["clock_resyncs"] >= 5
    assert summary["clock_correction_ms_max"] < 200.0, summary["clock_correction_ms_max"]
    assert summary["lag_s_max"] < 0.5
    # the limb trace is the emulated pins' (decimal ms from the cycle counter) and the robot moved
    trace_text = (out / "trace.txt").read_text()
    assert "avr atmega328p" in trace_text.splitlines()[0]
    curls = [r for r in parse_trace(trace_text) if r[1] == "L" and r[2][1] == "F"]
    assert len(curls) >= 3 * 2
    recs = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    cycles = [r for r in recs if r["type"] == "cycle"]
    assert cycles and all(r["measured"] is not None for r in cycles)
    assert json.loads((out / "summary.json").read_text())["reached"]
