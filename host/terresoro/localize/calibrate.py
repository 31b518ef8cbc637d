"""Calibration: marker colour ranges from a sample frame, camera intrinsics from chessboard
images, the floor-plane homography from four (or more) known points."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .plane import CameraModel


@dataclass
class ColourRanges:
    low: tuple[int, int, int]
    high: tuple[int, int, int]
    marker_pixels: int          # sampled pixels inside the range
    other_pixels: int           # pixels elsewhere in the frame that the range also accepts


def colours_from_samples(frame, points_px, radius_px: float, hue_margin: int = 6,
                         sat_margin: int = 40, value_floor: float = 0.45) -> ColourRanges:
    """OpenCV HSV ranges covering the marker pixels around the given centres.

    Hue: the 2nd..98th percentile widened by ``hue_margin``; saturation from the 2nd percentile
    less ``sat_margin``; value from ``value_floor`` times the 2nd percentile (so a dimmer light
    still passes) up to 255. Also counts what else in the frame falls in the range, so a range
    that would also pick up the floor or an obstacle is visible at once.
    """
    if frame is None or frame.ndim != 3:
        raise ValueError("the sample frame must be a BGR image")
    pts = np.asarray(points_px, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError("give at least one marker centre")
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    h, w = hsv.shape[:2]
    sample = np.zeros((h, w), np.uint8)
    for u, v in pts:
        if not (0 <= u < w and 0 <= v < h):
            raise ValueError(f"marker centre ({u:.0f}, {v:.0f}) is outside the {w}x{h} frame")
        cv2.circle(sample, (int(round(u)), int(round(v))), max(1, int(radius_px * 0.7)), 255, -1)
    px = hsv[sample > 0].astype(int)
    hue = px[:, 0]
    if hue.min() < 8 and hue.max() > 170:
        raise ValueError("the marker hue wraps round 0 (red); OpenCV's inRange cannot take a "
                         "wrapping range: use markers of another colour")
    lo = np.percentile(px, 2, axis=0)
    hi = np.percentile(px, 98, axis=0)
    low = (int(max(0, lo[0] - hue_margin)), int(max(0, lo[1] - sat_margin)),
           int(max(0, value_floor * lo[2])))
    high = (int(min(179, hi[0] + hue_margin)), 255, 255)
    mask = cv2.inRange(hsv, np.array(low, np.uint8), np.array(high, np.uint8))
    near = cv2.dilate(sample, np.ones((5, 5), np.uint8), iterations=max(1, int(radius_px / 2)))
    return ColourRanges(low, high, int(np.count_nonzero(mask & sample)),
                        int(np.count_nonzero(mask & ~near)))


@dataclass
class CameraCalibration:
    camera: CameraModel
    rms_px: float
    used: list[str]           # names of the images where the board was found
    rejected: list[str]


def camera_from_chessboards(images: list[tuple[str, np.ndarray]], inner_corners: tuple[int, int],
                            square_mm: float) -> CameraCalibration:
    """Intrinsics and distortion from views of a chessboard (``inner_corners`` = (cols, rows))."""
    cols, rows = inner_corners
    obj = np.zeros((cols * rows, 3), np.float32)
    obj[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * float(square_mm)
    obj_pts, img_pts, used, rejected = [], [], [], []
    size = None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
    for name, img in images:
        grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
        if size is None:
            size = grey.shape[::-1]
        elif grey.shape[::-1] != size:
            raise ValueError(f"{name}: {grey.shape[1]}x{grey.shape[0]} differs from the first "
                             f"image's {size[0]}x{size[1]}")
        found, corners = cv2.findChessboardCorners(grey, (cols, rows))
        if not found:
            rejected.append(name)
            continue
        corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), criteria)
        obj_pts.append(obj)
        img_pts.append(corners)
        used.append(name)
    if len(used) < 3:
        raise ValueError(f"the {cols}x{rows} board was found in {len(used)} of {len(images)} "
                         f"images; need at least 3 (check --board: inner corners, cols x rows)")
    rms, k, dist, _, _ = cv2.calibrateCamera(obj_pts, img_pts, size, None, None)
    return CameraCalibration(CameraModel(k, dist.ravel(), tuple(size), float(rms)), float(rms),
                             used, rejected)


def plane_from_points(image_px, world_cm):
    """Homography image px -> world cm from >= 4 correspondences; returns (H, rms_cm)."""
    src = np.asarray(image_px, dtype=np.float64).reshape(-1, 2)
    dst = np.asarray(world_cm, dtype=np.float64).reshape(-1, 2)
    if len(src) != len(dst):
        raise ValueError(f"{len(src)} image points but {len(dst)} world points")
    if len(src) < 4:
        raise ValueError(f"a plane homography needs at least 4 point pairs, got {len(src)}")
    for name, pts in (("image", src), ("world", dst)):
        # Three of four on a line leave the homography undetermined.
        a = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
        if a[-1] < 1e-6 * max(a[0], 1e-12):
            raise ValueError(f"the {name} points are collinear")
    h, _ = cv2.findHomography(src, dst, 0)
    if h is None:
        raise ValueError("no homography fits these points (are three of them on one line?)")
    q = np.column_stack([src, np.ones(len(src))]) @ h.T
    err = np.linalg.norm(q[:, :2] / q[:, 2:3] - dst, axis=1)
    return h, float(np.sqrt(np.mean(err ** 2)))
