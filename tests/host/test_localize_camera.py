"""The simulated overhead camera draws what it is told, where it is told (pixel checks)."""
import math

import cv2
import numpy as np
import pytest

from terresoro.localize import load_robot
from terresoro.sim.camera import GREEN_BGR, PINK_BGR, Lighting, OverheadCamera

S = 9.40609
ROBOT = load_robot()


def hsv_at(frame, u, v):
    px = frame[int(round(v)), int(round(u))].reshape(1, 1, 3)
    return cv2.cvtColor(px, cv2.COLOR_BGR2HSV)[0, 0].astype(int)


def is_marker_colour(frame, u, v):
    h, s, val = hsv_at(frame, u, v)
    lo, hi = ROBOT.hsv_low, ROBOT.hsv_high
    return lo[0] <= h <= hi[0] and lo[1] <= s <= hi[1] and lo[2] <= val <= hi[2]


def is_orange(frame, u, v):
    h, s, val = hsv_at(frame, u, v)
    return 5 <= h <= 25 and s > 150


@pytest.fixture(scope="module")
def scene():
    mask = np.zeros((1080, 1920), bool)
    mask[100:300, 1500:1560] = True            # a pink wall, rows top-down
    return OverheadCamera(ROBOT, obstacle_mask=mask, px_per_cm=S, target_cm=(30.0, 90.0), seed=1)


def test_frame_format_and_pixel_convention(scene):
    frame = scene.render((100.0, 50.0, 0.0), tether=False)
    assert frame.shape == (1080, 1920, 3) and frame.dtype == np.uint8
    # World (x, y) -> pixel centre (x*s - 0.5, H - 0.5 - y*s): the bottom-left pixel is near (0, 0).
    u, v = scene.world_to_px((0.5 / S, 0.5 / S))[0]
    assert (u, v) == pytest.approx((0.0, 1079.0))


def test_obstacles_target_and_substrate(scene):
    frame = scene.render((100.0, 50.0, 0.0), tether=False)
    wall = frame[150:250, 1510:1550].reshape(-1, 3).mean(axis=0)
    pink_hue = cv2.cvtColor(np.uint8([[PINK_BGR]]), cv2.COLOR_BGR2HSV)[0, 0, 0]
    assert abs(int(cv2.cvtColor(np.uint8([[wall]]), cv2.COLOR_BGR2HSV)[0, 0, 0]) - int(pink_hue)) <= 4
    u, v = scene.world_to_px((30.0, 90.0))[0]
    green_hue = cv2.cvtColor(np.uint8([[GREEN_BGR]]), cv2.COLOR_BGR2HSV)[0, 0, 0]
    assert abs(hsv_at(frame, u, v)[0] - int(green_hue)) <= 4
    # The substrate is textured, not flat, and never of the marker colour.
    floor = frame[600:700, 200:400]
    assert floor.std() > 3.0
    assert not cv2.inRange(cv2.cvtColor(floor, cv2.COLOR_BGR2HSV), ROBOT.hsv_low, ROBOT.hsv_high).any()


@pytest.mark.parametrize("theta", [0.0, 90.0, -135.0])
def test_markers_and_hub_at_the_pose(scene, theta):
    pose = (120.0, 60.0, theta)
    frame = scene.render(pose, tether=False)
    u, v = scene.world_to_px(pose[:2])[0]
    assert is_orange(frame, u, v)                          # hub centre (between the markers)
    th = math.radians(theta)
    for mx, my in ROBOT.markers_cm:
        wx = pose[0] + math.cos(th) * mx - math.sin(th) * my
        wy = pose[1] + math.sin(th) * mx + math.cos(th) * my
        assert is_marker_colour(frame, *scene.world_to_px((wx, wy))[0])


def test_curled_limbs_are_shorter_limb0_is_the_msb(scene):
    pose = (100.0, 50.0, 0.0)
    b = ROBOT.body
    for limb in range(4):
        a = math.radians(b.limb_angles_deg[limb])
        r = 0.8 * b.limb_length_cm        # beyond a curled tip, within an uncurled one
        u, v = scene.world_to_px((pose[0] + r * math.cos(a), pose[1] + r * math.sin(a)))[0]
        assert is_orange(scene.render(pose, state=0, tether=False), u, v)
        curled = scene.render(pose, state=1 << (3 - limb), tether=False)
        assert not is_orange(curled, u, v), f"limb {limb} should be curled in state {1 << (3 - limb)}"


