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
