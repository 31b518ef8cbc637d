"""video.mp4 of the camera frames with the localizer's pose drawn on (half size, mp4v)."""
from __future__ import annotations

import cv2


class VideoWriter:
    def __init__(self, path, fps: float, scale: float = 0.5):
        self.path, self.fps, self.scale = str(path), fps, scale
        self._w = None

    def write(self, frame, est) -> None:
        img = cv2.resize(frame.image, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_AREA)
        if self._w is None:
            self._w = cv2.VideoWriter(self.path, cv2.VideoWriter_fourcc(*"mp4v"), self.fps,
                                      (img.shape[1], img.shape[0]))
        if est.ok:
            for u, v in est.image_points:
                cv2.circle(img, (int(u * self.scale), int(v * self.scale)), 4, (0, 255, 255), 1)
        text = f"t={frame.t_s:6.1f}s {est.status}"
        cv2.putText(img, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        self._w.write(img)

    def close(self) -> None:
        if self._w is not None:
            self._w.release()
