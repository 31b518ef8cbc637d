"""Arun's least-squares rigid fit in 2-D (Arun, Huang and Blostein, PAMI 1987), reflection-safe.

Finds R (a proper rotation) and t minimising sum_i |R p_i + t - q_i|^2. The SVD solution
R = V U^T can be a reflection (det = -1) when the points are nearly collinear, noisy, or only two;
Arun's fix is to flip the singular vector of the smallest singular value, which gives the best
proper rotation. With two points the fit is exact in direction and the residual measures only the
mismatch of their separation.
"""
from __future__ import annotations

import math

import numpy as np


def fit_rigid_2d(body_pts, world_pts):
    """Best (x, y, theta_rad) mapping body points onto world points, and the RMS residual.

    body_pts, world_pts: (N, 2) with N >= 2, rows in correspondence.
    Returns (pose, rms, residuals) with residuals the per-point distances after the fit.
    """
    p = np.asarray(body_pts, dtype=float).reshape(-1, 2)
    q = np.asarray(world_pts, dtype=float).reshape(-1, 2)
    if len(p) != len(q) or len(p) < 2:
        raise ValueError(f"need at least 2 corresponding points, got {len(p)} and {len(q)}")
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    h = (p - pc).T @ (q - qc)                   # 2x2 cross-covariance
    u, _, vt = np.linalg.svd(h)
    r = vt.T @ u.T
    if np.linalg.det(r) < 0:                    # reflection: flip the weakest direction
        vt[-1, :] *= -1
        r = vt.T @ u.T
    t = qc - r @ pc
    residuals = np.linalg.norm(p @ r.T + t - q, axis=1)
    rms = float(np.sqrt(np.mean(residuals ** 2)))
    return (float(t[0]), float(t[1]), math.atan2(r[1, 0], r[0, 0])), rms, residuals


def transform_points(pose, body_pts):
    """Body-frame points placed at pose (x, y, theta_rad)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    p = np.asarray(body_pts, dtype=float).reshape(-1, 2)
    return np.column_stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]])
