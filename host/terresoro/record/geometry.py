"""Plain geometry for the scene: grid masks to boxes and outlines, poses to quaternions, 2-sigma
ellipses. World units are cm and degrees; Foxglove's 3-D scene is in metres (M_PER_CM)."""
from __future__ import annotations

import math

import cv2
import numpy as np

M_PER_CM = 0.01


def yaw_quaternion(theta_deg: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by theta about +z."""
    h = math.radians(theta_deg) / 2.0
    return (0.0, 0.0, math.sin(h), math.cos(h))


def mask_boxes(mask: np.ndarray, origin_cm, cell_cm: float) -> list[tuple[float, float, float, float]]:
    """Rectangles (x0, y0, x1, y1) cm covering the True cells of mask[iy, ix] (row 0 at the lowest
    y): runs along each row, a run extended upwards while the next row has the same run. A few
    dozen boxes for a drawn world, where one cube per cell would be thousands."""
    mask = np.asarray(mask, dtype=bool)
    ox, oy = origin_cm
    out, open_runs = [], {}          # (ix0, ix1) -> iy0 of the box still growing
    for iy in range(mask.shape[0] + 1):
        runs = set(_runs(mask[iy])) if iy < mask.shape[0] else set()
        for run in list(open_runs):
            if run not in runs:
                iy0 = open_runs.pop(run)
                out.append((ox + run[0] * cell_cm, oy + iy0 * cell_cm,
                            ox + run[1] * cell_cm, oy + iy * cell_cm))
        for run in runs:
            open_runs.setdefault(run, iy)
    return out


def _runs(row: np.ndarray):
    d = np.diff(np.concatenate(([0], row.astype(np.int8), [0])))
    return zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist())


def mask_outlines(mask: np.ndarray, origin_cm, cell_cm: float) -> list[np.ndarray]:
    """Closed outlines (N x 2, cm, through cell centres) of the True regions of mask[iy, ix]."""
    m = np.ascontiguousarray(np.asarray(mask, dtype=np.uint8))
    contours, _ = cv2.findContours(m, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
    ox, oy = origin_cm
    return [np.column_stack((ox + (c[:, 0, 0] + 0.5) * cell_cm, oy + (c[:, 0, 1] + 0.5) * cell_cm))
            for c in contours if len(c) >= 2]


def ellipse_points(x_cm: float, y_cm: float, cov, k: float = 2.0, n: int = 36) -> np.ndarray | None:
    """The k-sigma ellipse (n x 2, cm) of the position block of cov (2x2, or 3x3 over x, y, theta;
    a flat list of 4 or 9 is read row by row); None if cov is not a usable covariance."""
    try:
        c = np.asarray(cov, dtype=float)
        if c.ndim == 1 and c.size in (4, 9):
            c = c.reshape(int(math.isqrt(c.size)), -1)
        c = c[:2, :2]
        if c.shape != (2, 2) or not np.all(np.isfinite(c)):
            return None
        vals, vecs = np.linalg.eigh((c + c.T) / 2.0)
    except (ValueError, TypeError, IndexError, np.linalg.LinAlgError):
        return None
    if vals.min() < -1e-9:
        return None
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    unit = np.column_stack((np.cos(a), np.sin(a))) * (k * np.sqrt(np.maximum(vals, 0.0)))
    return unit @ vecs.T + np.array([x_cm, y_cm])
