"""The lockstep clock (docs/simulator.md, "The clock"): the native firmware's time moves only when
the harness says so, every millisecond on the way is handled, and a simulated run is fixed by its
world, seed and options whatever else the machine is doing."""
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from terresoro.link import NativeFirmware, RobotLink
from terresoro.link.lockstep import LockstepError

from run_compare import without_wall_time

REPO = Path(__file__).resolve().parents[2]
TERRESORO = Path(sys.executable).with_name("terresoro")


@pytest.fixture
def lockstep_fw(tmp_path):
    fw = NativeFirmware(trace=tmp_path / "trace.txt", lockstep=True)
    fw.start()
    link = RobotLink.open(fw.port, library=None, first_seq=1)
    yield fw, link
    link.close()
    fw.stop()


def test_firmware_time_stands_still_until_the_harness_moves_it(lockstep_fw):
    fw, link = lockstep_fw
    t0 = link.status().time_ms
    time.sleep(0.2)                       # wall time passes; the board's must not
    assert link.status().time_ms == t0 == 0
    assert fw.clock.advance(1234)[0] == 1234
    assert link.status().time_ms == 1234
    assert fw.clock.advance(1000)[0] == 1234      # never backwards


def test_state_timing_is_exact_to_the_millisecond_against_the_schedule(lockstep_fw, tmp_path):
    fw, link = lockstep_fw
    fw.clock.advance(777)                          # the plan starts at an odd time
    info = link.info
    gait = info.gaits[1]                           # T1: states of its cycle from Info
    t_start = link.status().time_ms
    plan_id = link.send_plan([(gait.name, 3)])
    # Move the clock in steps that share nothing with the 450 ms transition.
    t = t_start
    while t < t_start + 3 * len(gait.states) * info.transition_ms + 1000:
        t, tx = fw.clock.advance(t + 37)
        link.wait_rx_bytes(0, 1.0)
    n = 3 * len(gait.states)
    # The schedule, independently: state k of the plan starts at t_start + k * transition_ms.
    expect = [t_start + k * info.transition_ms for k in range(n)]
    states = [t for t, kind, args in fw.read_trace() if kind == "S"]
    assert states[:n] == expect
    # The events carry the same times: STATE_ENTERED of the plan at every one of them.
    evs = []
    while (ev := link.next_event(timeout=0.5)) is not None:
        evs.append(ev)
        if ev.kind == "PLAN_DONE":
            break
    entered = [e.time_ms for e in evs if e.kind == "STATE_ENTERED" and e.plan_id == plan_id]
    assert entered == expect
    done = [e for e in evs if e.kind == "PLAN_DONE"]
    assert done and done[0].time_ms == t_start + n * info.transition_ms


def test_a_malformed_control_line_ends_the_program_and_the_host_is_told(tmp_path):
    fw = NativeFirmware(lockstep=True)
    fw.start()
    try:
        fw.clock.sock.sendall(b"ADVANCE soon\n")
        with pytest.raises(LockstepError, match="lockstep clock"):   # closed, or a broken pipe
            fw.clock.now()
        assert fw.proc.wait(timeout=5) == 0
        deadline = time.monotonic() + 5          # the drain thread copies the last of stderr
        while "bad lockstep" not in fw.stderr_tail and time.monotonic() < deadline:
            time.sleep(0.02)
        assert "bad lockstep control line 'ADVANCE soon'" in fw.stderr_tail
    finally:
        fw.stop()


def _burn_cpu():
    """Two busy processes (one per core of the CI machine): the runs below share the CPU."""
    code = "import time\nt = time.time() + 600\nwhile time.time() < t: pass\n"
    return [subprocess.Popen([sys.executable, "-c", code]) for _ in range(2)]


