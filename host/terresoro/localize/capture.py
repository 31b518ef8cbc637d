"""Frame sources (a camera: index, device, URL; a video file; a folder of frames) and a capture thread that keeps only
the newest frame, so a slow consumer never falls behind a live camera.

Every source yields ``(index, t_s, frame)``: the frame's number in the source, its time in seconds
(camera: monotonic clock since opening; video: the file's position, or index / fps when ``fps`` is
given; folder: index / fps) and the BGR frame.
"""
from __future__ import annotations

import os
import threading
import time
from pathlib import Path

# OpenCV and FFmpeg print their own warnings when a source cannot be opened; the SourceError
# says it in one line, naming the source.
os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

import cv2  # noqa: E402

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


URL_SCHEMES = ("http://", "https://", "rtsp://", "rtsps://", "rtmp://", "udp://", "tcp://")
OPEN_TIMEOUT_MS = 5000          # a network camera that does not answer within this is an error
READ_TIMEOUT_MS = 5000


def camera_kind(src) -> str:
    """What a ``--camera SRC`` names: 'index' (0, 1 ...), 'device' (/dev/video0), 'url'
    (MJPEG over HTTP, RTSP ...) or 'file' (a video file, read frame by frame)."""
    text = str(src).strip()
    if text.isdigit():
        return "index"
    if text.lower().startswith(URL_SCHEMES):
        return "url"
    if text.startswith("/dev/"):
        return "device"
    return "file"


def describe_camera(src) -> str:
    kind = camera_kind(src)
    return {"index": f"camera {src}", "device": f"camera device {src}", "url": f"camera {src}",
            "file": f"video file {src}"}[kind]


class VideoSource(FrameSource):
    """A camera (index, device path, URL: live) or a video file, through cv2.VideoCapture.

    Live frames are stamped with the host's monotonic clock when grabbed, before decoding: the
    frame time is the capture time, not the time a consumer got round to it."""

    def __init__(self, camera=None, video=None, fps: float | None = None,
                 size: tuple[int, int] | None = None):
        if (camera is None) == (video is None):
            raise SourceError("give exactly one of a camera or a video file")
        src = str(camera if camera is not None else video).strip()
        kind = camera_kind(src) if camera is not None else "file"
        self.kind = kind
        self.live = kind != "file"
        self.name = describe_camera(src) if camera is not None else f"video file {src}"
        if kind == "file" and not Path(src).is_file():
            what = "no such camera index, device, URL or video file" if camera is not None \
                else "no such video file"
            raise SourceError(f"{src}: {what}")
        if kind == "device" and not Path(src).exists():
            raise SourceError(f"{self.name}: no such device")
        target = int(src) if kind == "index" else src
        if kind == "url":
            self.cap = cv2.VideoCapture(target, cv2.CAP_FFMPEG,
                                        [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, OPEN_TIMEOUT_MS,
                                         cv2.CAP_PROP_READ_TIMEOUT_MSEC, READ_TIMEOUT_MS])
        else:
            self.cap = cv2.VideoCapture(target)
        if not self.cap.isOpened():
            self.cap.release()
            raise SourceError(f"{self.name}: cannot open")
        if self.live and kind != "url":
            if size:
                self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, size[0])
                self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, size[1])
            if fps:
                self.cap.set(cv2.CAP_PROP_FPS, fps)
            self.cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)   # where the backend allows: no backlog
        self.fps = fps
        self._i = 0
        self.t0 = time.monotonic()     # frame times of a live source count from here

    def read(self):
        if not self.cap.grab():
            return None
        t_grab = time.monotonic()
        ok, frame = self.cap.retrieve()
        if not ok or frame is None:
            return None
        i = self._i
        self._i += 1
        if self.live:
            t = t_grab - self.t0
        elif self.fps:
            t = i / self.fps
        else:
            t = self.cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        return i, t, frame

    def close(self):
        self.cap.release()


def open_camera(src, fps: float | None = None) -> FrameSource:
    """The source a ``--camera SRC`` names (see camera_kind); SourceError names it."""
    if src is None or not str(src).strip():
        raise SourceError("--camera: empty source")
    try:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    except AttributeError:      # an OpenCV build without the logging module
        pass
    return VideoSource(camera=str(src), fps=fps)


def open_source(camera=None, video=None, frames=None, fps: float | None = None,
                realtime: bool = False) -> FrameSource:
    given = [v is not None for v in (camera, video, frames)]
    if sum(given) != 1:
        raise SourceError("give exactly one of a camera, a video file or a frames folder")
    if frames is not None:
        return FolderSource(frames, fps or 30.0, realtime=realtime)
    if camera is not None:
        return open_camera(camera, fps=fps)
    return VideoSource(video=video, fps=fps)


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
        # The reader may be inside the source's read (a stalled network camera: up to its read
        # timeout). Releasing a capture while another thread reads it crashes OpenCV, so the
        # source is closed only once the reader has left; a reader still stuck past the timeout
        # is left to the end of the process (it is a daemon thread).
        self._thread.join(timeout=READ_TIMEOUT_MS / 1000.0 + 1.0)
        if not self._thread.is_alive():
            self.source.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
