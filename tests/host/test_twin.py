"""The hardware commands against the digital twin, at real time (docs/hardware.md).

One twin (`terresoro twin`, the CLI a lab runs: native firmware behind a pty, oblique camera with
a distorting lens served as MJPEG) serves the whole module. On it, as a lab would on day one:
`calibrate camera` from the chessboard the twin shows, `calibrate plane` from its reference
marks (found in the frame by a detector of this test's own), then `localize`, `world capture`
and `plan-and-send --port --camera URL --calibration`. The judges are the twin's truth (its
/truth, /marks and /camera endpoints and the world file it was started on), never the code under
test. Keep it short: the module takes about a minute and a half.
"""
from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

from terresoro.plan.world import load_world

REPO = Path(__file__).resolve().parents[2]
WORLD = REPO / "worlds" / "world1.yaml"
CLI = [str(Path(sys.executable).with_name("terresoro"))]   # the installed console script


def _cli(*args, timeout=120):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          cwd=REPO)


def _get(url, path):
    with urllib.request.urlopen(url + path, timeout=10) as r:
        return r.read()


def _frame(url):
    return cv2.imdecode(np.frombuffer(_get(url, "frame.jpg"), np.uint8), cv2.IMREAD_COLOR)


def _start_twin(*extra):
    proc = subprocess.Popen([*CLI, "twin", "--world", str(WORLD), *extra], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = {}
    t_end = time.monotonic() + 60
    while len(lines) < 2 and time.monotonic() < t_end:
        line = proc.stdout.readline()
        if not line:
            break
        key, _, value = line.strip().partition(" ")
        lines[key] = value
    if set(lines) != {"PORT", "CAMERA"}:
        proc.kill()
        pytest.fail(f"the twin did not announce PORT and CAMERA: {lines}; stderr {proc.stderr.read()}")
    return {"port": lines["PORT"], "url": lines["CAMERA"], "proc": proc}


def _stop_twin(t):
    t["proc"].send_signal(signal.SIGINT)
    try:
        t["proc"].wait(timeout=10)
    except subprocess.TimeoutExpired:
        t["proc"].kill()


@pytest.fixture(scope="module")
def twin(firmware_binary):
    # 1280x720: a cheaper camera than the default 1080p for a machine shared with other jobs.
    t = _start_twin("--seed", "3", "--camera-size", "1280x720")
    yield t
    _stop_twin(t)


def test_the_square_twin_needs_no_calibration(firmware_binary, tmp_path):
    t = _start_twin("--camera-pose", "square", "--fps", "10")
    try:
        r = _cli("info", "--port", t["port"])
        assert r.returncode == 0 and "library hash" in r.stdout, r.stdout + r.stderr
        world = load_world(WORLD)
        out = tmp_path / "p.csv"
        r = _cli("localize", "--camera", t["url"], "--px-per-cm", 1 / world.resolution_cm,
                 "--out", out, "--max-frames", "5")
        assert r.returncode == 0, r.stderr
        rows = [row for row in csv.DictReader(out.open()) if row["x_cm"]]
        assert rows and all(math.hypot(float(r_["x_cm"]) - world.start[0],
                                       float(r_["y_cm"]) - world.start[1]) < 0.3 for r_ in rows)
        assert json.loads(_get(t["url"], "camera"))["image_size"] == [world.width_px, world.height_px]
    finally:
        _stop_twin(t)


def _find_marks(image, expected_px):
    """Centroids of dark round blobs (the marks' black discs), paired with the nearest expected
    position (the pairing only: the positions themselves come from the image)."""
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    n, lab, stats, _ = cv2.connectedComponentsWithStats((grey < 70).astype(np.uint8))
    found = []
    for i in range(1, n):
        x, y, w, h, a = stats[i]
        if 30 < a < 3000 and 0.6 < w / h < 1.6 and a > 0.6 * w * h:
            patch = (255.0 - grey[y:y + h, x:x + w]) * (lab[y:y + h, x:x + w] == i)
            yy, xx = np.mgrid[y:y + h, x:x + w]
            found.append(((patch * xx).sum() / patch.sum(), (patch * yy).sum() / patch.sum()))
    found = np.array(found)
    out = []
    for e in expected_px:
        d = np.hypot(*(found - e).T)
        assert d.min() < 3.0, f"no mark found near {e}"
        out.append(found[d.argmin()])
    return np.array(out)


@pytest.fixture(scope="module")
def calibration(twin, tmp_path_factory):
    url = _get(twin["url"], "show?target=chessboard") and twin["url"]
    d = tmp_path_factory.mktemp("cal")
    r = _cli("calibrate", "camera", "--camera", url, "--board", "9x6", "--square-mm", "40",
             "--views", "12", "--out", d / "camera.yaml")
    assert r.returncode == 0, r.stderr
    _get(url, "show?target=marks")
    time.sleep(0.3)
    marks = json.loads(_get(url, "marks"))
    px = _find_marks(_frame(url), np.array(marks["image_px"]))
    _get(url, "show?target=none")
    pairs_px = [f"{u:.3f},{v:.3f}" for u, v in px]
    pairs_cm = [f"{x:g},{y:g}" for x, y in marks["world_cm"]]
    r = _cli("calibrate", "plane", "--image-points", *pairs_px, "--world-points", *pairs_cm,
             "--camera-calibration", d / "camera.yaml", "--camera", url, "--out", d / "cal.yaml")
    assert r.returncode == 0, r.stderr
    r2 = _cli("calibrate", "plane", "--image-points", *pairs_px, "--world-points", *pairs_cm,
              "--out", d / "plane_only.yaml")
    assert r2.returncode == 0, r2.stderr
    return {"full": d / "cal.yaml", "plane_only": d / "plane_only.yaml"}


def _map_through(cal_path, px):
    from terresoro.localize.plane import load_calibration
    cal = load_calibration(cal_path)
    if cal.camera is not None:
        px = cal.camera.undistort_points(px)
    return cal.plane.to_world(px)


def test_calibration_from_the_twins_targets_maps_the_floor_within_0_3_cm(twin, calibration):
    # Floor points all over where the robot's centre can be (the world's border is an obstacle:
    # 11 cm of body and a cell from it), projected into the frame by the twin's camera model.
    world = load_world(WORLD)
    w, h = world.size_cm
    grid = np.array([(x, y) for x in np.linspace(12, w - 12, 9) for y in np.linspace(12, h - 12, 6)])
    from terresoro.twin.optics import CameraView
    truth = json.loads(_get(twin["url"], "camera"))
    px = CameraView.from_dict(truth).project(grid)
    err = np.hypot(*(_map_through(calibration["full"], px) - grid).T)
    assert err.max() < 0.3, f"calibrated floor error up to {err.max():.3f} cm"
    # The lens matters: the marks' homography alone, without the intrinsics, is further off.
    err_plane = np.hypot(*(_map_through(calibration["plane_only"], px) - grid).T)
    assert err_plane.max() > 0.3


def test_localize_through_the_calibration_gives_the_twins_pose(twin, calibration, tmp_path):
    out = tmp_path / "poses.csv"
    r = _cli("localize", "--camera", twin["url"], "--calibration", calibration["full"],
             "--out", out, "--max-frames", "15")
    assert r.returncode == 0, r.stderr
    truth = json.loads(_get(twin["url"], "truth"))["pose"]
    rows = [row for row in csv.DictReader(out.open()) if row["x_cm"]]
    assert len(rows) >= 10
    heading_err = []
    for row in rows:
        assert math.hypot(float(row["x_cm"]) - truth[0], float(row["y_cm"]) - truth[1]) < 0.3
        heading_err.append(abs((float(row["theta_deg"]) - truth[2] + 180) % 360 - 180))
    # At 1280x720 the markers are 3 px in radius (5 px/cm): the heading, from markers 3-5 cm
    # apart, is good to a few degrees only (at the default 1920x1080: about half a degree).
    assert np.median(heading_err) < 3.0 and max(heading_err) < 5.0


def test_a_calibration_for_other_frames_is_refused_naming_both_sizes(twin, calibration, tmp_path):
    text = calibration["full"].read_text().replace("- 1280\n  - 720", "- 1920\n  - 1080")
    assert "1920" in text
    bad = tmp_path / "cal1080.yaml"
    bad.write_text(text)
    r = _cli("localize", "--camera", twin["url"], "--calibration", bad, "--out", tmp_path / "p.csv",
             "--max-frames", "2")
    assert r.returncode != 0
    assert "1280x720" in r.stderr and "1920x1080" in r.stderr


def test_world_capture_reproduces_the_twins_obstacles_within_1_cm(twin, calibration, tmp_path):
    world = load_world(WORLD)
    w, h = world.size_cm
    out = tmp_path / "mine.yaml"
    r = _cli("world", "capture", "--camera", twin["url"], "--calibration", calibration["full"],
             "--out", out, "--frames", "5", "--size-cm", f"{w},{h}")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "mine.preview.png").is_file()
    mine = load_world(out)
    assert mine.obstacle_mask.shape == world.obstacle_mask.shape
    res = world.resolution_cm
    # Symmetric boundary distance: every obstacle pixel of one map lies within 1 cm of an
    # obstacle pixel of the other.
    for a, b in ((mine.obstacle_mask, world.obstacle_mask), (world.obstacle_mask, mine.obstacle_mask)):
        dist_to_b = cv2.distanceTransform((~b).astype(np.uint8), cv2.DIST_L2, 5) * res
        assert dist_to_b[a].max() <= 1.0, f"{dist_to_b[a].max():.2f} cm off"
    assert math.hypot(mine.goal[0] - world.goal[0], mine.goal[1] - world.goal[1]) < 0.5
    truth = json.loads(_get(twin["url"], "truth"))["pose"]
    assert math.hypot(mine.start[0] - truth[0], mine.start[1] - truth[1]) < 0.3
    # Nothing of the target colour in view: one clear line, nothing written.
    colours = tmp_path / "colours.yaml"
    colours.write_text("target_hsv: {low: [100, 250, 250], high: [101, 255, 255]}\n")
    r = _cli("world", "capture", "--camera", twin["url"], "--calibration", calibration["full"],
             "--out", tmp_path / "none.yaml", "--frames", "1", "--colours", colours)
    assert r.returncode == 2 and "no target found" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "none.yaml").exists()


