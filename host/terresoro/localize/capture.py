"""Frame sources (camera index, video file, folder of frames) and a capture thread that keeps only
the newest frame, so a slow consumer never falls behind a live camera.

Every source yields ``(index, t_s, frame)``: the frame's number in the source, its time in seconds
(camera: monotonic clock since opening; video: the file's position, or index / fps when ``fps`` is
given; folder: index / fps) and the BGR frame.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path

import cv2

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


class SourceError(RuntimeError):
    """A frame source that cannot be opened or read; the message names it."""


class FrameSource:
    """Iterate ``(index, t_s, frame)``; ``close()`` when done."""

    live = False

    def read(self):
        """The next ``(index, t_s, frame)``, or None at the end."""
        raise NotImplementedError

    def close(self):
        pass

    def __iter__(self):
        while (item := self.read()) is not None:
            yield item

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class FolderSource(FrameSource):
    """Image files of a folder in file-name order. ``realtime=True`` paces them at ``fps`` like a
    camera (for exercising the capture thread)."""

    def __init__(self, folder, fps: float = 30.0, realtime: bool = False):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise SourceError(f"{self.folder}: not a folder")
        self.files = sorted(p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise SourceError(f"{self.folder}: no image files ({', '.join(IMAGE_SUFFIXES)})")
        if not fps > 0:
            raise SourceError(f"fps must be positive, got {fps}")
        self.fps = float(fps)
        self.realtime = realtime
        self.live = realtime
        self._i = 0
        self._t0 = None

    def read(self):
        if self._i >= len(self.files):
            return None
        if self.realtime:
            if self._t0 is None:
                self._t0 = time.monotonic()
            wait = self._t0 + self._i / self.fps - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        path = self.files[self._i]
        frame = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if frame is None:
            raise SourceError(f"{path}: not a readable image")
        i = self._i
        self._i += 1
        return i, i / self.fps, frame


class VideoSource(FrameSource):
    """A camera index (live) or a video file, through cv2.VideoCapture."""

    def __init__(self, camera: int | None = None, video=None, fps: float | None = None,
                 size: tuple[int, int] | None = None):
        if (camera is None) == (video is None):
            raise SourceError("give exactly one of a camera index or a video file")
        self.live = camera is not None
        self.name = f"camera {camera}" if self.live else str(video)
        if not self.live and not Path(video).is_file():
            raise SourceError(f"{video}: no such video file")
        self.cap = cv2.VideoCapture(int(camera) if self.live else str(video))
        if not self.cap.isOpened():
            raise SourceError(f"{self.name}: cannot open")
        if self.live:
            if size:
                self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, size[0])
                self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, size[1])
            if fps:
                self.cap.set(cv2.CAP_PROP_FPS, fps)
        self.fps = fps
        self._i = 0
        self._t0 = time.monotonic()

    def read(self):
        ok, frame = self.cap.read()
        if not ok:
            return None
        i = self._i
        self._i += 1
        if self.live:
            t = time.monotonic() - self._t0
        elif self.fps:
            t = i / self.fps
        else:
            t = self.cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        return i, t, frame

    def close(self):
        self.cap.release()


def open_source(camera: int | None = None, video=None, frames=None, fps: float | None = None,
                realtime: bool = False) -> FrameSource:
    given = [v is not None for v in (camera, video, frames)]
    if sum(given) != 1:
        raise SourceError("give exactly one of a camera index, a video file or a frames folder")
    if frames is not None:
        return FolderSource(frames, fps or 30.0, realtime=realtime)
    return VideoSource(camera=camera, video=video, fps=fps)


class LatestFrameGrabber:
    """Reads a source on its own thread and keeps only the newest frame.

    ``get(timeout)`` returns the newest ``(index, t_s, frame)`` not yet handed out, waiting for
    one if needed, or None when the source has ended (or the timeout passed). ``dropped`` counts
    frames that were overwritten before anyone took them.
    """

    def __init__(self, source: FrameSource):
        self.source = source
        self._cond = threading.Condition()
        self._latest = None
        self._taken = True
        self._ended = False
        self.error: Exception | None = None
        self.grabbed = 0
        self.dropped = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="frame-grabber", daemon=True)
        self._thread.start()

    def _run(self):
        try:
            while not self._stop.is_set():
                item = self.source.read()
                if item is None:
                    break
                with self._cond:
                    if not self._taken:
                        self.dropped += 1
                    self._latest, self._taken = item, False
                    self.grabbed += 1
                    self._cond.notify_all()
        except Exception as exc:       # reported to the consumer, not lost on the thread
            self.error = exc
        finally:
            with self._cond:
                self._ended = True
                self._cond.notify_all()

    def get(self, timeout: float | None = None):
        with self._cond:
            if not self._cond.wait_for(lambda: not self._taken or self._ended, timeout):
                return None
            if self._taken:             # ended with nothing new
                if self.error is not None:
                    raise SourceError(str(self.error)) from self.error
                return None
            self._taken = True
            return self._latest

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.source.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
