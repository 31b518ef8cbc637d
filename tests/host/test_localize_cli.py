"""`terresoro localize` and `terresoro calibrate ...` end to end on rendered frames."""
import csv
import math

import cv2
import numpy as np
import pytest
from clips import write_mjpg

from terresoro.cli import main
from terresoro.localize import ScaleMapping, load_robot
from terresoro.localize.arun import transform_points
from terresoro.sim.camera import OverheadCamera

S, W, H = 4.7, 640, 480
ROBOT = load_robot()


def truth_at(k):
    return (40.0 + 0.4 * k, 50.0 - 0.2 * k, 30.0 + 1.5 * k)


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    folder = tmp_path_factory.mktemp("frames")
    cam = OverheadCamera(ROBOT, px_per_cm=S, size=(W, H), seed=8)
    for k in range(12):
        occlude = (1, 2, 3) if k in (6, 7) else ()       # frames 6, 7: only one marker left
        cv2.imwrite(str(folder / f"frame_{k:04d}.png"), cam.render(truth_at(k), tether=False,
                                                                   occlude=occlude))
    return folder


def read_rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def check_rows(rows, min_visible=4):
    assert list(rows[0]) == ["frame", "t_s", "x_cm", "y_cm", "theta_deg", "markers_visible", "status"]
    assert [r["status"] for r in rows] == (["reacquired"] + ["tracking"] * 5 + ["lost"] * 2
                                           + ["reacquired"] + ["tracking"] * 3)
    for r in rows:
        k = int(r["frame"])
        assert float(r["t_s"]) == pytest.approx(k / 10.0)
        if r["status"] == "lost":
            assert r["x_cm"] == "" and r["markers_visible"] == "0"
            continue
        x, y, th = truth_at(k)
        assert math.hypot(float(r["x_cm"]) - x, float(r["y_cm"]) - y) < 0.3
        assert abs((float(r["theta_deg"]) - th + 180) % 360 - 180) < 1.5
        assert min_visible <= int(r["markers_visible"]) <= 4


def test_localize_frames_folder_to_csv_and_preview(frames, tmp_path, capsys):
    out, preview = tmp_path / "poses.csv", tmp_path / "preview.mp4"
    assert main(["localize", "--frames", str(frames), "--px-per-cm", str(S), "--fps", "10",
                 "--out", str(out), "--preview", str(preview)]) == 0
    check_rows(read_rows(out))
    assert "12 frames: 8 tracking, 2 reacquired, 2 lost" in capsys.readouterr().out
    cap = cv2.VideoCapture(str(preview))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 12


def test_localize_a_video_file(frames, tmp_path, capsys):
    """The same frames through a lossy MJPG video: compression shifts colours a little. At
    4.7 px/cm a marker is a 2.8 px disc, and after MJPG about 1 % of marker blobs fall under the
    segmenter's area gate (7 of 720 over 15 camera seeds), so a frame may fit on three markers,
    the fourth rebuilt; the pose must still be as exact."""
    video = tmp_path / "run.avi"
    write_mjpg(video, (cv2.imread(str(f)) for f in sorted(frames.iterdir())), fps=10.0)
    out = tmp_path / "poses.csv"
    assert main(["localize", "--video", str(video), "--px-per-cm", str(S), "--out", str(out)]) == 0
    check_rows(read_rows(out), min_visible=3)


def test_calibrate_plane_then_localize_with_the_file(frames, tmp_path, capsys):
    m = ScaleMapping(S, H)
    world = [(10.0, 10.0), (120.0, 12.0), (125.0, 95.0), (8.0, 90.0)]
    img = m.to_pixels(world)
    cal = tmp_path / "cal.yaml"
    args = ["calibrate", "plane", "--out", str(cal), "--image-points"]
    args += [f"{u},{v}" for u, v in img] + ["--world-points"] + [f"{x},{y}" for x, y in world]
    assert main(args) == 0
    assert "px/cm" in capsys.readouterr().out
    out = tmp_path / "poses.csv"
    assert main(["localize", "--frames", str(frames), "--calibration", str(cal), "--fps", "10",
                 "--out", str(out)]) == 0
    check_rows(read_rows(out))


def test_calibrate_colors_from_a_sample_frame(tmp_path, capsys):
    cam = OverheadCamera(ROBOT, px_per_cm=S, size=(W, H), seed=3)
    pose = (60.0, 40.0, 15.0)
    frame_path = tmp_path / "sample.png"
    cv2.imwrite(str(frame_path), cam.render(pose, tether=False))
    centres = ScaleMapping(S, H).to_pixels(transform_points((60.0, 40.0, math.radians(15)),
                                                            ROBOT.markers_cm))
    out = tmp_path / "hsv.yaml"
    assert main(["calibrate", "colors", "--frame", str(frame_path), "--radius-px",
                 str(ROBOT.marker_radius_cm * S), "--out", str(out), "--points"]
                + [f"{u:.1f},{v:.1f}" for u, v in centres]) == 0
    import yaml
    hsv = yaml.safe_load(out.read_text())["marker_hsv"]
    marker_hsv = cv2.cvtColor(np.uint8([[ROBOT.marker_colour_bgr]]), cv2.COLOR_BGR2HSV)[0, 0]
    assert all(lo <= c <= hi for lo, c, hi in zip(hsv["low"], marker_hsv, hsv["high"]))
    assert hsv["high"][0] - hsv["low"][0] <= 24                 # a hue band, not everything
    text = capsys.readouterr().out
    assert " 0 pixels elsewhere" in text or int(text.split("; ")[1].split()[0]) < 20


