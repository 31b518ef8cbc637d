"""The closed loop on the emulated uno: `plan-and-send --sim --avr [--realtime]`.

The flashed firmware image runs under simavr (terresoro.link.avr.AvrEmulator), the simulated
robot takes its limb trace from the emulated pins, and the camera frames go through the real
Localizer. By default the emulated board is on the harness's lockstep clock (its cycle counter
stepped to each frame's time); with --realtime it is paced to the wall (Info.clock_speed is 1).
The task is short (about 5 cm, a few gait cycles, 11.6 s simulated): the paced run takes about
10-15 s, the lockstep pair about as long side by side.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from terresoro.link.native import parse_trace
from terresoro.loop import session

from run_compare import without_wall_time

REPO = Path(__file__).resolve().parents[2]
TERRESORO = Path(sys.executable).with_name("terresoro")
TASK = ["--world", "worlds/world1.yaml", "--sim", "--avr", "--seed", "3", "--camera-scale", "0.4",
        "--goal", "20", "68", "--quiet", "--no-report"]


@pytest.mark.realtime   # its figures are the wall clock's: make test-realtime
def test_short_task_reaches_the_goal_on_the_emulated_uno_paced_to_real_time(avr_files, tmp_path):
    out = tmp_path / "avr"
    opts = session.Options(world="worlds/world1.yaml", sim=True, seed=3, out=str(out),
                           camera_scale=0.4, progress=False, report=False, goal=(20.0, 68.0),
                           avr=True, elf=str(avr_files[1]), realtime=True)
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


def test_lockstep_on_the_emulated_uno_same_seed_same_run_side_by_side(avr_files, tmp_path):
    """Two runs of the same task at once (each one the other's load): both reach the goal, and
    their logs, summaries and limb traces are the same but for the wall-time fields."""
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        cmd = [str(TERRESORO), "plan-and-send", *TASK, "--elf", str(avr_files[1]), "--out", str(out)]
        runs.append((out, subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)))
    for out, proc in runs:
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err.decode()
    (a, _), (b, _) = runs
    summary = json.loads((a / "summary.json").read_text())
    assert summary["reached"], summary["failure"]
    assert summary["collisions"] == 0 and summary["firmware"] == "avr"
    assert summary["clock_mode"] == "lockstep"
    assert summary["gait_cycles"] >= 3
    assert summary["lag_s_max"] == 0.0          # lockstep: the loop never sees a frame late
    assert summary["clock_resyncs"] == 0        # nothing to re-sync: the AVR's clock is the harness's
    assert without_wall_time(summary) == without_wall_time(json.loads((b / "summary.json").read_text()))
    log_a = [json.loads(line) for line in (a / "log.jsonl").read_text().splitlines()]
    log_b = [json.loads(line) for line in (b / "log.jsonl").read_text().splitlines()]
    assert len(log_a) == len(log_b)
    for ra, rb in zip(log_a, log_b):
        assert without_wall_time(ra) == without_wall_time(rb)
    trace_a = (a / "trace.txt").read_text()
    assert "avr atmega328p" in trace_a.splitlines()[0]
    assert trace_a == (b / "trace.txt").read_text()
