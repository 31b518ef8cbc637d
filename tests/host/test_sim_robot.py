"""The simulated robot: state from the firmware's limb trace, motion from the truth model."""
import math

import numpy as np
import pytest

from terresoro import gaitlib, primitives, se2
from terresoro.link.native import parse_trace
from terresoro.localize.robot import load_robot
from terresoro.plan.world import load_world
from terresoro.sim.characterize import FirmwareRunner
from terresoro.sim.collision import CollisionChecker
from terresoro.sim.motion import TruthModel
from terresoro.sim.robot import SimRobot
from terresoro.sim.trace import TraceTail

# One T1 cycle (0010 -> 1110 -> 0000) after the start, as the native firmware writes it.
TRACE = """# terresoro limb trace v1
0 L 0 C
0 L 1 C
0 L 2 C
0 L 3 C
460 S 2
460 L 2 F
910 S 14
910 L 0 F
910 L 1 F
1360 S 0
1360 L 0 R
1360 L 1 R
1360 L 2 R
1410 L 0 C
1410 L 1 C
1410 L 2 C
"""


@pytest.fixture(scope="module")
def truth_mean():
    return TruthModel(seed=0, noise=0.0)


def test_states_follow_the_limb_outputs(truth_mean):
    robot = SimRobot(truth_mean, (10.0, 20.0, 0.0))
    robot.feed(parse_trace(TRACE))
    robot.flush()
    assert [(t.t0_ms, t.from_state, t.to_state) for t in robot.history] == [
        (460, 0, 2), (910, 2, 14), (1360, 14, 0)]
    # The R -> C change at 1410 is no change of curl state: no fourth transition.
    assert robot.state == 0
    assert robot.states_reported == [(460, 2), (910, 14), (1360, 0)]


def test_noise_free_motion_is_the_chain_of_edge_means(truth_mean):
    robot = SimRobot(truth_mean, (10.0, 20.0, 30.0))
    robot.feed(parse_trace(TRACE))
    end = robot.pose_at(1810)            # the last transition completes 450 ms after 1360
    expected = np.array([10.0, 20.0, math.radians(30.0)])
    for e in (primitives.edge_index(0, 2), primitives.edge_index(2, 14), primitives.edge_index(14, 0)):
        expected = se2.compose(expected, truth_mean.model.mean[e])
    assert np.allclose(end, expected, atol=1e-9)


def test_pose_is_interpolated_inside_a_transition(truth_mean):
    robot = SimRobot(truth_mean, (0.0, 0.0, 0.0))
    robot.feed(parse_trace(TRACE))
    robot.advance_to(460)
    d = truth_mean.model.mean[primitives.edge_index(0, 2)]
    assert np.allclose(robot.pose_at(460), [0, 0, 0])
    assert np.allclose(robot.pose_at(460 + 225), se2.compose([0, 0, 0], 0.5 * d))
    assert np.allclose(robot.pose_at(910), d)     # completed when the next state starts


def test_interrupted_transition_counts_whole(truth_mean):
    robot = SimRobot(truth_mean, (0.0, 0.0, 0.0))
    robot.feed(parse_trace("0 L 2 F\n100 L 2 C\n"))   # 0 -> 2, released after 100 ms
    robot.flush()
    d = truth_mean.model.mean[primitives.edge_index(0, 2)]
    assert robot.history[0].t1_ms == 100
    assert np.allclose(robot.history[1].start, d)


def test_draws_are_seeded_and_reproducible():
    recs = parse_trace(TRACE)
    ends = []
    for seed in (7, 7, 8):
        robot = SimRobot(TruthModel(seed=seed), (0.0, 0.0, 0.0))
        robot.feed(recs)
        ends.append(robot.pose_at(5000))
    assert np.array_equal(ends[0], ends[1])
    assert not np.allclose(ends[0], ends[2])


def test_trace_tail_keeps_partial_lines(tmp_path):
    p = tmp_path / "trace.txt"
    p.write_text("0 L 0 C\n460 S")
    tail = TraceTail(p)
    assert tail.read() == [(0, "L", (0, "C"))]
    with open(p, "a") as f:
        f.write(" 2\n460 L 2 F\n")
    assert tail.read() == [(460, "S", (2,)), (460, "L", (2, "F"))]
    assert tail.read() == []
    with open(p, "a") as f:                 # the file stays open between reads: still followed
        f.write("900 S 3\n")
    assert tail.read() == [(900, "S", (3,))]
    tail.close()


def test_trace_tail_waits_for_a_file_not_written_yet(tmp_path):
    tail = TraceTail(tmp_path / "trace.txt")
    assert tail.read() == []
    (tmp_path / "trace.txt").write_text("0 S 1\n")
    assert tail.read() == [(0, "S", (1,))]
    tail.close()


