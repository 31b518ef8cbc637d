"""TrackedRunner on the simulator rig: native firmware, simulated robot, rendered overhead camera,
the real localizer; the pose track is cut at the transition times the firmware reports."""
from pathlib import Path

import numpy as np
import pytest

from terresoro import se2
from terresoro.gaitlib import load_library
from terresoro.gaits.euler import euler_circuit, primitives_from_poses
from terresoro.gaits.tracked import TrackedRunner, TrackingError
from terresoro.localize.localizer import Localizer
from terresoro.localize.robot import load_robot
from terresoro.plan.world import load_world
from terresoro.sim.harness import SimRig

REPO = Path(__file__).resolve().parents[2]


def make_rig(faults=()):
    world = load_world(REPO / "worlds" / "open.yaml")
    w, h = world.size_cm
    return SimRig(world, load_library(), load_robot(), seed=5, speed=3, start_pose=(w / 2, h / 2, 0.0),
                  faults=faults)


@pytest.fixture
def rig(firmware_binary):
    rig = make_rig()
    rig.start()
    yield rig
    rig.close()


def test_cut_track_gives_the_simulated_robots_true_edge_motions(rig):
    runner = TrackedRunner(rig, Localizer(rig.robot_def, rig.px_per_cm))
    states = euler_circuit(seed=8, start=9)[:25]
    steps = []
    poses = runner(states, on_step=lambda done, total: steps.append((done, total)))
    assert poses.shape == (25, 3)
    assert steps[-1][1] == 25 and steps[-1][0] >= 24
    measured = primitives_from_poses(states, poses).motion
    # The simulator's truth: the robot started in state 0, so its first transition is 0 -> 9 and
    # edge k of the sequence is its transition k + 1.
    hist = rig.robot.history
    assert [h.to_state for h in hist[1:25]] == states[1:]
    truth = np.array([h.delta for h in hist[1:25]])
    err = measured - truth
    err[:, 2] = se2.wrap_angle(err[:, 2])
    # Tolerance: the localizer's per-pose error on rendered frames is ~0.05 cm and ~0.3 deg
    # (docs/localization.md); an edge's motion differences two poses.
    assert np.sqrt((err[:, :2] ** 2).mean()) < 0.15
    assert np.degrees(np.sqrt((err[:, 2] ** 2).mean())) < 1.0
    assert runner.lost_frames == 0


def test_a_cut_inside_a_camera_outage_is_refused(firmware_binary):
    from terresoro.sim.harness import CameraFault
    rig = make_rig(faults=[CameraFault(1.0, 2.5, "cover")])   # markers hidden from 1.0 to 2.5 s
    rig.start()
    try:
        runner = TrackedRunner(rig, Localizer(rig.robot_def, rig.px_per_cm))
        with pytest.raises(TrackingError, match="not tracked around the start of transition"):
            runner(euler_circuit(seed=8, start=9)[:10])
        assert runner.lost_frames > 30
    finally:
        rig.close()
