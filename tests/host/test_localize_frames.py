"""Localization on frames rendered with a known pose by the simulator's overhead camera.

Bounds (clean 1080p at the paper's 9.406 px/cm): position error < 0.15 cm, heading < 1.0 deg.
With markers hidden, spurious blobs, a change of light or motion blur: position < 0.3 cm,
heading < 1.5 deg. Rebuilt (hidden) markers within 0.3 cm of where they truly are.
"""
import math

import numpy as np
import pytest

from terresoro.localize import Localizer, load_robot
from terresoro.localize.arun import transform_points
from terresoro.sim.camera import Lighting, OverheadCamera

S = 9.40609
ROBOT = load_robot()


def pose_error(est, truth):
    assert est.pose is not None, f"no pose ({est.status})"
    dpos = math.hypot(est.pose[0] - truth[0], est.pose[1] - truth[1])
    dth = abs((est.pose[2] - truth[2] + 180.0) % 360.0 - 180.0)
    return dpos, dth


def rebuilt_error_cm(est, truth, localizer):
    """Distance between each marker's reported image point and its true position, in cm."""
    true_world = transform_points((truth[0], truth[1], math.radians(truth[2])), ROBOT.markers_cm)
    rep_world = localizer.mapping.to_world(est.image_points)
    return np.hypot(*(rep_world - true_world).T)


@pytest.fixture(scope="module")
def camera():
    return OverheadCamera(ROBOT, px_per_cm=S, size=(1920, 1080), target_cm=(170, 90), seed=3)


def test_clean_frames_found_from_nothing(camera):
    rng = np.random.default_rng(1)
    worst_pos = worst_th = 0.0
    for k in range(25):
        truth = (rng.uniform(20, 180), rng.uniform(20, 95), rng.uniform(-180, 180))
        frame = camera.render(truth, state=int(rng.integers(16)), tether=False)
        est = Localizer(ROBOT, S).update(frame, 0.0)
        assert est.status == "reacquired" and est.markers_visible == 4
        dpos, dth = pose_error(est, truth)
        worst_pos, worst_th = max(worst_pos, dpos), max(worst_th, dth)
    assert worst_pos < 0.15 and worst_th < 1.0, (worst_pos, worst_th)


