"""Arun's least-squares rigid fit in 2-D (Arun, Huang and Blostein, PAMI 1987), reflection-safe.

Finds R (a proper rotation) and t minimising sum_i |R p_i + t - q_i|^2. The SVD solution
R = V U^T can be a reflection (det = -1) when the points are nearly collinear, noisy, or only two;
Arun's fix is to flip the singular vector of the smallest singular value, which gives the best
proper rotation (done here in closed form, see fit_rigid_2d). With two points the fit is exact in direction and the residual measures only the
mismatch of their separation.
"""
from __future__ import annotations

import math

import numpy as np


def fit_rigid_2d(body_pts, world_pts):
    """Best (x, y, theta_rad) mapping body points onto world points, and the RMS residual.

    body_pts, world_pts: (N, 2) with N >= 2, rows in correspondence.
    Returns (pose, rms, residuals) with residuals the per-point distances after the fit.

    In 2-D the SVD of the 2x2 cross-covariance H has a closed form: the best proper rotation's
    angle is atan2(H01 - H10, H00 + H11) (what V U^T with Arun's reflection fix comes to), so
    the fit is done in plain floats: it runs several times per frame on a handful of points,
    where numpy's per-call cost would be most of the work.
    """
    p = np.asarray(body_pts, dtype=float).reshape(-1, 2)
    q = np.asarray(world_pts, dtype=float).reshape(-1, 2)
    if len(p) != len(q) or len(p) < 2:
        raise ValueError(f"need at least 2 corresponding points, got {len(p)} and {len(q)}")
    pl, ql = p.tolist(), q.tolist()
    n = len(pl)
    pcx, pcy = sum(v[0] for v in pl) / n, sum(v[1] for v in pl) / n
    qcx, qcy = sum(v[0] for v in ql) / n, sum(v[1] for v in ql) / n
    dot = cross = 0.0
    for (px, py), (qx, qy) in zip(pl, ql):
        px, py, qx, qy = px - pcx, py - pcy, qx - qcx, qy - qcy
        dot += px * qx + py * qy
        cross += px * qy - py * qx
    th = math.atan2(cross, dot)
    c, s = math.cos(th), math.sin(th)
    tx, ty = qcx - (c * pcx - s * pcy), qcy - (s * pcx + c * pcy)
    residuals = np.array([math.hypot(tx + c * px - s * py - qx, ty + s * px + c * py - qy)
                          for (px, py), (qx, qy) in zip(pl, ql)])
    rms = math.sqrt(sum(r * r for r in residuals.tolist()) / n)
    return (tx, ty, th), rms, residuals


def transform_points(pose, body_pts):
    """Body-frame points placed at pose (x, y, theta_rad)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    p = np.asarray(body_pts, dtype=float).reshape(-1, 2)
    out = np.empty_like(p)
    out[:, 0] = x + c * p[:, 0] - s * p[:, 1]
    out[:, 1] = y + s * p[:, 0] + c * p[:, 1]
    return out
