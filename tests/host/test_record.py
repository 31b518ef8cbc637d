"""run.mcap of a run and `terresoro report` (terresoro.record, loop.report).

A short simulated run (world1, the goal 16 cm from the start, camera at 0.4 scale) is kept for
the module; its MCAP is read back with the mcap library (tests/host/mcap_read.py) and checked
against the run's own log.jsonl, which RunLog writes on a separate path.
"""
import json
import math
import shutil

import cv2
import numpy as np
import pytest

from mcap_read import read_mcap
from terresoro.cli import main
from terresoro.loop import session
from terresoro.loop.runlog import RunLog
from terresoro.plan.world import load_world
from terresoro.record import RunRecorder, Sink
from terresoro.record.geometry import mask_boxes

WORLD = "worlds/world1.yaml"
GOAL = (22.0, 78.0)
SCALE = 0.4

# topic -> schema (name) every run of the loop in simulation has
CHANNELS = {
    "/camera/image": "foxglove.CompressedImage",
    "/camera/markers": "foxglove.ImageAnnotations",
    "/robot/pose": "foxglove.PoseInFrame",
    "/robot/pose_true": "foxglove.PoseInFrame",
    "/robot/pose_predicted": "foxglove.PoseInFrame",
    "/tf": "foxglove.FrameTransforms",
    "/world/scene": "foxglove.SceneUpdate",
    "/plan/scene": "foxglove.SceneUpdate",
    "/plan/poses": "foxglove.PosesInFrame",
    "/events": "foxglove.Log",
    "/loop/state": "terresoro.LoopState",
    "/log/plan": "terresoro.log.plan",
    "/log/cycle": "terresoro.log.cycle",
    "/log/event": "terresoro.log.event",
    "/log/gait_switch": "terresoro.log.gait_switch",
    "/log/goal_reached": "terresoro.log.goal_reached",
    "/log/summary": "terresoro.log.summary",
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mcap") / "run"
    opts = session.Options(world=WORLD, sim=True, seed=3, out=str(out), camera_scale=SCALE,
                           progress=False, goal=GOAL, report=True)
    summary = session.run(opts)
    assert summary["reached"], summary["failure"]
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    return out, summary, log, read_mcap(out / "run.mcap")


def yaw_deg(q) -> float:
    return math.degrees(2.0 * math.atan2(q.z, q.w))


def test_every_channel_with_its_schema(run):
    _, _, _, msgs = run
    assert {t: msgs[t][0].schema for t in CHANNELS if t in msgs} == CHANNELS
    for topic, ms in msgs.items():
        enc = {m.encoding for m in ms}
        assert enc == ({"json"} if topic.startswith(("/log/", "/loop/")) else {"protobuf"}), topic


def test_message_counts_match_the_run(run):
    _, summary, log, msgs = run
    frames = [r for r in log if r["type"] == "frame"]
    plans = [r for r in log if r["type"] == "plan"]
    cycles = [r for r in log if r["type"] == "cycle"]
    assert len(msgs["/robot/pose"]) == sum(1 for f in frames if f.get("pose"))
    assert len(msgs["/robot/pose_true"]) == sum(1 for f in frames if f.get("truth")) == len(frames)
    assert len(msgs["/tf"]) == len(msgs["/loop/state"]) == len(frames)
    assert len(msgs["/plan/scene"]) == len(msgs["/plan/poses"]) == len(plans) == summary["plans"] >= 1
    assert len(msgs["/log/cycle"]) == len(cycles)
    assert len(msgs["/robot/pose_predicted"]) == sum(1 for c in cycles if c.get("expected"))
    assert len(msgs["/world/scene"]) == 1
    # The camera at the simulator's default 5 Hz of simulated time: one image in each 0.2 s
    # that had a frame (the rig drops stale frames after planning), never two closer than that.
    step = 1.0 / session.SIM_CAMERA_HZ
    t0 = frames[0]["t"]
    bins = {math.floor((f["t"] - t0) / step + 1e-6) for f in frames}
    cam_t = np.array([m.log_time for m in msgs["/camera/image"]]) / 1e9
    assert abs(len(cam_t) - len(bins)) <= 2, (len(cam_t), len(bins))
    assert np.diff(cam_t).min() >= step - 1e-3
    assert len(cam_t) == summary["mcap_camera_frames"] == len(msgs["/camera/markers"])
    assert summary["mcap_camera_dropped"] == 0      # on the lockstep clock the loop waits for the JPEGs


def test_times_are_the_runs_simulated_time(run):
    _, summary, log, msgs = run
    frame_ns = [round(r["t"] * 1e9) for r in log if r["type"] == "frame"]
    got = [m.log_time for m in msgs["/tf"]]
    assert np.allclose(got, frame_ns, atol=1e5)     # the log rounds times to 0.1 ms
    for m in msgs["/robot/pose"][:50]:
        ts = m.decoded.timestamp
        assert ts.seconds * 10**9 + ts.nanos == m.log_time
    # simulated time starts near zero (not the wall clock's epoch) and spans the run
    assert 0 <= got[0] < 1e9
    assert abs((got[-1] - got[0]) / 1e9 - summary["duration_s"]) < 0.5


def test_poses_are_the_logged_ones_in_metres(run):
    _, _, log, msgs = run
    frames = [r for r in log if r["type"] == "frame" and r.get("pose")]
    for f, m in list(zip(frames, msgs["/robot/pose"]))[::37]:
        p = m.decoded.pose
        assert m.decoded.frame_id == "world"
        assert p.position.x * 100 == pytest.approx(f["pose"][0], abs=1e-6)
        assert p.position.y * 100 == pytest.approx(f["pose"][1], abs=1e-6)
        assert (yaw_deg(p.orientation) - f["pose"][2] + 180) % 360 - 180 == pytest.approx(0, abs=1e-6)
    tf = msgs["/tf"][len(msgs["/tf"]) // 2].decoded.transforms
    assert {t.child_frame_id for t in tf} == {"robot", "robot_true"}
    assert {t.parent_frame_id for t in tf} == {"world"}


def test_camera_frame_decodes_to_an_image(run):
    _, _, _, msgs = run
    m = msgs["/camera/image"][len(msgs["/camera/image"]) // 2].decoded
    assert m.format == "jpeg"
    img = cv2.imdecode(np.frombuffer(m.data, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape == (round(1080 * SCALE), round(1920 * SCALE), 3)
    assert img.std() > 5     # a rendered floor with the robot, not a blank frame


def test_plans_and_the_abandoned_ones_are_lines_in_the_scene(run):
    _, _, log, msgs = run
    plans = [r for r in log if r["type"] == "plan"]
    first = msgs["/plan/scene"][0].decoded
    current = {e.id: e for e in first.entities}["plan/current"]
    pts = [(p.x * 100, p.y * 100) for p in current.lines[0].points]
    assert np.allclose(pts, plans[0]["path"], atol=1e-4)
    for k, m in enumerate(msgs["/plan/scene"][1:], start=1):
        ids = {e.id for e in m.decoded.entities}
        assert {"plan/current", f"plan/{plans[k - 1]['plan_no']}"} <= ids
    poses = msgs["/plan/poses"][0].decoded.poses
    assert len(poses) == len(plans[0]["poses"])


def test_world_scene_obstacles_goal_and_margins(run):
    _, _, _, msgs = run
    scene = {e.id: e for e in msgs["/world/scene"][0].decoded.entities}
    world = load_world(WORLD)
    boxes = np.array([[c.pose.position.x - c.size.x / 2, c.pose.position.y - c.size.y / 2,
                       c.pose.position.x + c.size.x / 2, c.pose.position.y + c.size.y / 2]
                      for c in scene["world/obstacles"].cubes]) * 100

    def inside(x, y):
        return bool(np.any((boxes[:, 0] <= x) & (x <= boxes[:, 2]) & (boxes[:, 1] <= y) & (y <= boxes[:, 3])))
    # the judge: the world image itself. Every obstacle pixel lies in a box; points 2 cm from
    # every obstacle pixel lie in none.
    v, u = np.nonzero(world.obstacle_mask)
    xs, ys = world.px_to_world(u, v)
    rng = np.random.default_rng(0)
    for i in rng.choice(len(xs), 300, replace=False):
        assert inside(xs[i], ys[i])
    w, h = world.size_cm
    free = 0
    for x, y in rng.uniform((0, 0), (w, h), size=(400, 2)):
        d = np.min(np.hypot(xs - x, ys - y))
        if d > 2.0:
            free += 1
            assert not inside(x, y)
    assert free > 100
    goal = scene["world/goal"].cylinders[0].pose.position
    assert (goal.x * 100, goal.y * 100) == pytest.approx(GOAL, abs=1e-6)
    # The default (uncertainty) loop plans in the world's own c-space: its outline, no margins.
    assert [i for i in scene if i.startswith("world/outline/")] == ["world/outline/world c-space"]
    assert {"robot/body", "robot_true/body"} <= set(scene)


def test_the_classic_loops_scene_outlines_its_largest_margin_and_the_world_c_space():
    from terresoro.gaitlib import load_library
    from terresoro.loop.scene import run_scene
    world = load_world(WORLD)
    planners = session.make_planners(world, load_library(session.SIM_LIBRARY), 2.0)
    outlines = run_scene(world, planners).outlines_cm
    assert list(outlines) == ["planning margin +2 cm", "world c-space"]
    # the judge: the world image. The margin's border lies 2 cm farther from the obstacle pixels
    # than the c-space's (within a planner cell); the 10th percentile leaves out the stretches
    # along the world's edges, which are far from every obstacle pixel.
    v, u = np.nonzero(world.obstacle_mask)
    xs, ys = world.px_to_world(u, v)
    near = {k: np.percentile([np.min(np.hypot(xs - x, ys - y)) for x, y in np.vstack(p)[::5]], 10)
            for k, p in outlines.items()}
    cell = world.planner["cell_cm"]
    assert near["planning margin +2 cm"] - near["world c-space"] == pytest.approx(2.0, abs=cell)


def test_events_and_loop_numbers(run):
    _, _, log, msgs = run
    texts = [m.decoded.message for m in msgs["/events"]]
    assert any(t.startswith("plan #1 (start)") for t in texts)
    assert any(t.startswith("goal reached") for t in texts)
    n_ev = sum(1 for r in log if r["type"] == "event")
    assert sum(1 for m in msgs["/events"] if m.decoded.name == "firmware") == n_ev
    errs = [m.decoded["pos_err_cm"] for m in msgs["/log/cycle"] if "pos_err_cm" in m.decoded]
    assert errs == [r["pos_err_cm"] for r in log if r["type"] == "cycle" and "pos_err_cm" in r]
    state = [m.decoded for m in msgs["/loop/state"]]
    assert all(s["clearance_cm"] > 0 for s in state if "clearance_cm" in s)
    # the localizer's error against the truth, per frame: below a centimetre on this run
    loc = [s["localization_err_cm"] for s in state if "localization_err_cm" in s]
    assert len(loc) > 100 and np.median(loc) < 1.0


def test_report_is_remade_from_the_kept_folder(run, tmp_path, capsys):
    out, _, _, _ = run
    kept = tmp_path / "kept"
    shutil.copytree(out, kept)
    original = cv2.imread(str(kept / "report.png"))
    (kept / "report.png").unlink()
    assert main(["report", str(kept)]) == 0
    again = cv2.imread(str(kept / "report.png"))
    assert again is not None and again.shape == original.shape
    assert np.array_equal(again, original)


def test_report_of_a_folder_without_a_log_is_one_line(tmp_path, capsys):
    (tmp_path / "summary.json").write_text("{}")
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "log.jsonl" in err
    assert not (tmp_path / "report.png").exists()


# ---- the recorder alone: records the loop does not write (yet) ------------------------------
def _record(tmp_path, records):
    sink = Sink(tmp_path / "r.mcap")
    rec = RunRecorder(sink)
    for r in records:
        rec.on_record(r)
    rec.close()
    return read_mcap(tmp_path / "r.mcap")


def test_unknown_kinds_and_missing_fields_are_kept_not_fatal(tmp_path):
    msgs = _record(tmp_path, [
        {"type": "mystery", "t": 1.5, "x": [1, 2], "note": "new"},
        {"type": "frame", "t": 2.0},                        # no pose, no truth
        {"type": "plan", "t": 2.1},                         # no path, poses, steps
        {"type": "cycle", "t": 2.2, "expected": [1, 2]},    # a pose without heading
        {"type": "event"},                                  # no time at all
    ])
    assert msgs["/log/mystery"][0].decoded["note"] == "new"
    assert msgs["/log/mystery"][0].log_time == 1_500_000_000
    assert "/robot/pose" not in msgs and "/robot/pose_predicted" not in msgs
    assert len(msgs["/plan/scene"]) == 1 and len(msgs["/loop/state"]) == 1
    assert msgs["/log/event"][0].log_time == 2_200_000_000     # the last time seen


def _mahalanobis2(points_cm, centre, cov):
    d = np.asarray(points_cm) - np.asarray(centre)
    return np.einsum("ni,ij,nj->n", d, np.linalg.inv(np.asarray(cov)[:2, :2]), d)


def test_covariances_become_two_sigma_ellipses(tmp_path):
    cov_a = [[4.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 9.0]]
    cov_b = [[1.0, 0.0], [0.0, 0.25]]
    plan = {"type": "plan", "t": 1.0, "plan_no": 1, "path": [[0, 0], [5, 0], [5, 5]],
            "poses": [[0, 1, 5.0, 0.0, 0.0], [1, 1, 5.0, 5.0, 90.0]], "cov": [cov_a, cov_b]}
    msgs = _record(tmp_path, [plan, {"type": "plan", "t": 2.0, "plan_no": 2, "path": [[5, 5], [6, 6]],
                                     "poses": [[0, 1, 6.0, 6.0, 45.0]]},
                              {"type": "cycle", "t": 3.0, "plan_no": 2, "expected": [6.0, 6.0, 45.0],
                               "expected_cov": cov_b}])
    first = {e.id: e for e in msgs["/plan/scene"][0].decoded.entities}
    lines = first["plan/spread"].lines
    assert len(lines) == 2
    for line, (x, y), cov in zip(lines, [(5.0, 0.0), (5.0, 5.0)], [cov_a, cov_b]):
        pts = [(p.x * 100, p.y * 100) for p in line.points]
        assert np.allclose(_mahalanobis2(pts, (x, y), cov), 4.0, atol=1e-6)
    second = msgs["/plan/scene"][1].decoded
    assert "plan/spread" in {d.id for d in second.deletions}      # the new plan has none
    spread = msgs["/robot/spread"][0].decoded.entities[0].lines[0]
    pts = [(p.x * 100, p.y * 100) for p in spread.points]
    assert np.allclose(_mahalanobis2(pts, (6.0, 6.0), cov_b), 4.0, atol=1e-6)


def test_mask_boxes_cover_the_mask_exactly():
    rng = np.random.default_rng(1)
    for _ in range(20):
        mask = rng.random((23, 31)) < 0.3
        mask[5:15, 4:20] = True
        boxes = mask_boxes(mask, (10.0, -5.0), 0.5)
        back = np.zeros_like(mask)
        for x0, y0, x1, y1 in boxes:
            ix0, ix1 = round((x0 - 10.0) / 0.5), round((x1 - 10.0) / 0.5)
            iy0, iy1 = round((y0 + 5.0) / 0.5), round((y1 + 5.0) / 0.5)
            assert not back[iy0:iy1, ix0:ix1].any()       # no overlaps
            back[iy0:iy1, ix0:ix1] = True
        assert np.array_equal(back, mask)


def test_a_failing_listener_is_dropped_and_the_log_goes_on(tmp_path):
    log = RunLog(tmp_path)
    seen = []

    def bad(rec):
        raise RuntimeError("boom")
    log.listeners += [bad, seen.append]
    log.write("a", 1.0)
    log.write("b", 2.0)
    log.close()
    types = [json.loads(line)["type"] for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert types == ["a", "listener_failed", "b"]
    assert [r["type"] for r in seen] == ["a", "b"]


def _layout_topics(node, out):
    if isinstance(node, dict):
        for k, v in node.items():
            if k.startswith("/"):
                out.add(k)
            if k in ("imageTopic", "topicToRender") and isinstance(v, str):
                out.add(v)
            if k == "value" and isinstance(v, str) and v.startswith("/"):
                out.add(v.split(".")[0])
            _layout_topics(v, out)
    elif isinstance(node, list):
        for v in node:
            _layout_topics(v, out)
    return out


def test_the_shipped_layout_is_current_and_names_the_runs_channels(run):
    from terresoro.loop.session import REPO
    from terresoro.record.layout import layout_json
    shipped = (REPO / "docs" / "foxglove-layout.json").read_text()
    assert shipped == layout_json(), "regenerate: python -m terresoro.record.layout > docs/foxglove-layout.json"
    topics = _layout_topics(json.loads(shipped), set())
    # /robot/spread only comes with covariances (not in this loop's records yet)
    assert topics - {"/robot/spread"} <= set(run[3]), sorted(topics - set(run[3]))
    assert {"/camera/image", "/world/scene", "/plan/scene", "/log/cycle"} <= topics


def test_a_plans_covariances_with_one_for_the_start_are_drawn_per_pose(tmp_path):
    cov = [[1.0, 0.0], [0.0, 1.0]]
    msgs = _record(tmp_path, [{"type": "plan", "t": 0.5, "plan_no": 1, "path": [[0, 0], [1, 0]],
                               "poses": [[0, 1, 1.0, 0.0, 0.0]], "pose_cov": [cov, [[4.0, 0], [0, 4.0]]]},
                              {"type": "cycle", "t": 1.0, "expected": [1.0, 0.0, 0.0], "pred_cov": cov}])
    spread = {e.id: e for e in msgs["/plan/scene"][0].decoded.entities}["plan/spread"]
    pts = [(p.x * 100, p.y * 100) for p in spread.lines[0].points]
    assert np.allclose(_mahalanobis2(pts, (1.0, 0.0), [[4.0, 0], [0, 4.0]]), 4.0)   # the pose's, not the start's
    assert len(msgs["/robot/spread"]) == 1


def test_wide_frames_are_written_scaled_with_their_markers(tmp_path):
    sink = Sink(tmp_path / "r.mcap")
    rec = RunRecorder(sink, camera_max_width=200)
    img = np.zeros((300, 400, 3), np.uint8)
    cv2.circle(img, (100, 60), 10, (255, 255, 255), -1)
    rec.on_frame(1.0, img, np.array([[100.0, 60.0], [np.nan, np.nan]]))
    rec.on_frame(2.0, img[:, :150], None)          # narrow enough: as it is
    rec.close()
    msgs = read_mcap(tmp_path / "r.mcap")
    small = cv2.imdecode(np.frombuffer(msgs["/camera/image"][0].decoded.data, np.uint8), cv2.IMREAD_COLOR)
    assert small.shape == (150, 200, 3)
    v, u = np.nonzero(small[..., 0] > 128)
    assert abs(u.mean() - 50) <= 1 and abs(v.mean() - 30) <= 1      # the disc's centre, halved
    circles = msgs["/camera/markers"][0].decoded.circles
    assert len(circles) == 1 and (circles[0].position.x, circles[0].position.y) == (50.0, 30.0)
    same = cv2.imdecode(np.frombuffer(msgs["/camera/image"][1].decoded.data, np.uint8), cv2.IMREAD_COLOR)
    assert same.shape == (300, 150, 3)


def test_fields_of_an_unknown_shape_skip_that_record_only(tmp_path):
    msgs = _record(tmp_path, [
        {"type": "plan", "t": 1.0, "plan_no": 1, "steps": [{"gait": "T1"}], "path": ["a", "b"],
         "poses": [{"x": 1}]},
        {"type": "frame", "t": 1.1, "pose": {"x_cm": 1.0}},          # a dict: no pose drawn
        {"type": "frame", "t": 1.2, "pose": [1.0, 2.0, 30.0]},
    ])
    warnings = [m.decoded.message for m in msgs["/events"] if m.decoded.name == "recorder"]
    assert len(warnings) == 1 and warnings[0].startswith("plan record not drawn")
    assert msgs["/log/plan"][0].decoded["steps"] == [{"gait": "T1"}]       # still mirrored
    assert len(msgs["/robot/pose"]) == 1 and len(msgs["/loop/state"]) == 2


def test_infinite_numbers_are_null_in_json(tmp_path):
    sink = Sink(tmp_path / "r.mcap")
    rec = RunRecorder(sink)
    rec.on_record({"type": "mystery", "t": 0.0, "x": float("inf")})
    rec.on_summary({"config": {"replan_threshold_cm": float("inf")}, "n": float("nan")})
    rec.close()
    msgs = read_mcap(tmp_path / "r.mcap")
    assert msgs["/log/summary"][0].decoded == {"config": {"replan_threshold_cm": None}, "n": None}
    assert msgs["/log/mystery"][0].decoded["x"] is None