def test_same_seed_gives_the_same_log_and_summary_side_by_side_under_load(tmp_path):
    burners = _burn_cpu()
    try:
        runs = []
        for name in ("a", "b"):
            out = tmp_path / name
            # every 4 cycles a replan: the default loop would walk this short task on one plan
            cmd = [str(TERRESORO), "plan-and-send", "--world", "worlds/world2.yaml", "--sim",
                   "--seed", "7", "--camera-scale", "0.4", "--goal", "28", "36", "--out", str(out),
                   "--quiet", "--no-report", "--replan-every", "4"]
            runs.append((out, subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE,
                                               stderr=subprocess.PIPE)))
        for out, proc in runs:
            _, err = proc.communicate(timeout=600)
            assert proc.returncode in (0, 1), err.decode()
    finally:
        for b in burners:
            b.kill()
    (a, _), (b, _) = runs
    log_a = [json.loads(line) for line in (a / "log.jsonl").read_text().splitlines()]
    log_b = [json.loads(line) for line in (b / "log.jsonl").read_text().splitlines()]
    assert len(log_a) == len(log_b) > 100
    for i, (ra, rb) in enumerate(zip(log_a, log_b)):
        assert without_wall_time(ra) == without_wall_time(rb), f"log.jsonl line {i + 1} differs"
    sa = json.loads((a / "summary.json").read_text())
    sb = json.loads((b / "summary.json").read_text())
    assert sa["clock_mode"] == "lockstep"
    assert sa["replans"] >= 1 and sa["gait_cycles"] > 5       # a run with decisions in it
    assert without_wall_time(sa) == without_wall_time(sb)
    # the wall-time fields are there, and they are the only ones left out
    assert {"duration_wall_s", "realtime_factor"} <= set(sa)
    assert (a / "trace.txt").read_bytes() == (b / "trace.txt").read_bytes()


def test_time_passed_without_moving_the_board_gives_the_same_run(tmp_path, monkeypatch):
    """The native program tells its next deadline (AT's fourth word), so simulated time short
    of it passes without a round trip (sim/clock.py). The judge is the same run with the board
    moved to every frame's time, as if it never told: the log, summary and limb trace must be
    the same, with far fewer moves. The run replans every 4 cycles without stopping, so the
    host writes to a board that stands behind simulated time (it is brought there first)."""
    from terresoro.link.lockstep import LockstepClock
    from terresoro.loop import session
    moves = {}
    advance = LockstepClock.advance

    def counted(self, t_ms):
        moves[mode] = moves.get(mode, 0) + 1
        return advance(self, t_ms)

    monkeypatch.setattr(LockstepClock, "advance", counted)
    ask = LockstepClock._ask
    runs = {}
    for mode in ("told", "never told"):
        if mode == "never told":
            def untold(self, line):
                reply = ask(self, line)
                self.next_ms = None
                return reply
            monkeypatch.setattr(LockstepClock, "_ask", untold)
        out = tmp_path / mode.replace(" ", "_")
        summary = session.run(session.Options(
            world="worlds/world2.yaml", sim=True, seed=7, out=str(out), camera_scale=0.4,
            goal=(28.0, 36.0), replan_every=4, progress=False, report=False, mcap=False))
        runs[mode] = (out, summary)
    (a, sa), (b, sb) = runs["told"], runs["never told"]
    assert sa["replans"] >= 2 and sa["gait_cycles"] > 5
    log_a = [json.loads(line) for line in (a / "log.jsonl").read_text().splitlines()]
    log_b = [json.loads(line) for line in (b / "log.jsonl").read_text().splitlines()]
    assert len(log_a) == len(log_b) > 100
    for i, (ra, rb) in enumerate(zip(log_a, log_b)):
        assert without_wall_time(ra) == without_wall_time(rb), f"log.jsonl line {i + 1} differs"
    assert without_wall_time(sa) == without_wall_time(sb)
    assert (a / "trace.txt").read_bytes() == (b / "trace.txt").read_bytes()
    frames = sum(1 for r in log_a if r["type"] == "frame")
    assert moves["never told"] >= frames
    assert moves["told"] < 0.3 * frames
