"""--camera SRC, calibration sizes and the hardware rig's start-up checks (no camera needed)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from clips import write_mjpg

from terresoro.localize.capture import SourceError, camera_kind, open_camera
from terresoro.localize.plane import CalibrationError, load_calibration, save_calibration, CameraModel
from terresoro.loop.hardware import RigError, check_frame_size


@pytest.mark.parametrize("src, kind", [("0", "index"), ("12", "index"), ("/dev/video2", "device"),
                                       ("http://10.0.0.5:8080/video", "url"),
                                       ("rtsp://cam.local/stream1", "url"), ("HTTPS://x/y", "url"),
                                       ("run.mp4", "file"), ("clips/a b.avi", "file")])
def test_camera_kind(src, kind):
    assert camera_kind(src) == kind


@pytest.mark.parametrize("src, words", [("nothing-here.mp4", "no such camera index, device, URL or video file"),
                                        ("/dev/video-none", "no such device"),
                                        ("http://127.0.0.1:9/", "cannot open")])
def test_a_source_that_cannot_be_opened_is_named(src, words):
    with pytest.raises(SourceError) as exc:
        open_camera(src)
    assert src in str(exc.value) and words in str(exc.value)


def test_a_video_file_is_read_frame_by_frame_not_live(tmp_path):
    path = tmp_path / "clip.avi"
    write_mjpg(path, (np.full((48, 64, 3), 40 * k, np.uint8) for k in range(5)), fps=10)
    src = open_camera(str(path))
    assert not src.live
    frames = list(src)
    src.close()
    assert len(frames) == 5 and frames[-1][2].shape == (48, 64, 3)


def _world(w=1920, h=1080):
    return SimpleNamespace(width_px=w, height_px=h)


def test_frame_size_checks_name_both_sizes(tmp_path):
    check_frame_size((1920, 1080), None, _world())              # the square camera: fine
    with pytest.raises(RigError, match="1280x720.*1920x1080"):
        check_frame_size((1280, 720), None, _world())
    path = tmp_path / "cal.yaml"
    save_calibration(path, camera=CameraModel(np.eye(3), np.zeros(5), (1280, 720)),
                     homography=np.eye(3))
    cal = load_calibration(path)
    assert cal.image_size == (1280, 720)
    check_frame_size((1280, 720), cal, _world())
    with pytest.raises(RigError, match=r"cal.yaml: made for 1280x720 frames, but the camera gives 1920x1080"):
        check_frame_size((1920, 1080), cal, _world(), str(path))


def test_calibration_sizes_that_disagree_are_refused(tmp_path):
    path = tmp_path / "cal.yaml"
    path.write_text("camera: {matrix: [[1,0,0],[0,1,0],[0,0,1]], image_size: [640, 480]}\n"
                    "plane: {homography_px_to_cm: [[1,0,0],[0,1,0],[0,0,1]], image_size: [1280, 720]}\n")
    with pytest.raises(CalibrationError, match="differ"):
        load_calibration(path)
    path.write_text("camera: {matrix: [[1,0,0],[0,1,0],[0,0,1]]}\n")
    with pytest.raises(CalibrationError, match="no 'plane' section"):
        load_calibration(path).require_plane(path)