def test_plan_and_send_through_the_twin_reaches_a_near_goal(twin, calibration, tmp_path):
    goal = (20.0, 67.0)          # 5 cm ahead of world1's start
    r = _cli("plan-and-send", "--world", WORLD, "--port", twin["port"], "--camera", twin["url"],
             "--calibration", calibration["full"], "--gaits", REPO / "gaits" / "sim.json",
             "--goal", *goal, "--quiet", "--no-report", "--out", tmp_path / "run", timeout=90)
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["reached"] and summary["gait_cycles"] >= 1
    time.sleep(0.6)                                  # the release transition after the Stop
    truth = json.loads(_get(twin["url"], "truth"))
    assert truth["state"] == 0
    assert math.hypot(truth["pose"][0] - goal[0], truth["pose"][1] - goal[1]) < 3.0 + 0.3


def test_camera_missing_is_one_line_non_zero_and_the_robot_stopped(twin, calibration):
    t0 = json.loads(_get(twin["url"], "truth"))["t_capture"]
    r = _cli("plan-and-send", "--world", WORLD, "--port", twin["port"], "--camera",
             "http://127.0.0.1:9/", "--calibration", calibration["full"], "--quiet", timeout=60)
    assert r.returncode != 0
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    assert "http://127.0.0.1:9/" in r.stderr and "cannot open" in r.stderr
    kinds = [k for t, k in json.loads(_get(twin["url"], f"commands?since={t0}"))]
    assert "hello" in kinds and kinds[-1] == "stop"
    assert json.loads(_get(twin["url"], "truth"))["state"] == 0


