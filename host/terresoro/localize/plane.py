"""Image pixels <-> world cm on the floor plane, and the calibration file that holds the mapping.

World frame (shared with the planner and the simulator): x right, y up, origin at the bottom-left
corner of the camera image, cm. Pixel centres are integer (u right, v down).

* Plain scale, ``s`` px per cm, image height ``H``:
  x = (u + 0.5) / s,  y = (H - v - 0.5) / s.
* Homography: a 3x3 from (undistorted) image pixels to world cm, from ``terresoro calibrate plane``.

Calibration file (YAML), every section optional but at least one mapping for localization::

    camera:                      # from `terresoro calibrate camera`
      image_size: [W, H]
      matrix: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
      dist: [k1, k2, p1, p2, k3]
      rms_px: 0.21
    plane:                       # from `terresoro calibrate plane`
      homography_px_to_cm: [[...], [...], [...]]
      # or:  px_per_cm: 9.40609   (with image_size)
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from terresoro.docfile import read_yaml
from terresoro.outfile import atomic_write


# A plain scale beyond this is not a camera over an arena: a 1920 px frame would see under 2 cm of
# floor (the paper's camera: 9.4 px/cm). 1e300 overflowed the marker gates (an internal error).
MAX_PX_PER_CM = 1000.0       # [px/cm]


class CalibrationError(ValueError):
    """A calibration file that cannot be used; the message names the file and the field."""


class PlaneMapping:
    """Interface: ``to_world(px (N,2)) -> (N,2) cm`` and ``to_pixels(cm (N,2)) -> (N,2) px``."""

    px_per_cm: float  # local scale, for gates expressed in cm

    def to_world(self, px):
        raise NotImplementedError

    def to_pixels(self, cm):
        raise NotImplementedError


@dataclass
class ScaleMapping(PlaneMapping):
    px_per_cm: float
    image_height: int

    def to_world(self, px):
        px = np.asarray(px, dtype=float).reshape(-1, 2)
        return np.column_stack([(px[:, 0] + 0.5) / self.px_per_cm,
                                (self.image_height - px[:, 1] - 0.5) / self.px_per_cm])

    def to_pixels(self, cm):
        cm = np.asarray(cm, dtype=float).reshape(-1, 2)
        return np.column_stack([cm[:, 0] * self.px_per_cm - 0.5,
                                self.image_height - 0.5 - cm[:, 1] * self.px_per_cm])


class HomographyMapping(PlaneMapping):
    def __init__(self, homography_px_to_cm):
        h = np.asarray(homography_px_to_cm, dtype=float)
        if h.shape != (3, 3) or not np.all(np.isfinite(h)) or abs(np.linalg.det(h)) < 1e-18:
            raise ValueError(f"a homography must be an invertible 3x3 matrix, got {h.tolist()}")
        self.h = h / h[2, 2] if abs(h[2, 2]) > 1e-12 else h
        self.h_inv = np.linalg.inv(self.h)
        # Local scale at the image origin region: used only to turn gates in cm into pixels.
        self.px_per_cm = 1.0 / np.sqrt(abs(np.linalg.det(self.h[:2, :2])))

    @staticmethod
    def _apply(m, pts):
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        q = pts @ m[:, :2].T + m[:, 2]
        return q[:, :2] / q[:, 2:3]

    def to_world(self, px):
        return self._apply(self.h, px)

    def to_pixels(self, cm):
        return self._apply(self.h_inv, cm)


@dataclass
class CameraModel:
    """Pinhole intrinsics and distortion; undistorts marker centroids (not whole frames: cheaper)."""
    matrix: np.ndarray
    dist: np.ndarray
    image_size: tuple[int, int] | None = None
    rms_px: float | None = None

    def undistort_points(self, px):
        px = np.asarray(px, dtype=np.float64).reshape(-1, 1, 2)
        if len(px) == 0:
            return px.reshape(0, 2)
        return cv2.undistortPoints(px, self.matrix, self.dist, P=self.matrix).reshape(-1, 2)

    def distort_points(self, px):
        """Inverse of undistort_points: where an undistorted pixel appears in the raw frame."""
        px = np.asarray(px, dtype=np.float64).reshape(-1, 2)
        if len(px) == 0:
            return px
        k_inv = np.linalg.inv(self.matrix)
        norm = np.column_stack([px, np.ones(len(px))]) @ k_inv.T
        pts3 = norm / norm[:, 2:3]
        out, _ = cv2.projectPoints(pts3.reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                                   self.matrix, self.dist)
        return out.reshape(-1, 2)


@dataclass
class Calibration:
    camera: CameraModel | None = None
    plane: PlaneMapping | None = None
    image_size: tuple[int, int] | None = None   # (W, H) of the frames it was made for

    def require_plane(self, path) -> PlaneMapping:
        if self.plane is None:
            raise CalibrationError(f"{path}: no 'plane' section (run `terresoro calibrate plane`):"
                                   f" world centimetres need the floor plane's mapping")
        return self.plane


def _matrix(path, raw, key, shape):
    try:
        m = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise CalibrationError(f"{path}: '{key}' must be a {shape[0]}x{shape[1]} matrix of numbers") from None
    if m.shape != shape:
        raise CalibrationError(f"{path}: '{key}' must be {shape[0]}x{shape[1]}, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise CalibrationError(f"{path}: '{key}' holds a non-finite number")
    return m


def _size(path, raw, key):
    """[W, H] in pixels, both whole numbers >= 1; None when absent."""
    if raw is None:
        return None
    if (not isinstance(raw, (list, tuple)) or len(raw) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in raw)):
        raise CalibrationError(f"{path}: '{key}' must be [W, H] in whole pixels >= 1, got {raw!r}")
    return (int(raw[0]), int(raw[1]))


def load_calibration(path) -> Calibration:
    path = Path(path)
    data = read_yaml(path, "calibration", CalibrationError)
    if not isinstance(data, dict) or not ({"camera", "plane"} & set(data)):
        raise CalibrationError(f"{path}: needs a 'camera' or a 'plane' section")
    cal = Calibration()
    if "camera" in data:
        c = data["camera"]
        if not isinstance(c, dict) or "matrix" not in c:
            raise CalibrationError(f"{path}: 'camera' must hold 'matrix' (and 'dist')")
        dist = np.array(c.get("dist", [0, 0, 0, 0, 0]), dtype=float).ravel()
        if dist.size not in (4, 5, 8, 12, 14):
            raise CalibrationError(f"{path}: 'camera.dist' must have 4, 5, 8, 12 or 14 numbers, got {dist.size}")
        if not np.all(np.isfinite(dist)):
            raise CalibrationError(f"{path}: 'camera.dist' holds a non-finite number")
        k = _matrix(path, c["matrix"], "camera.matrix", (3, 3))
        if not (k[0, 0] > 0 and k[1, 1] > 0 and np.allclose(k[2], [0, 0, 1]) and k[1, 0] == 0):
            raise CalibrationError(f"{path}: 'camera.matrix' must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]"
                                   f" with fx, fy > 0, got {k.tolist()}")
        cal.camera = CameraModel(k, dist, _size(path, c.get("image_size"), "camera.image_size"),
                                 c.get("rms_px"))
    if "plane" in data:
        p = data["plane"]
        if not isinstance(p, dict):
            raise CalibrationError(f"{path}: 'plane' must be a mapping")
        if "homography_px_to_cm" in p:
            h = _matrix(path, p["homography_px_to_cm"], "plane.homography_px_to_cm", (3, 3))
            try:
                cal.plane = HomographyMapping(h)
            except ValueError as exc:
                raise CalibrationError(f"{path}: plane.homography_px_to_cm: {exc}") from None
        elif "px_per_cm" in p:
            size = p.get("image_size") or data.get("camera", {}).get("image_size")
            if not size:
                raise CalibrationError(f"{path}: 'plane.px_per_cm' needs 'plane.image_size: [W, H]'")
            size = _size(path, size, "plane.image_size")
            scale = p["px_per_cm"]
            if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not 0 < scale <= MAX_PX_PER_CM:
                raise CalibrationError(f"{path}: 'plane.px_per_cm' must be a number in (0, {MAX_PX_PER_CM:g}],"
                                       f" got {scale!r}")
            cal.plane = ScaleMapping(float(scale), size[1])
        else:
            raise CalibrationError(f"{path}: 'plane' needs 'homography_px_to_cm' or 'px_per_cm'")
    sizes = {}
    for section in ("camera", "plane"):
        raw = (data.get(section) or {}).get("image_size") if isinstance(data.get(section), dict) else None
        if raw is not None:
            try:
                w, h = (int(v) for v in raw)
            except (TypeError, ValueError):
                raise CalibrationError(f"{path}: '{section}.image_size' must be [W, H] in pixels") from None
            if w <= 0 or h <= 0:
                raise CalibrationError(f"{path}: '{section}.image_size' must be positive, got {raw}")
            sizes[section] = (w, h)
    if len(set(sizes.values())) > 1:
        raise CalibrationError(f"{path}: camera.image_size {sizes['camera']} and plane.image_size "
                               f"{sizes['plane']} differ")
    cal.image_size = next(iter(sizes.values()), None)
    return cal


def save_calibration(path, camera: CameraModel | None = None, homography=None, extra=None,
                     image_size=None):
    data = {}
    if camera is not None:
        data["camera"] = {"matrix": np.asarray(camera.matrix).tolist(),
                          "dist": np.asarray(camera.dist).ravel().tolist()}
        if camera.image_size:
            data["camera"]["image_size"] = list(camera.image_size)
        if camera.rms_px is not None:
            data["camera"]["rms_px"] = float(camera.rms_px)
    if homography is not None:
        data["plane"] = {"homography_px_to_cm": np.asarray(homography, dtype=float).tolist()}
        size = image_size or (camera.image_size if camera is not None else None)
        if size:
            data["plane"]["image_size"] = [int(v) for v in size]
    if extra:
        data.update(extra)
    atomic_write(path, yaml.safe_dump(data, sort_keys=False))


def make_mapping(to_world, image_height: int | None = None) -> PlaneMapping:
    """A PlaneMapping from what a caller has: a mapping, a 3x3 homography, or px per cm."""
    if isinstance(to_world, PlaneMapping):
        return to_world
    if np.isscalar(to_world):
        if image_height is None:
            raise ValueError("a px-per-cm scale needs the image height")
        if not float(to_world) > 0:
            raise ValueError(f"px per cm must be positive, got {to_world}")
        return ScaleMapping(float(to_world), int(image_height))
    return HomographyMapping(to_world)


def sample_grid(width: int, height: int, step: int):
    """Every ``step``-th pixel coordinate along each axis, the last pixel included:
    (us, vs), for maps computed exactly there and interpolated in between (interpolate_grid)."""
    us = np.append(np.arange(0, width - 1, step, dtype=np.float64), width - 1)
    vs = np.append(np.arange(0, height - 1, step, dtype=np.float64), height - 1)
    return us, vs


def interpolate_grid(us, vs, grid, width: int, height: int) -> np.ndarray:
    """Bilinear interpolation of ``grid`` (len(vs), len(us)), given at the pixels of
    sample_grid, at every pixel of a width x height image. For smooth maps (a homography, a lens
    polynomial) this is off by far less than a pixel at a fraction of the exact cost."""
    x = np.arange(width, dtype=np.float64)
    y = np.arange(height, dtype=np.float64)
    ix = np.clip(np.searchsorted(us, x, side="right") - 1, 0, len(us) - 2)
    iy = np.clip(np.searchsorted(vs, y, side="right") - 1, 0, len(vs) - 2)
    fx = ((x - us[ix]) / (us[ix + 1] - us[ix]))[None, :]
    fy = ((y - vs[iy]) / (vs[iy + 1] - vs[iy]))[:, None]
    g00, g01 = grid[np.ix_(iy, ix)], grid[np.ix_(iy, ix + 1)]
    g10, g11 = grid[np.ix_(iy + 1, ix)], grid[np.ix_(iy + 1, ix + 1)]
    return (g00 * (1 - fx) + g01 * fx) * (1 - fy) + (g10 * (1 - fx) + g11 * fx) * fy
