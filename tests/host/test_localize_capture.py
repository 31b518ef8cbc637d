"""Frame sources and the newest-frame capture thread, on real files."""
import time

import cv2
import numpy as np
import pytest
from clips import write_mjpg

from terresoro.localize.capture import (FolderSource, LatestFrameGrabber, SourceError, VideoSource,
                                        open_source)


def numbered_frames(folder, names):
    folder.mkdir(exist_ok=True)
    for name in names:
        img = np.zeros((48, 64, 3), np.uint8)
        cv2.putText(img, name, (2, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
        img[0, 0] = int(name.split("_")[1].split(".")[0])   # the frame's number in a pixel
        cv2.imwrite(str(folder / name), img)
    return folder


def test_folder_in_file_name_order_with_timestamps(tmp_path):
    names = [f"f_{i:03d}.png" for i in (5, 1, 3, 2, 4)]
    src = FolderSource(numbered_frames(tmp_path / "fr", names), fps=20.0)
    items = list(src)
    assert [int(f[0, 0, 0]) for _, _, f in items] == [1, 2, 3, 4, 5]
    assert [i for i, _, _ in items] == [0, 1, 2, 3, 4]
    assert [t for _, t, _ in items] == pytest.approx([0, 0.05, 0.1, 0.15, 0.2])


def test_sources_name_what_is_wrong(tmp_path):
    with pytest.raises(SourceError, match="not a folder"):
        FolderSource(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SourceError, match="no image files"):
        FolderSource(tmp_path / "empty")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "a.png").write_bytes(b"not a png")
    with pytest.raises(SourceError, match="a.png: not a readable image"):
        FolderSource(tmp_path / "broken").read()
    with pytest.raises(SourceError, match="no such video"):
        VideoSource(video=tmp_path / "missing.mp4")
    with pytest.raises(SourceError, match="exactly one"):
        open_source(video="x.mp4", frames=tmp_path)


def test_video_file_frames_and_times(tmp_path):
    path = tmp_path / "clip.avi"
    write_mjpg(path, (np.full((48, 64, 3), 20 * i, np.uint8) for i in range(10)), fps=25.0)
    items = list(VideoSource(video=path))
    assert len(items) == 10
    assert [round(f.mean() / 20) for _, _, f in items] == list(range(10))
    assert items[4][1] == pytest.approx(4 / 25.0, abs=1e-3)
    items = list(VideoSource(video=path, fps=50.0))
    assert items[4][1] == pytest.approx(4 / 50.0)


def test_grabber_keeps_only_the_newest_frame(tmp_path):
    folder = numbered_frames(tmp_path / "cam", [f"f_{i:03d}.png" for i in range(40)])
    # A "camera" at 100 fps and a consumer that needs 50 ms per frame: it must skip, not lag.
    with LatestFrameGrabber(FolderSource(folder, fps=100.0, realtime=True)) as grab:
        got = []
        while True:
            # Frames grabbed before asking: the one handed over is at least as new as the newest
            # of them (a lower bound, so no race with the grabbing thread).
            newest_before = grab.grabbed - 1
            if (item := grab.get(timeout=2.0)) is None:
                break
            got.append(item)
            assert item[0] >= newest_before, "the consumer was handed an old frame"
            time.sleep(0.05)
    idx = [i for i, _, _ in got]
    assert idx == sorted(idx) and len(set(idx)) == len(idx)       # newer each time, no repeats
    assert len(got) < 30 and grab.dropped >= 10
    assert grab.dropped + len(got) == 40
    assert all(int(f[0, 0, 0]) == i for i, _, f in got)          # the frame matches its number
    assert [t for _, t, _ in got] == pytest.approx([i / 100.0 for i in idx])


def test_grabber_reports_a_failing_source(tmp_path):
    folder = numbered_frames(tmp_path / "cam", ["f_000.png", "f_001.png"])
    (folder / "f_002.png").write_bytes(b"garbage")
    grab = LatestFrameGrabber(FolderSource(folder, fps=1000.0))
    time.sleep(0.2)
    assert grab.get(timeout=1.0)[0] == 1        # the newest good one
    with pytest.raises(SourceError, match="f_002.png"):
        grab.get(timeout=1.0)
    grab.close()
