"""Collisions of the simulated robot, judged on the true pose against the world's raw obstacles.

The footprint is the robot's body in its curl state (robots/terresoro.yaml): the hub disc and
each limb as a band of ``limb_width_cm`` from the hub centre to the limb tip (a curled limb's
tip is closer). It is sampled as points about 0.25 cm apart, once per state; a pose collides
when any point falls on an obstacle pixel of the world's mask (not the planner's inflated
c-space) or outside the image.
"""
from __future__ import annotations

import math

import numpy as np

from terresoro import se2

STEP_CM = 0.25


def _footprint_points(body, state: int) -> np.ndarray:
    pts = []
    r = body.hub_radius_cm
    g = np.arange(-r, r + 1e-9, STEP_CM)
    gx, gy = np.meshgrid(g, g)
    inside = gx ** 2 + gy ** 2 <= r * r
    pts.append(np.column_stack([gx[inside], gy[inside]]))
    half = 0.5 * body.limb_width_cm
    for limb in range(len(body.limb_angles_deg)):
        tip = body.limb_tip_cm(limb, state)
        length = float(np.hypot(*tip))
        a = math.atan2(tip[1], tip[0])
        along = np.arange(r * 0.5, length + 1e-9, STEP_CM)
        across = np.arange(-half, half + 1e-9, STEP_CM)
        u, w = np.meshgrid(along, across)
        c, s = math.cos(a), math.sin(a)
        pts.append(np.column_stack([(u * c - w * s).ravel(), (u * s + w * c).ravel()]))
    return np.concatenate(pts)


class CollisionChecker:
    """``hits(pose_rad, state) -> bool`` for a World (terresoro.plan.world.World)."""

    def __init__(self, world, body):
        self.world = world
        self.body = body
        self._points = [_footprint_points(body, s) for s in range(16)]

    def points(self, pose, state: int) -> np.ndarray:
        """Footprint points in world cm at pose (x_cm, y_cm, theta_rad)."""
        p = self._points[int(state)]
        q = se2.compose(np.asarray(pose, dtype=float), np.column_stack([p, np.zeros(len(p))]))
        return q[:, :2]

    def hits(self, pose, state: int) -> bool:
        xy = self.points(pose, state)
        return bool(self.world.is_obstacle(xy[:, 0], xy[:, 1]).any())
