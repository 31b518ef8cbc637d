"""Survey the arena: average a few frames, rectify them into the world frame through the
calibration, segment the obstacles and the target by colour, find the robot.

1. **Average** the frames (float mean): sensor noise falls by sqrt(N), and the tether, which
   wanders, fades where it crossed an obstacle.
2. **Rectify** into a top-down image of the world frame at ``resolution_cm`` per pixel (rows top
   down, as the world PNG): for every world pixel centre, the calibration's homography gives the
   undistorted camera pixel and the camera model distorts it back into the raw frame, where the
   averaged frame is sampled (``cv2.remap``). World pixels the camera does not see are *unseen*.
3. **Segment** in HSV: obstacles by ``obstacle_hsv`` (default: the paper's pink paper cut-outs;
   a range whose low hue exceeds its high hue wraps round red), the target by ``target_hsv``
   (the green cross). A closing of ``close_cm`` bridges the tether where it lies across an
   obstacle, an opening removes speckle, and regions under ``min_area_cm2`` are dropped.
4. **Goal** = centroid of the largest target region; **start** = the robot's pose from the
   localizer on the averaged frame (the robot stands still for a survey: less noise), else on
   the first single frame where it is found (if it moved, the mean smears the markers).

Unseen pixels are written as obstacles: the robot must stay where the camera sees it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from terresoro.docfile import read_yaml
from terresoro.localize.plane import interpolate_grid, sample_grid

# OpenCV HSV (H 0..179). Pink paper: hue about 160-175, so the range wraps round red (0..5)
# but stays clear of the robot's orange silicone (hue about 12) and the blue markers.
DEFAULT_OBSTACLE_HSV = ((150, 60, 70), (5, 255, 255))
DEFAULT_TARGET_HSV = ((40, 80, 50), (85, 255, 255))
DEFAULT_RESOLUTION_CM = 0.106314       # the paper's 1.06314 mm per pixel
CLOSE_CM = 1.0
MIN_AREA_CM2 = 1.0
MAP_STEP = 8


class SurveyError(ValueError):
    """Nothing usable in the frames (no target, no obstacles, no robot, bad colours)."""


@dataclass(frozen=True)
class Colours:
    obstacle: tuple = DEFAULT_OBSTACLE_HSV
    target: tuple = DEFAULT_TARGET_HSV


def _hsv_range(raw, where: str):
    if not isinstance(raw, dict) or "low" not in raw or "high" not in raw:
        raise SurveyError(f"{where}: needs 'low: [H, S, V]' and 'high: [H, S, V]'")
    out = []
    for key in ("low", "high"):
        v = raw[key]
        if (not isinstance(v, list) or len(v) != 3
                or not all(isinstance(x, int) and not isinstance(x, bool) for x in v)):
            raise SurveyError(f"{where}.{key}: must be [H, S, V] integers, got {v!r}")
        if not 0 <= v[0] <= 179 or not all(0 <= x <= 255 for x in v[1:]):
            raise SurveyError(f"{where}.{key}: H must be 0..179 and S, V 0..255, got {v}")
        out.append(tuple(v))
    if any(out[0][i] > out[1][i] for i in (1, 2)):
        raise SurveyError(f"{where}: low S and V must not exceed high S and V")
    return tuple(out)


def load_colours(path) -> Colours:
    """A colours file: ``obstacle_hsv: {low, high}`` and/or ``target_hsv: {low, high}``."""
    path = Path(path)
    doc = read_yaml(path, "colours file", SurveyError)
    if not isinstance(doc, dict) or not ({"obstacle_hsv", "target_hsv"} & set(doc)):
        raise SurveyError(f"{path}: needs 'obstacle_hsv' and/or 'target_hsv'")
    return Colours(_hsv_range(doc["obstacle_hsv"], f"{path}: obstacle_hsv") if "obstacle_hsv" in doc
                   else DEFAULT_OBSTACLE_HSV,
                   _hsv_range(doc["target_hsv"], f"{path}: target_hsv") if "target_hsv" in doc
                   else DEFAULT_TARGET_HSV)


def in_range(hsv, rng) -> np.ndarray:
    (h0, s0, v0), (h1, s1, v1) = rng
    if h0 <= h1:
        return cv2.inRange(hsv, np.array((h0, s0, v0), np.uint8), np.array((h1, s1, v1), np.uint8)) > 0
    return (cv2.inRange(hsv, np.array((h0, s0, v0), np.uint8), np.array((179, s1, v1), np.uint8))
            | cv2.inRange(hsv, np.array((0, s0, v0), np.uint8), np.array((h1, s1, v1), np.uint8))) > 0


@dataclass
class Survey:
    rectified: np.ndarray             # BGR, world frame, rows top-down
    seen: np.ndarray                  # bool: the camera sees this world pixel
    obstacles: np.ndarray             # bool, unseen not included
    target: np.ndarray                # bool
    resolution_cm: float
    goal_cm: tuple[float, float]
    start: tuple[float, float, float]
    info: dict = field(default_factory=dict)

    @property
    def size_px(self):
        return self.rectified.shape[1], self.rectified.shape[0]

    def world_xy(self, u, v):
        h = self.rectified.shape[0]
        return (np.asarray(u) + 0.5) * self.resolution_cm, (h - np.asarray(v) - 0.5) * self.resolution_cm


def visible_extent_cm(calibration, frame_wh) -> tuple[float, float]:
    """The world rectangle [0, W] x [0, H] that reaches as far as the camera sees (x, y >= 0)."""
    w, h = frame_wh
    edge = np.concatenate([np.column_stack([np.linspace(0, w - 1, 50), np.full(50, y)]) for y in (0, h - 1)]
                          + [np.column_stack([np.full(50, x), np.linspace(0, h - 1, 50)]) for x in (0, w - 1)])
    und = calibration.camera.undistort_points(edge) if calibration.camera is not None else edge
    world = calibration.plane.to_world(und)
    return float(max(0.0, world[:, 0].max())), float(max(0.0, world[:, 1].max()))


def rectify(frame, calibration, size_cm, resolution_cm: float):
    """(rectified BGR, seen mask) of the world rectangle [0, W] x [0, H] cm."""
    w_px = int(math.ceil(size_cm[0] / resolution_cm - 1e-6))   # 1e-6: a whole number of pixels
    h_px = int(math.ceil(size_cm[1] / resolution_cm - 1e-6))   # stays whole despite rounding
    # The map is exact every MAP_STEP world pixels and interpolated in between (smooth: a
    # homography and a lens polynomial).
    us, vs = sample_grid(w_px, h_px, MAP_STEP)
    u, v = np.meshgrid(us, vs)
    x = (u + 0.5) * resolution_cm
    y = (h_px - v - 0.5) * resolution_cm
    px = calibration.plane.to_pixels(np.column_stack([x.ravel(), y.ravel()]))
    if calibration.camera is not None:
        px = calibration.camera.distort_points(px)
    mx = interpolate_grid(us, vs, px[:, 0].reshape(u.shape), w_px, h_px).astype(np.float32)
    my = interpolate_grid(us, vs, px[:, 1].reshape(u.shape), w_px, h_px).astype(np.float32)
    fh, fw = frame.shape[:2]
    seen = (mx >= 0) & (mx <= fw - 1) & (my >= 0) & (my <= fh - 1)
    out = cv2.remap(frame, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return out, seen


def _clean(mask, resolution_cm, close_cm, min_area_cm2, open_px: int = 3):
    k = max(3, int(round(close_cm / resolution_cm)) | 1)
    m = mask.astype(np.uint8)
    m = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((open_px, open_px), np.uint8))
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(m)
    min_px = min_area_cm2 / resolution_cm ** 2
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_px
    return keep[lab], lab, stats


def survey_frames(frames, calibration, robot=None, colours: Colours = Colours(), *,
                  resolution_cm: float = DEFAULT_RESOLUTION_CM, size_cm=None, start=None,
                  close_cm: float = CLOSE_CM, min_area_cm2: float = MIN_AREA_CM2,
                  require_obstacles: bool = True) -> Survey:
    """``frames``: BGR frames of one camera (same size); ``calibration`` with a plane."""
    frames = list(frames)
    if not frames:
        raise SurveyError("no frames to survey")
    fh, fw = frames[0].shape[:2]
    if calibration.plane is None:
        raise SurveyError("the calibration has no 'plane' section: world cm need it")
    if calibration.image_size is not None and tuple(calibration.image_size) != (fw, fh):
        raise SurveyError(f"the calibration was made for {calibration.image_size[0]}x"
                          f"{calibration.image_size[1]} frames, but the camera gives {fw}x{fh}")
    mean = np.mean(np.stack([f.astype(np.float32) for f in frames]), axis=0)
    mean = np.clip(mean + 0.5, 0, 255).astype(np.uint8)
    if size_cm is None:
        size_cm = visible_extent_cm(calibration, (fw, fh))
    if not (size_cm[0] > 5 and size_cm[1] > 5):
        raise SurveyError(f"the camera sees almost nothing of x, y >= 0 ({size_cm[0]:.1f} x "
                          f"{size_cm[1]:.1f} cm): is the calibration's world origin in view?")
    rect, seen = rectify(mean, calibration, size_cm, resolution_cm)
    hsv = cv2.cvtColor(rect, cv2.COLOR_BGR2HSV)
    obstacles, _, _ = _clean(in_range(hsv, colours.obstacle) & seen, resolution_cm, close_cm, min_area_cm2)
    target, lab, stats = _clean(in_range(hsv, colours.target) & seen, resolution_cm, close_cm, min_area_cm2)
    if not target.any():
        raise SurveyError(f"no target found: no region of the target colour (HSV {colours.target[0]}"
                          f"..{colours.target[1]}) of {min_area_cm2:g} cm2 or more in view")
    if require_obstacles and not obstacles.any():
        raise SurveyError(f"no obstacles found: no region of the obstacle colour (HSV "
                          f"{colours.obstacle[0]}..{colours.obstacle[1]}) of {min_area_cm2:g} cm2 or more")
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    vv, uu = np.nonzero(lab == big)
    h = rect.shape[0]
    gx = float((uu.mean() + 0.5) * resolution_cm)
    gy = float((h - vv.mean() - 0.5) * resolution_cm)
    if start is None:
        start = _find_robot([mean] + frames, calibration, robot)
    s = Survey(rect, seen, obstacles, target, resolution_cm, (gx, gy), tuple(float(v) for v in start))
    s.info = {"frames": len(frames), "frame_size": [fw, fh], "size_cm": [float(size_cm[0]), float(size_cm[1])],
              "obstacle_cm2": float(obstacles.sum() * resolution_cm ** 2),
              "unseen_cm2": float((~seen).sum() * resolution_cm ** 2),
              "obstacle_hsv": [list(c) for c in colours.obstacle],
              "target_hsv": [list(c) for c in colours.target]}
    return s


def _find_robot(frames, calibration, robot):
    from terresoro.localize.localizer import Localizer
    from terresoro.localize.robot import load_robot
    for frame in frames:
        # A fresh localizer each time: every frame is searched whole, from nothing.
        est = Localizer(robot or load_robot(), calibration.plane, calibration.camera).update(frame, 0.0)
        if est.ok:
            return est.pose
    raise SurveyError(f"the robot was not found in {len(frames) - 1} frames nor in their mean (its markers: check the "
                      f"robot file's marker_hsv, or give the start pose with --start X,Y,THETA)")
