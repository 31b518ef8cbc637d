"""The robot's pose from one overhead-camera frame at a time (Sec. III-A of the paper, per frame).

Per frame:
1. Predict where the markers are from the last poses (constant velocity) and search a window
   around them; when the robot is lost (or the window search fails), search the whole frame.
2. Marker blobs (segment.py) -> undistorted pixels -> world cm (plane.py).
3. Tracking: blobs are matched to the predicted markers, nearest first within ``gate_cm`` (the
   paper's nearest neighbour within 15 px, about 1.6 cm); Arun's fit on the matched ones; a marker
   that disagrees with the fit by more than ``fit_tol_cm`` is dropped (a spurious blob in the gate,
   a marker half under the tether) and the fit redone. Two matched markers are enough.
4. Found from nothing: every assignment of blobs to markers whose pairwise distances agree with
   the robot file's, three markers or more; the one with the least Arun residual wins if its RMS
   is under ``acquire_tol_cm`` and no other assignment with as many markers fits a different pose
   as well (then the frame is ambiguous and reported lost). Two markers from nothing are never
   enough: with no prediction their correspondence is a guess.
5. Missing markers are rebuilt from the fitted pose. Fewer than two: "lost", no pose.

Status: "tracking" (window search around the prediction succeeded), "reacquired" (the pose came
from a whole-frame search: the first fix, or after being lost), "lost" (no pose).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .arun import fit_rigid_2d, transform_points
from .plane import CameraModel, PlaneMapping, make_mapping
from .robot import Robot
from .segment import MarkerSegmenter, marker_area_px

TRACKING, REACQUIRED, LOST = "tracking", "reacquired", "lost"


@dataclass
class Estimate:
    t_s: float
    status: str
    pose: tuple[float, float, float] | None   # (x_cm, y_cm, theta_deg), None when lost
    markers_visible: int                       # markers seen this frame and used in the fit
    image_points: np.ndarray                   # (N, 2) every marker in frame pixels, NaN if lost
    observed: np.ndarray                       # (N,) bool: seen (True) or rebuilt from the pose
    residual_cm: float = math.nan              # RMS of the Arun fit
    searched: str = "window"                   # "window" or "frame"
    blobs: int = 0                             # candidate blobs found in the searched region
    centre_px: tuple[float, float] | None = None  # hub centre (pose origin) in frame pixels

    @property
    def ok(self) -> bool:
        return self.pose is not None


@dataclass
class _Fix:
    pose: tuple[float, float, float]   # radians
    assigned: dict = field(default_factory=dict)  # marker index -> blob index
    rms: float = 0.0


class Localizer:
    """``update(frame, t_s) -> Estimate``; keeps the track between calls.

    robot:     a Robot (robot.load_robot).
    to_world:  a PlaneMapping, a 3x3 homography (image px -> world cm) or a px-per-cm scale.
    camera:    optional CameraModel; marker centroids are undistorted before mapping.
    """

    def __init__(self, robot: Robot, to_world, camera: CameraModel | None = None, *,
                 gate_cm: float = 1.3, fit_tol_cm: float = 0.25, acquire_tol_cm: float = 0.25,
                 window_margin_cm: float = 4.0, max_candidates: int = 24,
                 partial_area_frac: float | None = None):
        self.robot = robot
        self._to_world = to_world
        self.mapping: PlaneMapping | None = to_world if isinstance(to_world, PlaneMapping) else None
        self.camera = camera
        self.gate_cm = gate_cm
        self.fit_tol_cm = fit_tol_cm
        self.acquire_tol_cm = acquire_tol_cm
        self.window_margin_cm = window_margin_cm
        self.max_candidates = max_candidates
        self._partial_area_frac = partial_area_frac
        self.model = np.asarray(robot.markers_cm, dtype=float)
        self.model_dist = robot.marker_distances_cm()
        self.segmenter: MarkerSegmenter | None = None
        self._history: list[tuple[float, tuple]] = []   # last two (t_s, pose_rad)
        self._frame_no = 0

    # ---- public -------------------------------------------------------------------------------
    @property
    def tracking(self) -> bool:
        return bool(self._history)

    def reset(self):
        """Forget the track: the next frame is searched whole."""
        self._history.clear()

    def update(self, frame, t_s: float | None = None) -> Estimate:
        if t_s is None:
            t_s = self._frame_no / 30.0
        self._frame_no += 1
        self._setup(frame)
        fix, n_blobs, searched = None, 0, "window"
        if self._history:
            pred = self._predict(t_s)
            window = self._window(pred, frame.shape)
            world, info, n_blobs = self._blobs_world(frame, window)
            fix = self._track(world, info, pred)
        if fix is None:
            searched = "frame"
            world, info, n_blobs = self._blobs_world(frame, None)
            fix = self._acquire(world, info)
        if fix is None:
            self._history.clear()
            n = len(self.model)
            return Estimate(t_s, LOST, None, 0, np.full((n, 2), np.nan), np.zeros(n, bool),
                            math.nan, searched, n_blobs)
        self._history = (self._history + [(t_s, fix.pose)])[-2:]
        status = TRACKING if searched == "window" else REACQUIRED
        observed = np.zeros(len(self.model), bool)
        observed[list(fix.assigned)] = True
        pts = self._world_to_frame_px(np.vstack([transform_points(fix.pose, self.model),
                                                 fix.pose[:2]]))
        x, y, th = fix.pose
        return Estimate(t_s, status, (x, y, _deg(th)), len(fix.assigned), pts[:-1], observed,
                        fix.rms, searched, n_blobs, (float(pts[-1, 0]), float(pts[-1, 1])))

    # ---- set-up and geometry ------------------------------------------------------------------
    def _setup(self, frame):
        if frame is None or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"expected a BGR frame (H x W x 3), got shape "
                             f"{None if frame is None else frame.shape}")
        if self.mapping is None:
            self.mapping = make_mapping(self._to_world, frame.shape[0])
        if self.segmenter is None:
            area = marker_area_px(self.robot.marker_radius_cm, self.mapping.px_per_cm)
            self.segmenter = MarkerSegmenter(self.robot.hsv_low, self.robot.hsv_high, area)
            if self._partial_area_frac is None:
                # Whole markers' areas scatter by about a pixel round their rim (noise, blur,
                # compression): relatively more for small markers, so the gate is looser there.
                r_px = self.robot.marker_radius_cm * self.mapping.px_per_cm
                self._partial_area_frac = max(0.6, 1.0 - 1.1 / r_px)

    def _blobs_world(self, frame, window):
        blobs = self.segmenter.find(frame, window) if window else self.segmenter.find_whole(frame)
        px, areas, touched = blobs.centroids, blobs.areas, blobs.touched
        if len(px) > self.max_candidates:
            # Keep the blobs most like a marker in size; the rest are floor clutter.
            order = np.argsort(np.abs(areas - self.segmenter.expected_area_px))[: self.max_candidates]
            px, areas, touched = px[order], areas[order], touched[order]
        if self.camera is not None and len(px):
            px = self.camera.undistort_points(px)
        world = self.mapping.to_world(px) if len(px) else np.zeros((0, 2))
        # Partly covered blobs: touched by something dark, or smaller than their fellows.
        return world, (areas, touched), len(blobs)

    def _world_to_frame_px(self, world):
        px = self.mapping.to_pixels(world)
        if self.camera is not None:
            px = self.camera.distort_points(px)
        return px

    def _predict(self, t_s):
        t1, p1 = self._history[-1]
        if len(self._history) < 2:
            return p1
        t0, p0 = self._history[0]
        dt = t1 - t0
        if dt <= 1e-6 or t_s - t1 > 1.0:       # no usable velocity, or a long gap: stay put
            return p1
        ahead = (t_s - t1) / dt
        dth = _wrap(p1[2] - p0[2])
        return (p1[0] + ahead * (p1[0] - p0[0]), p1[1] + ahead * (p1[1] - p0[1]),
                p1[2] + ahead * dth)

    def _window(self, pred, shape):
        corners = transform_points(pred, self.model)
        px = self._world_to_frame_px(corners)
        margin = self.window_margin_cm * self.mapping.px_per_cm
        h, w = shape[:2]
        x0 = int(max(0, math.floor(px[:, 0].min() - margin)))
        y0 = int(max(0, math.floor(px[:, 1].min() - margin)))
        x1 = int(min(w, math.ceil(px[:, 0].max() + margin) + 1))
        y1 = int(min(h, math.ceil(px[:, 1].max() + margin) + 1))
        return (x0, y0, max(x0, x1), max(y0, y1))

    # ---- matching ---------------------------------------------------------------------------
    def _track(self, world, info, pred) -> _Fix | None:
        if len(world) < 2:
            return None
        expected = transform_points(pred, self.model)
        assigned = _greedy_match(expected, world, self.gate_cm)
        fix = self._robust_fit(assigned, world, info)
        if fix is None:
            return None
        # Second pass around the fitted pose: picks up a marker the prediction placed badly.
        again = _greedy_match(transform_points(fix.pose, self.model), world, 2 * self.fit_tol_cm)
        if len(again) > len(fix.assigned):
            fix = self._robust_fit(again, world, info) or fix
        return fix

    def _robust_fit(self, assigned: dict, world, blob_info) -> _Fix | None:
        areas, touched = blob_info
        assigned = dict(assigned)
        # A marker partly under the tether keeps part of its area and a biased centroid; all
        # whole markers in one frame have nearly the same area (same light, same blur), so a
        # blob much smaller than its fellows' median is left out while two or more remain.
        if len(assigned) >= 3:
            typical = _median([float(areas[b]) for b in assigned.values()])
            whole = {i: b for i, b in assigned.items()
                     if areas[b] >= self._partial_area_frac * typical and not touched[b]}
            if len(whole) >= 2:
                assigned = whole
        while len(assigned) >= 2:
            idx = sorted(assigned)
            pose, rms, res = fit_rigid_2d(self.model[idx], world[[assigned[i] for i in idx]])
            worst = int(res.argmax())
            if res[worst] <= self.fit_tol_cm:
                return _Fix(pose, assigned, rms)
            if len(assigned) == 2:
                return None
            del assigned[idx[worst]]
        return None

    def _acquire(self, world, info) -> _Fix | None:
        n = len(self.model)
        if len(world) < 3:
            return None
        d = world[:, None, :] - world[None, :, :]
        blob_dist = np.hypot(d[..., 0], d[..., 1])
        pair_tol = self.acquire_tol_cm + 0.15
        hypotheses: list[dict] = []

        def extend(i, assigned):
            if i == n:
                if len(assigned) >= 3:
                    hypotheses.append(dict(assigned))
                return
            if len(assigned) + (n - i) < 3:
                return
            for b in range(len(world)):
                if b in assigned.values():
                    continue
                if all(abs(blob_dist[b, bj] - self.model_dist[i, j]) <= pair_tol
                       for j, bj in assigned.items()):
                    assigned[i] = b
                    extend(i + 1, assigned)
                    del assigned[i]
            extend(i + 1, assigned)      # marker i unseen

        extend(0, {})
        fits = []
        for a in hypotheses:
            idx = sorted(a)
            pose, rms, res = fit_rigid_2d(self.model[idx], world[[a[i] for i in idx]])
            if rms <= self.acquire_tol_cm and res.max() <= self.fit_tol_cm:
                fits.append(_Fix(pose, a, rms))
        # Refit the plausible ones without partly hidden markers (as when tracking).
        fits = [self._robust_fit(f.assigned, world, info) or f for f in fits]
        if not fits:
            return None
        most = max(len(f.assigned) for f in fits)
        best = sorted((f for f in fits if len(f.assigned) == most), key=lambda f: f.rms)
        winner = best[0]
        for other in best[1:]:
            elsewhere = (math.hypot(other.pose[0] - winner.pose[0], other.pose[1] - winner.pose[1]) > 1.0
                         or abs(_wrap(other.pose[2] - winner.pose[2])) > math.radians(10))
            if elsewhere and other.rms < winner.rms + 0.15:
                return None              # two different robots fit nearly as well: do not guess
        return winner


def _greedy_match(expected, world, gate):
    """Marker index -> blob index, nearest pairs first, each used once, within the gate."""
    # plain floats: a handful of pairs per frame, where numpy's per-call cost would dominate
    world_xy = world.tolist()
    pairs = sorted((d, i, b) for i, (ex, ey) in enumerate(expected.tolist())
                   for b, (wx, wy) in enumerate(world_xy) if (d := math.hypot(ex - wx, ey - wy)) <= gate)
    assigned, used = {}, set()
    for _, i, b in pairs:
        if i in assigned or b in used:
            continue
        assigned[i] = b
        used.add(b)
    return assigned


def _median(values):
    """np.median of a short list, in plain floats (same value: the mean of the middle two)."""
    v = sorted(values)
    m = len(v) // 2
    return v[m] if len(v) % 2 else (v[m - 1] + v[m]) / 2


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def _deg(th):
    return math.degrees(_wrap(th))
