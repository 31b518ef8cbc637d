"""Faults through the closed loop, on the simulator (native firmware + simulated robot +
rendered camera through the real Localizer).

- the camera stops delivering frames mid-run (next_frame fails, as HardwareRig's does when its
  capture thread has nothing for 5 s): the robot is stopped (the firmware goes idle with every
  limb released, by the host's Stop) and the run reports it (summary failure names the camera).

The camera going dark or the markers being covered (frames keep coming, no pose) is the loop's
"lost" path, tested in test_loop_sim.py.
"""
import json

import pytest

from terresoro import gaitlib
from terresoro.link.messages import pb
from terresoro.localize.robot import load_robot
from terresoro.loop.closed_loop import ClosedLoop, LoopConfig
from terresoro.loop.runlog import RunLog
from terresoro.loop.session import REPO, SIM_LIBRARY, make_planners
from terresoro.plan.world import load_world
from terresoro.sim.harness import SimRig

SCALE = 0.4       # 768 x 432 frames, as test_loop_sim.py, to keep the suite fast


class StallingCameraRig(SimRig):
    """The simulator rig whose camera stops delivering frames at stall_s (firmware clock)."""

    def __init__(self, *args, stall_s: float, **kw):
        super().__init__(*args, **kw)
        self.stall_s = stall_s
        self.stalled_at_ms = None

    def next_frame(self):
        if self._k / self.fps >= self.stall_s:
            if self.stalled_at_ms is None:
                self.stalled_at_ms = self.fw_now_ms()
            raise RuntimeError("camera 0 delivers no frames")
        return super().next_frame()


@pytest.fixture
def sim():
    world = load_world(REPO / "worlds" / "world1.yaml")     # the paper's task: a long run
    library = gaitlib.load_library(SIM_LIBRARY)
    robot = load_robot(None)
    rigs = []

    def make(**kw):
        rig = StallingCameraRig(world, library, robot, seed=5, camera_scale=SCALE, **kw)
        rig.start()
        rigs.append(rig)
        return rig, world, library, robot
    yield make
    for rig in rigs:
        rig.close()


def test_camera_stops_delivering_frames_robot_stopped_and_run_reports_it(sim, tmp_path):
    rig, world, library, robot = sim(stall_s=0.0)
    rig.stall_s = rig._k / rig.fps + 8.0          # 8 s of firmware time into the run
    log = RunLog(str(tmp_path))
    loop = ClosedLoop(rig, world, library, robot, config=LoopConfig(), log=log,
                      planner=make_planners(world, library, 2.0))
    summary = loop.run()
    log.close()
    assert rig.stalled_at_ms is not None
    assert not summary["reached"]
    assert summary["failure"] and "camera" in summary["failure"], summary["failure"]
    assert summary["gait_cycles"] >= 1           # it was walking when the camera stopped
    failures = [r for r in log.records if r["type"] == "failure"]
    assert len(failures) == 1 and "camera" in failures[0]["reason"]
    # The robot is stopped: the firmware is idle, no limb is curled later than 200 ms of
    # firmware time after the stall (a running gait curls one at least every 900 ms, and the
    # check runs 1.3 s of firmware time later), and every limb ends released.
    rig.elapse(100.0)                             # past the 50 ms unspool pulses
    status = rig.link.status()
    assert status.run == pb.RUN_IDLE and status.queued == 0
    trace = rig.fw.read_trace()
    curls_after = [t for t, kind, args in trace
                   if kind == "L" and args[1] == "F" and t > rig.stalled_at_ms + 200]
    assert not curls_after, f"limbs still curled after the camera stopped: {curls_after[:5]}"
    last = {}
    for t, kind, args in trace:
        if kind == "L":
            last[args[0]] = args[1]
    assert set(last.values()) == {"C"}


def test_firmware_resets_mid_plan_loop_reconnects_replans_and_reaches_the_goal(tmp_path):
    """The board resets 6 s into a short world1 task (the rig kills the firmware process and
    boots a fresh one behind the same pty, as a rebooting board keeps its port). The loop must
    notice (BOOT), handshake again, replan from the measured pose and still reach the goal."""
    from terresoro.loop import session
    out = tmp_path / "reset"
    opts = session.Options(world="worlds/world1.yaml", sim=True, seed=3, out=str(out),
                           camera_scale=SCALE, progress=False, report=False,
                           goal=(22.0, 78.0), firmware_resets_s=[6.0])
    summary = session.run(opts)
    assert summary["reached"], summary["failure"]
    assert summary["collisions"] == 0
    assert summary["firmware_resets"] == 1
    assert summary["replan_reasons"].get("firmware_reset") == 1, summary["replan_reasons"]
    disk = json.loads((out / "summary.json").read_text())
    assert disk["firmware_resets"] == 1 and disk["reached"]
    recs = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    kinds = [r["type"] for r in recs]
    i_reset, i_again = kinds.index("firmware_reset"), kinds.index("reconnected")
    assert 6.0 <= recs[i_reset]["t"] < 8.0          # noticed within 2 s of the reset
    assert i_reset < i_again
    assert "restarted" in recs[i_reset]["reason"]      # the link's FirmwareReset, or the BOOT
    # the new plan starts from the pose measured after the reset, and the robot walks on
    replan = next(r for r in recs[i_again:] if r["type"] == "plan")
    assert replan["reason"] == "firmware_reset"
    assert any(r["type"] == "cycle" and r["plan_no"] == replan["plan_no"] for r in recs)
    # the gaits were running when it reset: cycles before and after
    assert any(r["type"] == "cycle" for r in recs[:i_reset])
    # the fresh boot wrote its own trace, next to the first
    assert (out / "trace.boot1.txt").exists()


def test_too_many_firmware_resets_end_the_run_clearly(tmp_path):
    from terresoro.loop import session
    opts = session.Options(world="worlds/world1.yaml", sim=True, seed=3, out=str(tmp_path / "r"),
                           camera_scale=SCALE, progress=False, report=False, goal=(22.0, 78.0),
                           firmware_resets_s=[4.0, 8.0], max_resets=1)
    summary = session.run(opts)
    assert not summary["reached"]
    assert summary["failure"] and "reset 2 times" in summary["failure"], summary["failure"]
    assert summary["firmware_resets"] == 2
