"""Calibration targets the twin shows on request, as a lab lays them out on the bench.

* ``ReferenceMarks``: black discs on white rings, flat on the floor at known world points (a
  lab tapes such marks at measured positions). ``terresoro calibrate plane`` takes their pixel
  positions and world positions.
* ``Chessboard``: a printed board held at a sequence of tilts and places in the camera's view,
  one every ``period_s`` (a lab waves the board round the arena), for
  ``terresoro calibrate camera``. Rendered by casting each camera pixel's ray onto the board's
  plane (2 x 2 rays per pixel for anti-aliased edges), through the same lens model as the floor.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

MARK_RADIUS_CM = 1.0
MARK_RING_CM = 1.8
MARK_FRACTIONS_X = (0.08, 0.5, 0.92)
MARK_FRACTIONS_Y = (0.1, 0.5, 0.9)
BOARD_BLACK, BOARD_WHITE = 25.0, 235.0


@dataclass
class ReferenceMarks:
    world_cm: np.ndarray
    radius_cm: float = MARK_RADIUS_CM

    @classmethod
    def for_world(cls, size_cm) -> "ReferenceMarks":
        w, h = size_cm
        pts = [(fx * w, fy * h) for fy in MARK_FRACTIONS_Y for fx in MARK_FRACTIONS_X]
        return cls(np.round(np.array(pts, dtype=float), 1))

    def draw(self, ortho, camera) -> None:
        """Paint the marks onto an ortho frame of ``camera`` (an OverheadCamera)."""
        s = camera.s
        for u, v in camera.world_to_px(self.world_cm):
            c = (int(round(u * 16)), int(round(v * 16)))
            cv2.circle(ortho, c, int(round(MARK_RING_CM * s * 16)), (240, 240, 240), -1, cv2.LINE_AA, 4)
            cv2.circle(ortho, c, int(round(self.radius_cm * s * 16)), (15, 15, 15), -1, cv2.LINE_AA, 4)


def _rot(axis, deg):
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


class Chessboard:
    """``inner`` = (cols, rows) inner corners, ``square_cm``; views spread over the arena."""

    def __init__(self, inner=(9, 6), square_cm: float = 4.0, period_s: float = 1.0):
        self.inner = inner
        self.square_cm = float(square_cm)
        self.period_s = float(period_s)
        self._t_restart = 0.0
        self._cache = {}
        self._views = None

    def restart(self, t_s: float) -> None:
        self._t_restart = t_s

    def views(self, view):
        """Board poses (origin of the squares' corner, axes e1, e2 in world cm) for a camera."""
        if self._views is None:
            w_cm = float(view.pixels_to_floor(np.array([[view.size[0] - 1, view.size[1] / 2]]))[0, 0])
            centre = view.pixels_to_floor(np.array([[view.size[0] / 2, view.size[1] / 2]]))[0]
            out = []
            tilts = [(0, 0), (30, 0), (-30, 0), (0, 30), (0, -30), (25, 25), (-25, 25), (25, -25),
                     (-25, -25), (35, 10), (10, -35), (-20, 0)]
            cols, rows = self.inner
            bw, bh = (cols + 1) * self.square_cm, (rows + 1) * self.square_cm
            spread_x = 0.33 * max(w_cm - centre[0], 40.0)
            spread_y = 0.55 * spread_x
            places = [(0, 0), (-1, -1), (1, -1), (1, 1), (-1, 1), (0, -1), (0, 1), (-1, 0), (1, 0),
                      (-0.5, 0.5), (0.5, -0.5), (0.5, 0.5)]
            for (ax, ay), (px, py) in zip(tilts, places):
                r = _rot("z", 7 * px - 5 * py) @ _rot("x", ax) @ _rot("y", ay)
                e1, e2 = r[:, 0], r[:, 1]
                mid = np.array([centre[0] + px * spread_x, centre[1] + py * spread_y, 25.0])
                origin = mid - 0.5 * bw * e1 - 0.5 * bh * e2
                out.append((origin, e1, e2))
            self._views = out
        return self._views

    def corners_world(self, k, view):
        """The inner corners of view k in world cm (N, 3), rows then columns as OpenCV finds them."""
        origin, e1, e2 = self.views(view)[k]
        cols, rows = self.inner
        pts = [origin + (i + 1) * self.square_cm * e1 + (j + 1) * self.square_cm * e2
               for j in range(rows) for i in range(cols)]
        return np.array(pts)

    def _patch(self, k, view):
        if k in self._cache:
            return self._cache[k]
        origin, e1, e2 = self.views(view)[k]
        cols, rows = self.inner
        n1, n2 = cols + 1, rows + 1
        margin = 0.6 * self.square_cm
        outline = np.array([origin + a * e1 + b * e2
                            for a in (-margin, n1 * self.square_cm + margin)
                            for b in (-margin, n2 * self.square_cm + margin)])
        px = view.project_3d(outline)
        w, h = view.size
        x0, y0 = (int(max(0, math.floor(v) - 2)) for v in px.min(axis=0))
        x1, y1 = int(min(w, math.ceil(px[:, 0].max()) + 3)), int(min(h, math.ceil(px[:, 1].max()) + 3))
        if x1 <= x0 or y1 <= y0:
            self._cache[k] = None
            return None
        ss = 2
        u = x0 + (np.arange((x1 - x0) * ss) + 0.5) / ss - 0.5
        v = y0 + (np.arange((y1 - y0) * ss) + 0.5) / ss - 0.5
        uu, vv = np.meshgrid(u, v)
        pts = np.column_stack([uu.ravel(), vv.ravel()]).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-9)
        norm = cv2.undistortPoints(pts, view.matrix, view.dist, None, None, None, crit).reshape(-1, 2)
        d = np.column_stack([norm, np.ones(len(norm))]) @ view.mount.rotation
        c = view.mount.centre_cm
        n = np.cross(e1, e2)
        lam = ((origin - c) @ n) / (d @ n)
        x = c + lam[:, None] * d - origin
        a, b = x @ e1, x @ e2
        on_board = (a >= -margin) & (a <= n1 * self.square_cm + margin) & \
                   (b >= -margin) & (b <= n2 * self.square_cm + margin) & (lam > 0)
        ia, ib = np.floor(a / self.square_cm), np.floor(b / self.square_cm)
        in_squares = (ia >= 0) & (ia < n1) & (ib >= 0) & (ib < n2)
        black = in_squares & (((ia + ib) % 2) == 0)
        value = np.where(black, BOARD_BLACK, BOARD_WHITE)
        shape = ((y1 - y0), ss, (x1 - x0), ss)
        cover = on_board.reshape(shape).mean(axis=(1, 3)).astype(np.float32)
        val = (value * on_board).reshape(shape).mean(axis=(1, 3)).astype(np.float32)
        self._cache[k] = ((x0, y0, x1, y1), cover, val)
        return self._cache[k]

    def current(self, t_s: float, view) -> int:
        return int(max(0.0, t_s - self._t_restart) / self.period_s) % len(self.views(view))

    def draw(self, image, view, t_s: float):
        if view is None:
            return image
        k = self.current(t_s, view)
        patch = self._patch(k, view)
        if patch is None:
            return image
        (x0, y0, x1, y1), cover, val = patch
        roi = image[y0:y1, x0:x1].astype(np.float32)
        out = roi * (1.0 - cover[..., None]) + val[..., None]
        image = image.copy()
        image[y0:y1, x0:x1] = np.clip(out, 0, 255).astype(np.uint8)
        return image
