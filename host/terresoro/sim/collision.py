"""Collisions of the simulated robot, judged on the true pose against the world's raw obstacles.

The footprint is the robot's body in its curl state (robots/terresoro.yaml): the hub disc and
each limb as a band of ``limb_width_cm`` from the hub centre to the limb tip (a curled limb's
tip is closer). It is sampled as points about 0.25 cm apart, once per state; a pose collides
when any point falls on an obstacle pixel of the world's mask (not the planner's inflated
c-space) or outside the image.

Speed: this runs every frame, and most poses are nowhere near an obstacle. The clearance of
every pixel (distance to the nearest obstacle pixel or the image's edge) is computed once; a
pose whose centre pixel is clear by more than the footprint's reach plus the rounding of two
pixels cannot hit, and is answered without placing the points. The answer is the same.
"""
from __future__ import annotations

import math

import cv2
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
        # Clearance in pixels from each pixel centre to the nearest obstacle pixel, the outside
        # of the image counting as obstacle (the one-pixel frame of padding).
        free = np.pad(~np.asarray(world.obstacle_mask, bool), 1, constant_values=False)
        self._clear_px = cv2.distanceTransform(free.astype(np.uint8), cv2.DIST_L2,
                                               cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
        reach_cm = max(float(np.hypot(p[:, 0], p[:, 1]).max()) for p in self._points)
        # A footprint point rounds to a pixel at most 0.71 px away, and so does the centre.
        self._safe_px = reach_cm / world.resolution_cm + 2.0

    def points(self, pose, state: int) -> np.ndarray:
        """Footprint points in world cm at pose (x_cm, y_cm, theta_rad)."""
        p = self._points[int(state)]
        q = se2.compose(np.asarray(pose, dtype=float), np.column_stack([p, np.zeros(len(p))]))
        return q[:, :2]

    def hits(self, pose, state: int) -> bool:
        world = self.world                   # world.world_to_px in plain floats
        r, (ox, oy) = world.resolution_cm, world.origin_cm
        iu = round((float(pose[0]) - ox) / r - 0.5)
        iv = round(world.height_px - (float(pose[1]) - oy) / r - 0.5)
        if (0 <= iu < self._clear_px.shape[1] and 0 <= iv < self._clear_px.shape[0]
                and self._clear_px[iv, iu] > self._safe_px):
            return False
        xy = self.points(pose, state)
        return bool(self.world.is_obstacle(xy[:, 0], xy[:, 1]).any())
