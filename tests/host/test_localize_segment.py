"""Marker blobs: the cheap whole-frame search finds what the plain full-frame search finds."""
import numpy as np
import pytest

from terresoro.localize import load_robot
from terresoro.localize.segment import MarkerSegmenter, marker_area_px
from terresoro.sim.camera import OverheadCamera

ROBOT = load_robot()


@pytest.mark.parametrize("size, s", [((1920, 1080), 9.40609), ((640, 480), 4.7)])
def test_whole_frame_search_matches_full_search(size, s):
    spur = [(20.0, 20.0, 0.6), (40.0, 60.0, 0.5), (60.0, 30.0, 2.0)]   # the last one is too big
    cam = OverheadCamera(ROBOT, px_per_cm=s, size=size, seed=4, spurious_cm=spur)
    seg = MarkerSegmenter(ROBOT.hsv_low, ROBOT.hsv_high, marker_area_px(ROBOT.marker_radius_cm, s))
    frame = cam.render((80.0, 50.0, 33.0), tether=False)
    full, fast = seg.find(frame), seg.find_whole(frame)
    assert len(full) == 6               # four markers and the two marker-sized patches
    a = full.centroids[np.lexsort(full.centroids.T)]
    b = fast.centroids[np.lexsort(fast.centroids.T)]
    assert a == pytest.approx(b, abs=1e-9)


def test_blob_cut_by_a_window_edge_is_dropped():
    s = 9.40609
    cam = OverheadCamera(ROBOT, px_per_cm=s, size=(640, 480), seed=1, noise=0)
    seg = MarkerSegmenter(ROBOT.hsv_low, ROBOT.hsv_high, marker_area_px(ROBOT.marker_radius_cm, s))
    frame = cam.render((30.0, 25.0, 0.0), tether=False)
    whole = seg.find(frame)
    assert len(whole) == 4
    u, v = whole.centroids[np.argmax(whole.centroids[:, 0])]     # the right-most marker
    cut = seg.find(frame, (0, 0, int(u), 480))                    # window edge through it
    assert len(cut) == 3 and np.all(cut.centroids[:, 0] < u - 5)


def test_a_marker_against_the_tether_is_flagged():
    s = 9.40609
    cam = OverheadCamera(ROBOT, px_per_cm=s, size=(960, 540), seed=3)
    seg = MarkerSegmenter(ROBOT.hsv_low, ROBOT.hsv_high, marker_area_px(ROBOT.marker_radius_cm, s))
    pose = (63.0, 32.0, 40.0)
    partly, clear = 0, 0
    for t in np.arange(0.0, 40.0, 0.5):
        frame = cam.render(pose, t_s=float(t))
        vis = cam.last_visible_fraction
        blobs = seg.find(frame)
        centres = cam.world_to_px(np.array(pose[:2]) + ROBOT.markers_cm @ np.array(
            [[np.cos(np.radians(40)), np.sin(np.radians(40))],
             [-np.sin(np.radians(40)), np.cos(np.radians(40))]]))
        for i, c in enumerate(centres):
            d = np.hypot(*(blobs.centroids - c).T) if len(blobs) else np.array([])
            if not len(d) or d.min() > 3:
                continue                     # not found at all (mostly hidden): fine
            j = int(np.argmin(d))
            if 0.5 < vis[i] < 0.95:
                partly += 1
                assert blobs.touched[j], f"t={t}: marker {i} {vis[i]:.2f} visible, not flagged"
        # Without the tether nothing is flagged (the hub, limbs and floor are not dark).
        if t % 4 == 0:
            clean = seg.find(cam.render(pose, tether=False, t_s=float(t)))
            assert len(clean) == 4 and not clean.touched.any()
            clear += 1
    assert partly >= 3 and clear >= 10