def test_nothing_on_the_hardware_path_imports_the_twin():
    pkg = REPO / "host" / "terresoro"
    for f in pkg.rglob("*.py"):
        rel = f.relative_to(pkg)
        if rel.parts[0] == "twin" or rel == Path("cli/twin.py"):
            continue
        assert "terresoro.twin" not in f.read_text() and "from ..twin" not in f.read_text(), rel


def test_a_camera_lost_mid_run_stops_the_robot(twin, calibration, tmp_path):
    proc = subprocess.Popen([*CLI, "plan-and-send", "--world", str(WORLD), "--port", twin["port"],
                             "--camera", twin["url"], "--calibration", str(calibration["full"]),
                             "--gaits", str(REPO / "gaits" / "sim.json"), "--quiet", "--no-report",
                             "--out", str(tmp_path / "run")], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        t_end = time.monotonic() + 40
        while time.monotonic() < t_end:        # walking: a limb state change since the start
            time.sleep(0.5)
            if any(k == "plan" for _, k in json.loads(_get(twin["url"], "commands?since=0"))[-20:]):
                break
        time.sleep(3.0)
        moving_before = json.loads(_get(twin["url"], "transitions"))
        t_off = json.loads(_get(twin["url"], "fault?camera=off"))["t"]
        out, err = proc.communicate(timeout=40)
    finally:
        _get(twin["url"], "fault?camera=on")
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1 and "Traceback" not in err, err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert not summary["reached"] and "camera" in summary["failure"], summary["failure"]
    assert len(moving_before) >= 2                 # it was walking when the camera went
    kinds = [(t, k) for t, k in json.loads(_get(twin["url"], f"commands?since={t_off}"))]
    assert kinds and kinds[-1][1] == "stop"
    # Stopped: the limbs released and nothing changes any more.
    time.sleep(1.0)
    first = json.loads(_get(twin["url"], "truth"))
    time.sleep(1.5)
    later = json.loads(_get(twin["url"], "truth"))
    assert first["state"] == later["state"] == 0 and first["pose"] == later["pose"]
