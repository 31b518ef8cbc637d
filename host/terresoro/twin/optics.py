"""The twin's overhead camera: a pinhole camera with lens distortion over the floor plane.

The simulator's renderer (``sim.camera.OverheadCamera``) paints the floor square-on, at a plain
scale (an *ortho* image, world frame as in docs/localization.md). A real camera is mounted
somewhere above the arena, tilted a little, and its lens bends straight lines. ``CameraView``
turns the ortho image into what such a camera sees: for every pixel of the camera, the ray
through it (distortion removed with OpenCV's own model, so ``calibrate camera`` can recover the
same numbers) meets the floor at a world point, and the ortho image is sampled there
(``cv2.remap``, maps computed once). Everything lies on the floor plane (z = 0): the hub's
markers sit a few cm higher on the robot, which a real camera sees with some parallax; the
twin does not model that.

Camera frame: x right and y down in the image, z along the optical axis. World: x right, y up,
z up from the floor, cm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from terresoro.localize.plane import interpolate_grid, sample_grid

DEFAULT_SIZE = (1920, 1080)
DEFAULT_DISTORTION = (-0.12, 0.03, 0.0, 0.0, 0.0)   # k1 k2 p1 p2 k3: a mild barrel, like a webcam
# The default mount: not square over the arena, so a calibration is needed.
DEFAULT_TILT_DEG = (-5.0, 9.0, 4.0)                   # roll, pitch, yaw of the camera
DEFAULT_HEIGHT_CM = 180.0
FIT_MARGIN = 0.94                                     # the arena fills this much of the frame
MAP_STEP = 8                                          # px between exactly computed map points


def _rot(axis: str, deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


# A camera looking straight down: image x = world x, image y = world -y, optical axis = world -z.
_DOWN = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])


@dataclass
class Mount:
    """Where the camera is: rotation world -> camera and the camera centre in world cm."""
    rotation: np.ndarray
    centre_cm: np.ndarray

    @classmethod
    def aimed(cls, target_cm, height_cm: float, roll_deg: float, pitch_deg: float,
              yaw_deg: float) -> "Mount":
        """Tilted by roll/pitch/yaw from straight down, its optical axis through ``target_cm``
        on the floor, ``height_cm`` above it."""
        r = _rot("z", yaw_deg) @ _rot("y", pitch_deg) @ _rot("x", roll_deg) @ _DOWN
        axis_w = r.T @ np.array([0.0, 0.0, 1.0])
        if axis_w[2] >= -1e-6:
            raise ValueError("the camera must look down at the floor")
        mu = height_cm / -axis_w[2]
        centre = np.array([target_cm[0], target_cm[1], 0.0]) - mu * axis_w
        return cls(r, centre)

    @property
    def rvec_tvec(self):
        rvec, _ = cv2.Rodrigues(self.rotation)
        return rvec.ravel(), -self.rotation @ self.centre_cm


class CameraView:
    """World floor -> this camera's raw (distorted) pixels, and the ortho -> camera remap."""

    def __init__(self, mount: Mount, matrix, dist, size=DEFAULT_SIZE):
        self.mount = mount
        self.matrix = np.asarray(matrix, dtype=float)
        self.dist = np.asarray(dist, dtype=float).ravel()
        self.size = (int(size[0]), int(size[1]))
        self._maps = None

    @classmethod
    def from_dict(cls, d: dict) -> "CameraView":
        """The camera as ``as_dict`` (and the twin's /camera) describes it."""
        return cls(Mount(np.asarray(d["rotation"], float), np.asarray(d["centre_cm"], float)),
                   d["matrix"], d["dist"], tuple(d["image_size"]))

    @classmethod
    def fitted(cls, world_size_cm, size=DEFAULT_SIZE, dist=DEFAULT_DISTORTION,
               tilt_deg=DEFAULT_TILT_DEG, height_cm=DEFAULT_HEIGHT_CM, focal_px=None):
        """The default mount over an arena of ``world_size_cm``: aimed at its centre, the focal
        length chosen so the whole arena is in view (FIT_MARGIN of the frame)."""
        w_cm, h_cm = world_size_cm
        mount = Mount.aimed((w_cm / 2, h_cm / 2), height_cm, *tilt_deg)
        w, h = size
        if focal_px is None:
            corners = np.array([[0, 0, 0], [w_cm, 0, 0], [w_cm, h_cm, 0], [0, h_cm, 0]], float)
            cam = (mount.rotation @ (corners - mount.centre_cm).T).T
            xn, yn = cam[:, 0] / cam[:, 2], cam[:, 1] / cam[:, 2]
            focal_px = min(FIT_MARGIN * (w / 2) / np.abs(xn).max(),
                           FIT_MARGIN * (h / 2) / np.abs(yn).max())
        k = np.array([[focal_px, 0, (w - 1) / 2], [0, focal_px, (h - 1) / 2], [0, 0, 1]])
        return cls(mount, k, dist, size)

    # ---- geometry -------------------------------------------------------------------------
    def project(self, world_xy_cm) -> np.ndarray:
        """Raw (distorted) pixel positions of floor points."""
        xy = np.asarray(world_xy_cm, dtype=float).reshape(-1, 2)
        pts = np.column_stack([xy, np.zeros(len(xy))]).reshape(-1, 1, 3)
        rvec, tvec = self.mount.rvec_tvec
        px, _ = cv2.projectPoints(pts, rvec, tvec, self.matrix, self.dist)
        return px.reshape(-1, 2)

    def project_3d(self, pts_cm) -> np.ndarray:
        pts = np.asarray(pts_cm, dtype=float).reshape(-1, 1, 3)
        rvec, tvec = self.mount.rvec_tvec
        px, _ = cv2.projectPoints(pts, rvec, tvec, self.matrix, self.dist)
        return px.reshape(-1, 2)

    def homography_px_to_cm(self) -> np.ndarray:
        """Undistorted pixels -> floor cm (the truth `calibrate plane` should find)."""
        r, t = self.mount.rotation, -self.mount.rotation @ self.mount.centre_cm
        h = self.matrix @ np.column_stack([r[:, 0], r[:, 1], t])   # floor cm -> undistorted px
        h = np.linalg.inv(h)
        return h / h[2, 2]

    def floor_scale_px_per_cm(self) -> float:
        """The largest scale at which the camera sees the floor (for the ortho image's scale)."""
        w, h = self.size
        grid = np.array([[u, v] for u in np.linspace(0, w - 1, 9) for v in np.linspace(0, h - 1, 9)])
        world = self.pixels_to_floor(grid)
        near = self.pixels_to_floor(grid + [1.0, 0.0])
        return float(1.0 / np.min(np.hypot(*(near - world).T)))

    def pixels_to_floor(self, px, allow_behind: bool = False) -> np.ndarray:
        """Floor points (cm) seen at raw pixels; NaN for rays that miss the floor (if allowed)."""
        px = np.asarray(px, dtype=np.float64).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-9)
        norm = cv2.undistortPoints(px, self.matrix, self.dist, None, None, None, crit).reshape(-1, 2)
        d = np.column_stack([norm, np.ones(len(norm))]) @ self.mount.rotation
        c = self.mount.centre_cm
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = -c[2] / d[:, 2]
        out = c[:2] + lam[:, None] * d[:, :2]
        if allow_behind:
            out[~(lam > 0)] = np.nan
        return out

    # ---- the picture ----------------------------------------------------------------------
    def maps(self, ortho_px_per_cm: float, ortho_height_px: int):
        """cv2.remap maps: camera pixel -> ortho pixel (computed once).

        The floor point of every MAP_STEP-th pixel is computed exactly and the maps are
        interpolated between them: they are smooth (a homography and a lens polynomial), so
        bilinear interpolation over a few pixels is off by far less than a pixel, and start-up
        takes a fraction of the time of undistorting every pixel."""
        key = (float(ortho_px_per_cm), int(ortho_height_px))
        if self._maps is None or self._maps[0] != key:
            w, h = self.size
            us, vs = sample_grid(w, h, MAP_STEP)
            uu, vv = np.meshgrid(us, vs)
            floor = self.pixels_to_floor(np.column_stack([uu.ravel(), vv.ravel()]), allow_behind=True)
            gx = (floor[:, 0] * ortho_px_per_cm - 0.5).reshape(uu.shape)
            gy = (ortho_height_px - 0.5 - floor[:, 1] * ortho_px_per_cm).reshape(uu.shape)
            mx = interpolate_grid(us, vs, gx, w, h).astype(np.float32)
            my = interpolate_grid(us, vs, gy, w, h).astype(np.float32)
            bad = ~np.isfinite(mx) | ~np.isfinite(my)
            mx[bad], my[bad] = -1e6, -1e6
            m1, m2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
            self._maps = (key, m1, m2)
        return self._maps[1], self._maps[2]

    def view(self, ortho, ortho_px_per_cm: float, border_bgr=(40, 40, 40)) -> np.ndarray:
        m1, m2 = self.maps(ortho_px_per_cm, ortho.shape[0])
        return cv2.remap(ortho, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=border_bgr)

    def as_dict(self) -> dict:
        return {"image_size": list(self.size), "matrix": self.matrix.tolist(),
                "dist": self.dist.tolist(), "homography_px_to_cm": self.homography_px_to_cm().tolist(),
                "centre_cm": self.mount.centre_cm.tolist(), "rotation": self.mount.rotation.tolist()}