def test_calibrate_camera_from_rendered_chessboards(tmp_path, capsys):
    cols, rows, sq_px = 9, 6, 30
    board = np.full(((rows + 3) * sq_px, (cols + 3) * sq_px), 255, np.uint8)
    for r in range(rows + 1):
        for c in range(cols + 1):
            if (r + c) % 2 == 0:
                board[(r + 1) * sq_px:(r + 2) * sq_px, (c + 1) * sq_px:(c + 2) * sq_px] = 0
    k = np.array([[700.0, 0, 330.0], [0, 700.0, 245.0], [0, 0, 1]])
    mm_per_px = 25.0 / sq_px
    views = tmp_path / "boards"
    views.mkdir()
    rng = np.random.default_rng(0)
    for i in range(6):
        rvec = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3)])
        r, _ = cv2.Rodrigues(rvec)
        t = np.array([-140.0, -100.0, 650.0 + 60 * i])
        h = k @ np.column_stack([r[:, 0], r[:, 1], t]) @ np.diag([mm_per_px, mm_per_px, 1.0])
        img = cv2.warpPerspective(board, h, (W, H), borderValue=200)
        cv2.imwrite(str(views / f"view_{i}.png"), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    out = tmp_path / "camera.yaml"
    assert main(["calibrate", "camera", "--images", str(views), "--board", "9x6",
                 "--square-mm", "25", "--out", str(out)]) == 0
    from terresoro.localize import load_calibration
    cam = load_calibration(out).camera
    assert cam.matrix[0, 0] == pytest.approx(700.0, rel=0.03)
    assert cam.matrix[1, 1] == pytest.approx(700.0, rel=0.03)
    assert cam.rms_px < 0.5
    assert "board found in 6 of 6" in capsys.readouterr().out


def test_user_errors_are_one_line_messages(tmp_path, capsys):
    assert main(["localize", "--frames", str(tmp_path / "none"), "--px-per-cm", "4",
                 "--out", str(tmp_path / "p.csv")]) == 2
    assert "not a folder" in capsys.readouterr().err
    bad = tmp_path / "robot.yaml"
    bad.write_text("markers_cm: [[0, 0]]\n")
    assert main(["localize", "--frames", str(tmp_path), "--robot", str(bad), "--px-per-cm", "4",
                 "--out", str(tmp_path / "p.csv")]) == 2
    assert "robot.yaml" in capsys.readouterr().err
    cal = tmp_path / "cal.yaml"
    cal.write_text("camera: {matrix: [[1,0,0],[0,1,0],[0,0,1]]}\n")
    assert main(["localize", "--frames", str(tmp_path), "--calibration", str(cal),
                 "--out", str(tmp_path / "p.csv")]) == 2
    assert "no 'plane' section" in capsys.readouterr().err
    assert main(["calibrate", "plane", "--out", str(cal), "--image-points", "1,2", "3,4", "5,6",
                 "--world-points", "0,0", "1,0", "0,1"]) == 2
    assert "at least 4" in capsys.readouterr().err


def test_localize_records_mcap(frames, tmp_path, capsys):
    from mcap_read import read_mcap
    out, rec = tmp_path / "poses.csv", tmp_path / "run.mcap"
    assert main(["localize", "--frames", str(frames), "--px-per-cm", str(S), "--fps", "10",
                 "--out", str(out), "--mcap", str(rec)]) == 0
    rows = read_rows(out)
    msgs = read_mcap(rec)
    assert len(msgs["/camera/image"]) == len(rows) == 12
    posed = [r for r in rows if r["x_cm"]]
    assert len(msgs["/robot/pose"]) == len(posed) == 10
    for r, m in zip(posed, msgs["/robot/pose"]):
        assert m.decoded.pose.position.x * 100 == pytest.approx(float(r["x_cm"]), abs=1e-3)
        assert m.decoded.pose.position.y * 100 == pytest.approx(float(r["y_cm"]), abs=1e-3)
        assert m.log_time == round(float(r["t_s"]) * 1e9)
    img = cv2.imdecode(np.frombuffer(msgs["/camera/image"][0].decoded.data, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (H, W, 3)
    lost = [m.decoded for m in msgs["/loop/state"] if m.decoded["status"] == "lost"]
    assert len(lost) == 2 and all("x_cm" not in s for s in lost)