def test_tracking_a_moving_robot_with_the_tether(camera):
    """60 frames of a turning arc; the tether wanders over the markers now and then."""
    loc = Localizer(ROBOT, S)
    statuses, crossed = [], 0
    for k in range(60):
        t = k / 30.0
        truth = (60 + 2.0 * t * 30 * 0.05, 50 + 0.5 * k * 0.1, 20 + 0.8 * k)
        frame = camera.render(truth, state=(k // 14) % 16, t_s=16.0 + 2 * t)
        est = loc.update(frame, t)
        whole = int(np.sum(camera.last_visible_fraction > 0.99))
        statuses.append(est.status)
        if camera.last_visible_fraction.min() < 0.9:
            crossed += 1
            # A marker partly under the tether is left out, not fitted with a biased centre.
            assert est.markers_visible <= 3
        if whole >= 2:
            assert est.pose is not None, f"frame {k}: {whole} whole markers but {est.status}"
        if est.pose is not None:
            dpos, dth = pose_error(est, truth)
            assert dpos < 0.3 and dth < 1.5, (k, dpos, dth, camera.last_visible_fraction)
    assert crossed >= 10, "the tether should cross a marker in this stretch"
    assert statuses[0] == "reacquired" and statuses[1:].count("tracking") >= 55


@pytest.mark.parametrize("hidden", [(0,), (2,), (1, 3), (0, 2)])
def test_hidden_markers_are_rebuilt_while_tracking(camera, hidden):
    loc = Localizer(ROBOT, S)
    truth = (90.0, 60.0, 35.0)
    assert loc.update(camera.render(truth, tether=False), 0.0).status == "reacquired"
    truth2 = (90.3, 60.1, 36.0)
    frame = camera.render(truth2, tether=False, occlude=hidden)
    assert camera.hidden_markers == hidden
    est = loc.update(frame, 1 / 30)
    assert est.status == "tracking"
    assert est.markers_visible == 4 - len(hidden)
    assert [i for i in range(4) if not est.observed[i]] == list(hidden)
    dpos, dth = pose_error(est, truth2)
    assert dpos < 0.3 and dth < 1.5
    assert rebuilt_error_cm(est, truth2, loc).max() < 0.3


def test_found_from_nothing_needs_three_markers(camera):
    truth = (120.0, 40.0, -70.0)
    est = Localizer(ROBOT, S).update(camera.render(truth, tether=False, occlude=(1,)), 0.0)
    assert est.status == "reacquired" and est.markers_visible == 3
    dpos, dth = pose_error(est, truth)
    assert dpos < 0.3 and dth < 1.5
    # Two markers and no track: the correspondence would be a guess, so no pose.
    est = Localizer(ROBOT, S).update(camera.render(truth, tether=False, occlude=(1, 3)), 0.0)
    assert est.status == "lost" and est.pose is None
    assert np.isnan(est.image_points).all()


def test_one_marker_left_is_lost_not_invented(camera):
    loc = Localizer(ROBOT, S)
    loc.update(camera.render((80, 70, 10), tether=False), 0.0)
    est = loc.update(camera.render((80.2, 70, 10), tether=False, occlude=(0, 1, 2)), 1 / 30)
    assert est.status == "lost" and est.pose is None and est.markers_visible == 0


def test_spurious_blobs_of_the_marker_colour():
    truth = (100.0, 55.0, 120.0)
    # Patches near the robot (inside the search window), by a hidden marker, and far away.
    hub = np.array(truth[:2])
    near = [(*(hub + (6.0, 1.0)), 0.6), (*(hub + (-1.0, -6.5)), 0.5), (30.0, 30.0, 0.6),
            (31.5, 33.2, 0.6), (150.0, 90.0, 0.7), (152.5, 88.0, 0.6), (149.0, 86.5, 0.6)]
    cam = OverheadCamera(ROBOT, px_per_cm=S, seed=5, spurious_cm=near)
    loc = Localizer(ROBOT, S)
    est = loc.update(cam.render(truth, tether=False), 0.0)
    assert est.status == "reacquired" and est.markers_visible == 4
    assert est.blobs >= 8            # the patches were seen, and set aside
    dpos, dth = pose_error(est, truth)
    assert dpos < 0.3 and dth < 1.5
    # Tracking with a marker hidden and a patch of its colour 0.9 cm from where it should be.
    m0 = transform_points((truth[0], truth[1], math.radians(truth[2])), ROBOT.markers_cm)[0]
    cam2 = OverheadCamera(ROBOT, px_per_cm=S, seed=5, spurious_cm=near + [(m0[0] + 0.9, m0[1], 0.6)])
    loc = Localizer(ROBOT, S)
    assert loc.update(cam.render(truth, tether=False), 0.0).ok
    est = loc.update(cam2.render(truth, tether=False, occlude=(0,)), 1 / 30)
    assert est.status == "tracking" and not est.observed[0]
    dpos, dth = pose_error(est, truth)
    assert dpos < 0.3 and dth < 1.5


def test_change_of_light_while_tracking():
    cam = OverheadCamera(ROBOT, px_per_cm=S, seed=7)
    loc = Localizer(ROBOT, S)
    lights = [Lighting(), Lighting(gain=0.55, gradient=0.4, direction_deg=200),
              Lighting(gain=1.25, gradient=0.1, tint_bgr=(0.85, 1.0, 1.12)),
              Lighting(gain=0.7, vignette=0.45, tint_bgr=(1.1, 1.0, 0.9))]
    for k, light in enumerate(lights):
        cam.set_light(light)
        for j in range(3):
            truth = (40 + 10 * k + j * 0.2, 80 - 6 * k, 150 - 20 * k)
            est = loc.update(cam.render(truth, tether=False), (3 * k + j) / 30)
            assert est.markers_visible == 4, (light, est.status)
            dpos, dth = pose_error(est, truth)
            assert dpos < 0.3 and dth < 1.5, (light, dpos, dth)


@pytest.mark.parametrize("motion", [(20.0, 0.0, 0.0), (-8.0, 14.0, 0.0), (0.0, 0.0, 90.0),
                                    (10.0, -10.0, -60.0)])
def test_motion_blur(motion):
    cam = OverheadCamera(ROBOT, px_per_cm=S, seed=11, exposure_s=1 / 30)
    truth = (70.0, 45.0, -25.0)
    sharp = cam.render(truth, tether=False)
    blurred = cam.render(truth, tether=False, motion=motion)
    x0, y0, x1, y1 = cam.last_roi
    # The blur is real: the robot's edges spread (mean absolute difference of the region).
    assert np.abs(sharp[y0:y1, x0:x1].astype(int) - blurred[y0:y1, x0:x1]).mean() > 2.0
    est = Localizer(ROBOT, S).update(blurred, 0.0)
    dpos, dth = pose_error(est, truth)
    assert est.markers_visible >= 3
    assert dpos < 0.3 and dth < 1.5, (dpos, dth)


def test_lost_and_found_again(camera):
    loc = Localizer(ROBOT, S)
    truth = (100.0, 60.0, 0.0)
    assert loc.update(camera.render(truth, tether=False), 0.0).status == "reacquired"
    assert loc.update(camera.render(truth, tether=False), 1 / 30).status == "tracking"
    # Picked up and out of view (beyond the right edge): lost, and the next frames search whole.
    for k in range(3):
        est = loc.update(camera.render((230.0, 60.0, 0.0), tether=False), (2 + k) / 30)
        assert est.status == "lost" and est.searched == "frame" and est.pose is None
    # Put down elsewhere, turned: found again from the whole frame, then tracked.
    truth = (30.0, 25.0, 140.0)
    est = loc.update(camera.render(truth, tether=False), 6 / 30)
    assert est.status == "reacquired" and est.searched == "frame"
    dpos, dth = pose_error(est, truth)
    assert dpos < 0.3 and dth < 1.5
    est = loc.update(camera.render((30.2, 25.0, 141.0), tether=False), 7 / 30)
    assert est.status == "tracking" and est.searched == "window"
    # A jump while tracking (the window misses it): still found, from the whole frame.
    truth = (150.0, 80.0, -40.0)
    est = loc.update(camera.render(truth, tether=False), 8 / 30)
    assert est.status == "reacquired"
    assert pose_error(est, truth)[0] < 0.3


def test_small_frames_640x480():
    s = 4.7    # the same markers on a 640x480 camera over a 136 x 102 cm floor
    cam = OverheadCamera(ROBOT, px_per_cm=s, size=(640, 480), seed=2)
    loc = Localizer(ROBOT, s)
    for k in range(10):
        truth = (40 + k * 0.5, 50 - k * 0.3, 60 + 2 * k)
        est = loc.update(cam.render(truth, tether=False), k / 30)
        dpos, dth = pose_error(est, truth)
        assert dpos < 0.3 and dth < 1.5, (k, dpos, dth)


def test_homography_and_lens_distortion():
    """A camera with barrel distortion and a calibration file's homography instead of a scale."""
    import cv2

    from terresoro.localize import CameraModel
    w, h, s = 640, 480, 4.7
    cam = OverheadCamera(ROBOT, px_per_cm=s, size=(w, h), seed=4, noise=2.0)
    k = np.array([[520.0, 0, 322.0], [0, 520.0, 236.0], [0, 0, 1]])
    dist = np.array([-0.18, 0.05, 0.0, 0.0, 0.0])
    # Each raw (distorted) pixel shows the ideal pixel undistortPoints maps it to.
    grid = np.stack(np.meshgrid(np.arange(w), np.arange(h)), -1).reshape(-1, 1, 2).astype(np.float64)
    ideal = cv2.undistortPoints(grid, k, dist, P=k).reshape(h, w, 2).astype(np.float32)
    # The ideal image's pixel -> world mapping as a homography (the scale convention).
    hom = np.array([[1 / s, 0, 0.5 / s], [0, -1 / s, (h - 0.5) / s], [0, 0, 1]])
    camera_model = CameraModel(k, dist)
    for truth in [(25.0, 25.0, 10.0), (110.0, 80.0, -120.0), (70.0, 50.0, 45.0)]:
        raw = cv2.remap(cam.render(truth, tether=False), ideal[..., 0], ideal[..., 1], cv2.INTER_LINEAR)
        est = Localizer(ROBOT, hom, camera_model).update(raw, 0.0)
        dpos, dth = pose_error(est, truth)
        assert dpos < 0.3 and dth < 1.5, (truth, dpos, dth)
        # Without the undistortion the corners are off by far more.
    wrong = Localizer(ROBOT, hom).update(
        cv2.remap(cam.render((25.0, 25.0, 10.0), tether=False), ideal[..., 0], ideal[..., 1],
                  cv2.INTER_LINEAR), 0.0)
    assert wrong.pose is None or pose_error(wrong, (25.0, 25.0, 10.0))[0] > 1.0


def test_two_robots_in_view_is_ambiguous_from_nothing_but_tracked_when_known():
    """A second set of markers (another robot, a printed test pattern): from nothing the pose is
    not guessed; once tracking, the window keeps to the robot it follows."""
    truth = (60.0, 50.0, 20.0)
    twin = transform_points((140.0, 70.0, math.radians(-100.0)), ROBOT.markers_cm)
    cam = OverheadCamera(ROBOT, px_per_cm=S, seed=6,
                         spurious_cm=[(x, y, ROBOT.marker_radius_cm) for x, y in twin])
    est = Localizer(ROBOT, S).update(cam.render(truth, tether=False), 0.0)
    assert est.status == "lost" and est.pose is None
    loc = Localizer(ROBOT, S)
    plain = OverheadCamera(ROBOT, px_per_cm=S, seed=6)
    assert loc.update(plain.render(truth, tether=False), 0.0).ok
    est = loc.update(cam.render((60.3, 50.0, 21.0), tether=False), 1 / 30)
    assert est.status == "tracking"
    assert pose_error(est, (60.3, 50.0, 21.0))[0] < 0.3


@pytest.mark.parametrize("size,s", [((1920, 1080), S), ((768, 432), 0.4 * S)])
def test_reused_buffers_give_the_frames_of_fresh_copies(size, s):
    # With reuse_buffers the camera repairs only what the last frame drawn into a buffer
    # changed; the judge is the camera drawing every frame on a fresh copy of the background
    # (same seed, so the same draws). The robot walks, turns, blurs and trails its tether
    # across the frame; the light changes half-way (new backgrounds); one frame is off-frame.
    fresh = OverheadCamera(ROBOT, px_per_cm=s, size=size, target_cm=(170, 90), seed=11)
    reused = OverheadCamera(ROBOT, px_per_cm=s, size=size, target_cm=(170, 90), seed=11,
                            reuse_buffers=True)
    for k in range(120):
        if k == 60:
            for cam in (fresh, reused):
                cam.set_light(Lighting(gain=0.8, direction_deg=120.0))
        pose = (30 + 1.1 * k, 40 + 0.4 * k, 7.0 * k) if k != 90 else (-80.0, -80.0, 0.0)
        args = dict(state=(k // 7) % 16, motion=(4.0, 1.0, 30.0), occlude=(1,) if k % 13 == 0 else (),
                    t_s=0.7 * k)
        a, b = fresh.render(pose, **args), reused.render(pose, **args)
        assert np.array_equal(a, b), f"frame {k} differs at {np.argwhere(a != b)[:3].tolist()}"