def test_collisions_use_the_raw_obstacles_and_the_body():
    world = load_world("worlds/world1.yaml")
    check = CollisionChecker(world, load_robot(None).body)
    assert not check.hits((20.0, 62.0, math.radians(90)), 0)        # the world's start
    # Hub 9 cm left of the first wall's face: an uncurled limb pointing at it reaches 11 cm.
    ys, xs = np.nonzero(world.obstacle_mask[:, :700])
    wall_left = (xs.min() + 0.5) * world.resolution_cm
    y_mid = world.size_cm[1] - (ys.mean() + 0.5) * world.resolution_cm
    assert check.hits((wall_left - 9.0, y_mid, 0.0), 0)
    # Curling the limb that points at the wall (limb 2 points to +x) keeps it clear.
    assert not check.hits((wall_left - 9.0, y_mid, 0.0), 0b0010)


@pytest.mark.parametrize("world_file", ["worlds/world1.yaml", "worlds/world3.yaml"])
def test_collision_shortcut_gives_the_answer_of_every_footprint_point(world_file):
    # hits() answers clear poses from a clearance map without placing the footprint; the judge
    # here is the footprint itself: any of its points on an obstacle pixel or off the image.
    world = load_world(world_file)
    check = CollisionChecker(world, load_robot(None).body)
    rng = np.random.default_rng(7)
    w, h = world.size_cm
    both = {True: 0, False: 0}
    for _ in range(3000):
        pose = (rng.uniform(-5, w + 5), rng.uniform(-5, h + 5), rng.uniform(-math.pi, math.pi))
        state = int(rng.integers(16))
        xy = check.points(pose, state)
        judge = bool(world.is_obstacle(xy[:, 0], xy[:, 1]).any())
        assert check.hits(pose, state) == judge, (pose, state)
        both[judge] += 1
    assert min(both.values()) > 300          # the sample holds plenty of hits and of misses


def test_characterization_through_the_real_firmware_measures_the_truth_model():
    lib = gaitlib.load_library(gaitlib.DEFAULT_LIBRARY)
    truth = TruthModel(seed=0, noise=0.0)
    runner = FirmwareRunner(truth, lib, speed=100)
    states = list(lib["T1"].states) * 3 + [lib["T1"].states[0]]
    poses = runner(states)
    assert poses.shape == (len(states), 3)
    per_cycle = se2.between(poses[0], poses[3])
    assert np.allclose(per_cycle, truth.mean_cycle(lib["T1"].states), atol=1e-9)


def test_collision_judge_sees_a_contact_between_two_frames():
    # A truth model in which state 0 -> 1 throws the robot 30 cm forward onto the first wall of
    # World 1 and 1 -> 0 throws it back: at 1 frame a second the frames at 0 and 1000 ms both
    # show it clear, the contact (550-1000 ms) lies between them. The judge looks at 30 Hz
    # whatever the frame rate; judged at the frame times only, it would see nothing.
    from terresoro.gaitlib import load_library
    from terresoro.sim.harness import SimRig

    world = load_world("worlds/world1.yaml")
    ys, xs = np.nonzero(world.obstacle_mask[:, :700])
    wall_left = (xs.min() + 0.5) * world.resolution_cm
    y_mid = world.size_cm[1] - (ys.mean() + 0.5) * world.resolution_cm
    motion = np.zeros((primitives.N_EDGES, 3))
    motion[primitives.edge_index(0, 1)] = (30.0, 0.0, 0.0)
    motion[primitives.edge_index(1, 0)] = (-30.0, 0.0, 0.0)
    table = primitives.PrimitivesTable(trial=np.ones(primitives.N_EDGES), edge=np.arange(primitives.N_EDGES),
                                       motion=motion, source="thrown")
    truth = TruthModel(primitives.learn(table), noise=0.0)
    start = (wall_left - 30.0, y_mid, 0.0)
    rig = SimRig(world, load_library(), load_robot(None), fps=1.0, start_pose=start)
    rig.robot = SimRobot(truth, start, transition_ms=450)
    rig.robot.feed([(0, "L", (3, "C")), (100, "L", (3, "F")), (550, "L", (3, "C")), (1000, "S", (0,))])
    rig.robot.advance_to(1000)
    checker = rig.collisions
    assert not checker.hits(rig.robot.pose_at(0), 0) and not checker.hits(rig.robot.pose_at(1000), 0)
    assert checker.hits(rig.robot.pose_at(700), rig.robot.state_at(700))      # the contact
    assert rig._collided_until(0.0, 0) is False
    assert rig._collided_until(1000.0, rig.robot.state_at(1000)) is True
