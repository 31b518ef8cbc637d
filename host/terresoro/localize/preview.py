"""Drawing an estimate on its frame (for `terresoro localize --preview` and debugging)."""
from __future__ import annotations

import cv2
import numpy as np

_COLOURS = {"tracking": (0, 200, 0), "reacquired": (0, 200, 255), "lost": (0, 0, 255)}


def draw_estimate(frame, est):
    """A copy of frame with the markers (seen: filled, rebuilt: ring), the heading and status."""
    out = frame.copy()
    colour = _COLOURS.get(est.status, (255, 255, 255))
    if est.pose is not None:
        pts = est.image_points
        for (u, v), seen in zip(pts, est.observed):
            c = (int(round(u)), int(round(v)))
            if seen:
                cv2.circle(out, c, 4, colour, -1, cv2.LINE_AA)
            else:
                cv2.circle(out, c, 7, (0, 255, 255), 2, cv2.LINE_AA)
        centre = np.array(est.centre_px)
        th = np.radians(est.pose[2])
        tip = centre + 40 * np.array([np.cos(th), -np.sin(th)])   # image v grows downwards
        cv2.arrowedLine(out, tuple(int(round(v)) for v in centre), tuple(int(round(v)) for v in tip),
                        colour, 2, cv2.LINE_AA, tipLength=0.3)
        text = (f"{est.status} x {est.pose[0]:.1f} y {est.pose[1]:.1f} cm "
                f"th {est.pose[2]:.1f} deg  markers {est.markers_visible}")
    else:
        text = "lost"
    cv2.putText(out, f"t {est.t_s:.2f} s  {text}", (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8,
                colour, 2, cv2.LINE_AA)
    return out
