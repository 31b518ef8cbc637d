"""Planar rigid motions (SE(2)) as (x, y, theta) triples, theta in radians, counter-clockwise.

A motion primitive or a gait's per-cycle motion is expressed in the body frame of the pose it
starts from, so chaining motions is exact SE(2) composition:
``compose(pose, delta)`` is the pose reached by applying ``delta`` (body frame) at ``pose``.

This module sits below the ground floors and imports nothing of the package.
"""
from __future__ import annotations

import math

import numpy as np


def wrap_angle(theta):
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(theta) + math.pi) % (2.0 * math.pi) - math.pi


def compose(a, b):
    """a * b: apply body-frame motion b at pose a. Works on (3,) or broadcast (..., 3) arrays."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape == (3,) and b.shape == (3,):
        # one pose: scalar arithmetic, a tenth of the array path's cost (the simulator and the
        # localizer compose one pose per camera frame)
        ax, ay, at = a.tolist()
        bx, by, bt = b.tolist()
        c, s = math.cos(at), math.sin(at)
        th = (at + bt + math.pi) % (2.0 * math.pi) - math.pi
        return np.array([ax + c * bx - s * by, ay + s * bx + c * by, th])
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    th = wrap_angle(a[..., 2] + b[..., 2])
    return np.stack([x, y, th], axis=-1)


def inverse(a):
    """a^-1, so that compose(a, inverse(a)) is the identity."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = -(-s * a[..., 0] + c * a[..., 1])
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def between(a, b):
    """The body-frame motion from pose a to pose b: a^-1 * b."""
    return compose(inverse(a), b)


def power(delta, n: int):
    """delta composed with itself n times (n >= 0), in closed form.

    A constant body-frame twist traces a circular arc; the closed form avoids accumulating
    rounding over hundreds of cycles and is what the planner uses for n cycles of one gait.
    """
    dx, dy, dth = (float(v) for v in delta)
    if n == 0:
        return np.zeros(3)
    # Rotation by n*dth; translation is the geometric series sum_{k<n} R(k*dth) [dx, dy]
    # = e^{i (n-1) dth / 2} * sin(n dth / 2) / sin(dth / 2) * (dx + i dy), a form that stays
    # accurate for tiny dth (the textbook (1 - e^{i n t}) / (1 - e^{i t}) cancels badly there).
    z = complex(dx, dy) * np.exp(0.5j * (n - 1) * dth) * _series_gain(n, dth)
    return np.array([z.real, z.imag, float(wrap_angle(n * dth))])


def powers(delta, n: int) -> np.ndarray:
    """(n, 3): delta composed with itself 1, 2, ..., n times (the pose after each cycle)."""
    dx, dy, dth = (float(v) for v in delta)
    c = np.arange(1, n + 1)
    z = complex(dx, dy) * np.exp(0.5j * (c - 1) * dth) * _series_gain(c, dth)
    return np.column_stack([z.real, z.imag, wrap_angle(c * dth)])


def _series_gain(n, dth):
    """sin(n dth / 2) / sin(dth / 2), its limit n where dth is 0 (n may be an array)."""
    half = 0.5 * dth
    if abs(math.sin(half)) < 1e-300:
        return np.asarray(n, dtype=float)
    return np.sin(np.asarray(n) * half) / math.sin(half)


def rotation(theta) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])
