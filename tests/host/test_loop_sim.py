"""The closed loop end to end on the simulator: real firmware binary, simulated robot, rendered
camera frames through the real Localizer.

To keep the suite fast the camera renders at 0.4 of full HD (768x432, 3.8 px/cm) and each world's
task is shortened to a goal about 15-20 cm from the world's start (the full paper tasks are in
bench/loop_sim.py). Seeds are fixed.
"""
import json
import math

import pytest

from terresoro import gaitlib
from terresoro.localize.robot import load_robot
from terresoro.loop import session
from terresoro.loop.closed_loop import ClosedLoop
from terresoro.loop.runlog import RunLog
from terresoro.plan.world import load_world
from terresoro.sim.harness import CameraFault, SimRig

SCALE = 0.4
SHORT_GOALS = {"world1": (22.0, 78.0), "world2": (28.0, 36.0), "world3": (36.0, 84.0)}


def run(tmp_path, world="world1", **kw):
    opts = session.Options(world=f"worlds/{world}.yaml", sim=True, seed=kw.pop("seed", 3),
                           out=str(tmp_path / world), camera_scale=SCALE, progress=False,
                           goal=kw.pop("goal", SHORT_GOALS[world]), report=kw.pop("report", False), **kw)
    return session.run(opts), tmp_path / world


@pytest.mark.parametrize("world", ["world1", "world2", "world3"])
def test_reaches_the_goal_without_collision(tmp_path, world):
    summary, out = run(tmp_path, world, report=(world == "world1"), video=(world == "world2"))
    assert summary["reached"], summary["failure"]
    assert summary["collisions"] == 0
    assert summary["final_error_cm"] <= 3.0
    assert summary["gait_cycles"] > 5
    assert summary["clock_mode"] == "lockstep"
    disk = json.loads((out / "summary.json").read_text())
    assert disk["reached"] and disk["world"] == world
    types = {json.loads(line)["type"] for line in (out / "log.jsonl").read_text().splitlines()}
    assert {"frame", "plan", "cycle", "goal_reached"} <= types
    if world == "world1":
        assert (out / "report.png").stat().st_size > 10_000
    if world == "world2":
        assert (out / "video.mp4").stat().st_size > 10_000


def test_no_replan_when_the_error_never_passes_the_threshold(tmp_path):
    summary, _ = run(tmp_path, replan_threshold_cm=math.inf, replan_every=0)
    assert summary["reached"], summary["failure"]
    assert "threshold" not in summary["replan_reasons"]
    assert "every_n_cycles" not in summary["replan_reasons"]


def test_replans_when_the_error_passes_a_tiny_threshold(tmp_path):
    # The classic loop's trigger (the paper's): the uncertainty loop may replan on evidence first.
    summary, out = run(tmp_path, replan_threshold_cm=0.05, replan_every=0, goal=(13.0, 76.0),
                       loop="classic")
    assert summary["replan_reasons"].get("threshold", 0) >= 1, summary
    recs = [json.loads(l) for l in (out / "log.jsonl").read_text().splitlines()]
    # Every gait switch (error above 0.05 cm, as measured) is followed by a threshold replan
    # before anything else happens to the plan.
    decisions = [r for r in recs if r["type"] == "gait_switch" and not r["last_step"]
                 or r["type"] == "plan" and r["reason"] != "start"]
    switches = [i for i, r in enumerate(decisions) if r["type"] == "gait_switch"]
    assert switches
    for i in switches:
        assert decisions[i]["pos_err_cm"] > 0.05
        assert i + 1 < len(decisions) and decisions[i + 1]["type"] == "plan"
        assert decisions[i + 1]["reason"] == "threshold"


def test_replans_every_n_cycles(tmp_path):
    summary, _ = run(tmp_path, replan_threshold_cm=math.inf, replan_every=4)
    assert summary["reached"], summary["failure"]
    assert summary["replan_reasons"].get("every_n_cycles", 0) >= 2


def test_dark_camera_stops_the_robot_and_it_goes_on_when_seen_again(tmp_path):
    summary, out = run(tmp_path, faults=[CameraFault(4.0, 7.0, "dark")])
    recs = [json.loads(l) for l in (out / "log.jsonl").read_text().splitlines()]
    types = [r["type"] for r in recs]
    assert "lost" in types and "lost_stop" in types and "reacquired" in types
    stop_t = next(r["t"] for r in recs if r["type"] == "lost_stop")
    assert 4.0 <= stop_t <= 4.0 + 0.5 + 0.1
    assert any(r["type"] == "event" and r["kind"] == "STOPPED" and r["reason"] == "HOST" for r in recs)
    assert summary["lost_episodes"] == 1
    assert summary["reached"], summary["failure"]
    assert summary["replan_reasons"].get("reacquired") == 1


def test_robot_lost_for_good_fails_clearly(tmp_path):
    summary, _ = run(tmp_path, faults=[CameraFault(3.0, 60.0, "cover")], lost_timeout_s=2.0)
    assert not summary["reached"]
    assert "robot lost" in summary["failure"]


def test_firmware_dying_mid_run_is_a_clear_failure(tmp_path):
    world = load_world("worlds/world1.yaml").with_task(goal=SHORT_GOALS["world1"])
    library, robot = gaitlib.load_library(session.SIM_LIBRARY), load_robot(None)
    rig = SimRig(world, library, robot, seed=2, camera_scale=SCALE)
    rig.start()
    try:
        frames = {"n": 0}

        def kill_after_a_while(frame, est):
            frames["n"] += 1
            if frames["n"] == 90:
                rig.fw.kill()

        loop = ClosedLoop(rig, world, library, robot, log=RunLog(tmp_path), on_frame=kill_after_a_while,
                          planner=session.make_planners(world, library, 2.0))
        summary = loop.run()
    finally:
        rig.close()
    assert not summary["reached"]
    assert "link to the robot failed" in summary["failure"]
