"""Arun's fit, the pixel <-> world mappings and the robot and calibration files."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from terresoro.localize import (CalibrationError, HomographyMapping, RobotFileError, ScaleMapping,
                                load_calibration, load_robot)
from terresoro.localize.arun import fit_rigid_2d, transform_points
from terresoro.localize.calibrate import plane_from_points
from terresoro.localize.plane import save_calibration

ROBOT = load_robot()


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-500, 500), y=st.floats(-500, 500), th=st.floats(-math.pi, math.pi),
       n=st.integers(2, 4))
def test_arun_recovers_any_pose_exactly(x, y, th, n):
    body = ROBOT.markers_cm[:n]
    pose, rms, _ = fit_rigid_2d(body, transform_points((x, y, th), body))
    assert pose[0] == pytest.approx(x, abs=1e-9) and pose[1] == pytest.approx(y, abs=1e-9)
    assert abs((pose[2] - th + math.pi) % (2 * math.pi) - math.pi) < 1e-9
    assert rms < 1e-9


def test_arun_never_returns_a_reflection():
    # Points that are the mirror image of the model: the plain SVD answer would be a reflection.
    body = ROBOT.markers_cm
    mirrored = body * [1, -1]
    pose, rms, res = fit_rigid_2d(body, mirrored)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    r = np.array([[c, -s], [s, c]])
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert rms > 0.5                      # a mirror image cannot be fitted by a rotation
    # Two points, opposite order: still a proper rotation, 180 degrees.
    pose, rms, _ = fit_rigid_2d([[1, 0], [-1, 0]], [[-1, 0], [1, 0]])
    assert abs(abs(pose[2]) - math.pi) < 1e-9 and rms < 1e-12


def test_arun_least_squares_under_noise():
    rng = np.random.default_rng(0)
    truth = (10.0, -4.0, 0.7)
    errs = []
    for _ in range(200):
        q = transform_points(truth, ROBOT.markers_cm) + rng.normal(0, 0.05, (4, 2))
        pose, _, _ = fit_rigid_2d(ROBOT.markers_cm, q)
        errs.append(pose[2] - truth[2])
    assert abs(np.mean(errs)) < 0.003 and np.std(errs) < 0.03


def test_scale_mapping_convention():
    m = ScaleMapping(9.40609, 1080)
    # Pixel centre (0, 1079), the bottom-left pixel, is half a pixel from the world origin.
    assert m.to_world([[0, 1079]])[0] == pytest.approx([0.5 / 9.40609, 0.5 / 9.40609])
    assert m.to_world([[1919.5, -0.5]])[0] == pytest.approx([1920 / 9.40609, 1080 / 9.40609])
    pts = np.array([[12.3, 45.6], [100.0, 0.0]])
    assert m.to_world(m.to_pixels(pts)) == pytest.approx(pts)


def test_homography_mapping_round_trip_and_plane_fit():
    img = np.array([[100, 900], [1800, 950], [1750, 80], [150, 120.0]])
    world = np.array([[0, 0], [200, 0], [200, 100], [0, 100.0]])
    h, rms = plane_from_points(img, world)
    assert rms < 1e-6
    m = HomographyMapping(h)
    assert m.to_world(img) == pytest.approx(world, abs=1e-6)
    assert m.to_pixels(world) == pytest.approx(img, abs=1e-6)
    with pytest.raises(ValueError, match="collinear"):
        plane_from_points([[0, 0], [1, 1], [2, 2], [3, 3]], world)
    with pytest.raises(ValueError, match="at least 4"):
        plane_from_points(img[:3], world[:3])


def test_calibration_file_round_trip_and_errors(tmp_path):
    from terresoro.localize import CameraModel
    cam = CameraModel(np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]),
                      np.array([-0.1, 0.01, 0, 0, 0]), (640, 480), 0.2)
    h = np.array([[0.1, 0, 0], [0, -0.1, 48], [0, 0, 1]])
    p = tmp_path / "cal.yaml"
    save_calibration(p, camera=cam, homography=h)
    cal = load_calibration(p)
    assert cal.camera.matrix == pytest.approx(cam.matrix)
    assert cal.plane.to_world([[0, 0]])[0] == pytest.approx([0, 48])
    pts = np.array([[30.0, 40.0], [600, 10]])
    assert cal.camera.undistort_points(cal.camera.distort_points(pts)) == pytest.approx(pts, abs=1e-3)
    bad = tmp_path / "bad.yaml"
    bad.write_text("plane:\n  homography_px_to_cm: [[1, 0], [0, 1]]\n")
    with pytest.raises(CalibrationError, match=r"bad.yaml.*homography_px_to_cm.*3x3"):
        load_calibration(bad)
    bad.write_text("camera: {matrix: [[1,0,0],[0,1,0],[0,0,1]], dist: [1, 2, 3]}\n")
    with pytest.raises(CalibrationError, match="camera.dist"):
        load_calibration(bad)
    with pytest.raises(CalibrationError, match="missing.yaml: calibration not found"):
        load_calibration(tmp_path / "missing.yaml")
    with pytest.raises(CalibrationError, match="cannot read calibration"):
        load_calibration(tmp_path)                      # a folder


def test_default_robot_file():
    assert ROBOT.n_markers == 4
    assert ROBOT.hsv_low[0] <= ROBOT.hsv_high[0]
    assert ROBOT.body.limb_angles_deg == (180, 270, 0, 90)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("markers_cm"), "missing key 'markers_cm'"),
    (lambda d: d.__setitem__("markers_cm", [[0, 0], [1, 1]]), "at least 3 markers"),
    (lambda d: d["markers_cm"].__setitem__(1, [2.6, 1.9]), r"markers_cm\[0\] and markers_cm\[1\]"),
    (lambda d: d["markers_cm"].__setitem__(2, [9.0, 0.0]), "outside the hub"),
    (lambda d: d["marker_hsv"].__setitem__("low", [200, 0, 0]), "marker_hsv.low: H = 200"),
    (lambda d: d["marker_hsv"].__setitem__("high", [90, 255, 255]), "H low 100 is above high 90"),
    (lambda d: d["body"].pop("hub_radius_cm"), "body.hub_radius_cm"),
    (lambda d: d["body"].__setitem__("limb_length_cm", -2), "body.limb_length_cm"),
    # found by feeding the commands bad robot files: a numpy warning first, out of memory, an
    # internal error, or taken as it was
    (lambda d: d["markers_cm"].__setitem__(0, [2.5, float("inf")]), r"'markers_cm\[0\]' must hold finite"),
    (lambda d: d["marker_hsv"].__setitem__("low", [float("nan"), 0, 0]), "'marker_hsv.low' must hold finite"),
    (lambda d: d["body"].__setitem__("limb_length_cm", 1e9), "'body.limb_length_cm' is 1e\\+09, over 100 cm"),
    (lambda d: d["body"].__setitem__("limb_width_cm", float("inf")), "'body.limb_width_cm' must be a finite"),
    (lambda d: d["body"].__setitem__("curled_length_factor", 2), "'body.curled_length_factor' is 2, over 1"),
    (lambda d: d["body"].__setitem__("colour_bgr", [40, 120, 999]), "'body.colour_bgr' must be 3 whole numbers"),
    (lambda d: d.__setitem__("marker_colour_bgr", [1.5, 0, 0]), "'marker_colour_bgr' must be 3 whole numbers"),
])
def test_robot_file_errors_name_the_field(tmp_path, edit, message):
    import yaml
    from terresoro.localize.robot import DEFAULT_ROBOT
    data = yaml.safe_load(DEFAULT_ROBOT.read_text())
    edit(data)
    p = tmp_path / "robot.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(RobotFileError, match=message):
        load_robot(p)
    assert str(p) in str(pytest.raises(RobotFileError, load_robot, p).value)