def test_tether_runs_to_the_frame_edge_and_reports_what_it_hides(scene):
    pose = (100.0, 50.0, 30.0)
    with_tether = scene.render(pose, tether=True, t_s=2.0)
    dark = (with_tether.max(axis=2) < 70)
    h, w = dark.shape
    edge = np.concatenate([dark[:3].ravel(), dark[-3:].ravel(), dark[:, :3].ravel(), dark[:, -3:].ravel()])
    assert edge.any(), "the tether should leave the frame"
    # Over time the tether crosses markers, and the renderer says which.
    hidden_seen = set()
    for t in np.arange(0.0, 40.0, 0.25):
        scene.render(pose, tether=True, t_s=float(t))
        hidden_seen.update(scene.hidden_markers)
        assert np.all((scene.last_visible_fraction >= 0) & (scene.last_visible_fraction <= 1))
    assert hidden_seen, "in 40 s the tether never hid a marker"
    # An explicit occluder hides exactly the markers asked for.
    frame = scene.render(pose, tether=False, occlude=(2,))
    assert scene.hidden_markers == (2,)
    th = math.radians(pose[2])
    mx, my = ROBOT.markers_cm[2]
    u, v = scene.world_to_px((pose[0] + math.cos(th) * mx - math.sin(th) * my,
                              pose[1] + math.sin(th) * mx + math.cos(th) * my))[0]
    assert not is_marker_colour(frame, u, v)


def test_noise_changes_between_frames_and_seed_repeats():
    a = OverheadCamera(ROBOT, px_per_cm=S, size=(640, 480), seed=9, noise=3.0)
    b = OverheadCamera(ROBOT, px_per_cm=S, size=(640, 480), seed=9, noise=3.0)
    f1, f2 = a.render((30, 25, 0), tether=False), a.render((30, 25, 0), tether=False)
    g1 = b.render((30, 25, 0), tether=False)
    assert np.array_equal(f1, g1)
    diff = f1.astype(int) - f2
    assert 1.5 < diff.std() < 8.0         # about sqrt(2) * sigma, clipped


def test_light_change_dims_the_frame():
    cam = OverheadCamera(ROBOT, px_per_cm=S, size=(640, 480), seed=2)
    bright = cam.render((30, 25, 0), tether=False).mean()
    cam.set_light(0.5)
    dim = cam.render((30, 25, 0), tether=False).mean()
    assert dim < 0.6 * bright


@pytest.mark.parametrize("gain, tint", [(1.0, (1.0, 1.0, 1.0)), (0.5, (1.0, 1.0, 1.0)),
                                        (1.6, (0.7, 1.0, 1.3))])
def test_the_robot_is_lit_as_the_light_says(gain, tint):
    """Under an even light (no gradient, no vignette) the hub and a marker show the robot file's
    colours times the light's gain and tint (saturating at 255), within a grey level."""
    light = Lighting(gain=gain, gradient=0.0, vignette=0.0, tint_bgr=tint)
    cam = OverheadCamera(ROBOT, px_per_cm=S, size=(640, 480), seed=4, noise=0.0, light=light)
    pose = (30.0, 25.0, 0.0)
    frame = cam.render(pose, tether=False).astype(int)
    lit = lambda bgr: np.minimum(255, np.floor(np.array(bgr) * gain * np.array(tint)))  # noqa: E731
    u, v = cam.world_to_px(pose[:2])[0]
    assert np.abs(frame[int(round(v)), int(round(u))] - lit(ROBOT.body.colour_bgr)).max() <= 1
    mx, my = ROBOT.markers_cm[0]
    u, v = cam.world_to_px((pose[0] + mx, pose[1] + my))[0]
    assert np.abs(frame[int(round(v)), int(round(u))] - lit(ROBOT.marker_colour_bgr)).max() <= 1


def test_the_robot_is_lit_under_noise_as_without():
    """Noise is added after the light, round zero: the mean of the hub's middle 7 x 7 pixels in
    a noisy frame is the noise-free colour (sigma 3 grey levels: the mean's is 0.43)."""
    light = Lighting(gain=0.5, gradient=0.0, vignette=0.0)
    cam = OverheadCamera(ROBOT, px_per_cm=S, size=(640, 480), seed=4, noise=3.0, light=light)
    pose = (30.0, 25.0, 0.0)
    frame = cam.render(pose, tether=False).astype(float)
    u, v = (int(round(c)) for c in cam.world_to_px(pose[:2])[0])
    patch = frame[v - 3:v + 4, u - 3:u + 4].reshape(-1, 3).mean(axis=0)
    assert np.abs(patch - np.floor(np.array(ROBOT.body.colour_bgr) * 0.5)).max() <= 1.5


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="obstacle_mask"):
        OverheadCamera(ROBOT, obstacle_mask=np.zeros((10, 10), bool), size=(640, 480))
    cam = OverheadCamera(ROBOT, size=(320, 240), px_per_cm=4.0)
    with pytest.raises(ValueError, match="state"):
        cam.render((10, 10, 0), state=16)
