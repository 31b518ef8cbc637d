"""Pose spread along a plan: first-order covariance propagation on SE(2), and the chance of a
collision under it.

A plan chains body-frame motions, p_{k+1} = p_k (+) e_k, each e_k ~ N(mu_k, Q_k) independent of
the pose. To first order at the means:

    S_{k+1} = Jp S_k Jp^T + Je Q_k Je^T,
    Jp = [[1, 0, -(y_{k+1} - y_k)], [0, 1, x_{k+1} - x_k], [0, 0, 1]],   Je = rot(theta_k) (+) 1,

the same chain rule ``gait_covariance`` uses inside one cycle (one definition: ``compose_cov``).
Units inside: cm and radians (the gait library's covariances are over dx_cm, dy_cm,
dtheta_deg; ``to_rad_cov`` converts).

Collision: the footprint is a disc of radius r about the hub. With d(p) the distance from p to
the nearest obstacle, the body touches when d(p) < r. Linearising d about the mean position,
d(p) ~ N(d(mu), g^T S_xy g) with g the unit gradient of the distance field, so

    P(collision) = Phi((r - d(mu)) / sigma),  sigma = sqrt(g^T S_xy g),

and the chance constraint P <= epsilon is d(mu) - r >= z_eps sigma, z_eps = Phi^-1(1 - eps).
Where the gradient is undefined (on a medial ridge, |grad d| < 0.5) the largest eigenvalue of
S_xy stands in for g^T S_xy g (conservative).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr, ndtri

DEG = math.pi / 180.0
_TO_RAD = np.diag([1.0, 1.0, DEG])


def to_rad(twist_deg) -> np.ndarray:
    """A motion over (cm, cm, deg) as one over (cm, cm, rad)."""
    return _TO_RAD @ np.asarray(twist_deg, dtype=float)


def to_rad_cov(cov_deg) -> np.ndarray:
    """A covariance over (cm, cm, deg) as one over (cm, cm, rad); None (a gait whose spread is
    unknown) as zero spread."""
    if cov_deg is None:
        return np.zeros((3, 3))
    c = np.asarray(cov_deg, dtype=float)
    return _TO_RAD @ c @ _TO_RAD


def compose_cov(pose, cov, delta, delta_cov):
    """Pose and covariance after applying body-frame motion ``delta`` (cov ``delta_cov``) at
    ``pose`` (cov ``cov``); everything in cm and radians; broadcasts over leading axes."""
    pose = np.asarray(pose, dtype=float)
    delta = np.asarray(delta, dtype=float)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    wx = c * delta[..., 0] - s * delta[..., 1]        # the motion's offset in the world frame
    wy = s * delta[..., 0] + c * delta[..., 1]
    new = np.stack([pose[..., 0] + wx, pose[..., 1] + wy, pose[..., 2] + delta[..., 2]], axis=-1)
    shape = np.broadcast_shapes(np.shape(wx), np.shape(cov)[:-2], np.shape(delta_cov)[:-2])
    jp = np.zeros(shape + (3, 3))
    jp[..., 0, 0] = jp[..., 1, 1] = jp[..., 2, 2] = 1.0
    jp[..., 0, 2] = -wy
    jp[..., 1, 2] = wx
    je = np.zeros(np.shape(c) + (3, 3))
    je[..., 0, 0], je[..., 0, 1], je[..., 1, 0], je[..., 1, 1] = c, -s, s, c
    je[..., 2, 2] = 1.0
    out = jp @ cov @ np.swapaxes(jp, -1, -2) + je @ delta_cov @ np.swapaxes(je, -1, -2)
    return new, out


def propagate(start, start_cov, deltas, delta_covs, horizon: int | None = None):
    """Poses and covariances after each of N motions: (N, 3), (N, 3, 3).

    ``horizon``: the spread grows for the first ``horizon`` motions only and then holds (the
    closed loop measures every cycle and replans before the rest matters; see docs/planner.md)."""
    pose, cov = np.asarray(start, dtype=float), np.asarray(start_cov, dtype=float)
    deltas = np.asarray(deltas, dtype=float).reshape(-1, 3)
    n = len(deltas)
    grow = n if horizon is None else max(0, min(int(horizon), n))
    poses, covs = np.empty((n, 3)), np.empty((n, 3, 3))
    for k in range(grow):
        pose, cov = compose_cov(pose, cov, deltas[k], delta_covs[k])
        poses[k], covs[k] = pose, cov
    if grow < n:
        # past the horizon only the mean moves: chain the rest in one go (the heading first,
        # then each motion's world offset at the heading it starts from)
        rest = deltas[grow:]
        th = pose[2] + np.concatenate([[0.0], np.cumsum(rest[:, 2])])
        c, s = np.cos(th[:-1]), np.sin(th[:-1])
        poses[grow:, 0] = pose[0] + np.cumsum(c * rest[:, 0] - s * rest[:, 1])
        poses[grow:, 1] = pose[1] + np.cumsum(s * rest[:, 0] + c * rest[:, 1])
        poses[grow:, 2] = th[1:]
        covs[grow:] = cov
    return poses, covs


def z_of(epsilon: float) -> float:
    """z with Phi(z) = 1 - epsilon: the number of sigmas the chance constraint asks for."""
    return float(ndtri(1.0 - epsilon))


def directional_var(cov_xy, grad):
    """g^T S g per point; the largest eigenvalue where the gradient is not a unit vector."""
    a, b, c = cov_xy[..., 0, 0], cov_xy[..., 0, 1], cov_xy[..., 1, 1]
    gx, gy = grad[..., 0], grad[..., 1]
    along = gx * gx * a + 2 * gx * gy * b + gy * gy * c
    lam = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)
    return np.where(gx * gx + gy * gy > 0.25, along, lam)


def collision_probability(clearance_cm, sigma_cm):
    """P(d < r) for d ~ N(d_mean, sigma): clearance_cm = d_mean - r."""
    sigma = np.maximum(np.asarray(sigma_cm, dtype=float), 1e-9)
    return ndtr(-np.asarray(clearance_cm, dtype=float) / sigma)
