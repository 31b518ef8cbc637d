"""A run's records and frames as Foxglove channels (the table in docs/visualization.md).

``RunRecorder.on_record(rec)`` takes the plain dicts the loop logs (``{"type": kind, "t": s,
...}``); ``on_frame(t_s, image, points)`` the camera frames. Kinds it does not know, and fields
a record lacks, are no error: every record is also mirrored as JSON on ``/log/<kind>``, and a
drawing that needs a missing field is left out (a plan without covariances has no spread
ellipses). Times are the records' own (simulated time in simulation), in nanoseconds.
"""
from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass, field

import cv2
import foxglove.messages as fm
import numpy as np

from .geometry import M_PER_CM, ellipse_points, yaw_quaternion
from .sink import Sink

WORLD = "world"                  # the world frame: x right, y up, metres, as the world file's cm / 100
ROBOT, ROBOT_TRUE = "robot", "robot_true"
CAMERA = "camera"
JPEG_QUALITY = 80
CAMERA_QUEUE = 8                 # frames waiting for the JPEG thread (at 1080p: ~1.5 MB each)
SPREAD_SIGMA = 2.0               # ellipses drawn at 2 standard deviations
OBSTACLE_HEIGHT_CM = 3.0

# Covariance fields a record may carry (3x3 over x_cm, y_cm, theta_deg, or 2x2 over x, y):
# per pose of a plan (a list parallel to "poses"), or of the one predicted pose of a cycle/frame.
PLAN_COV_KEYS = ("cov", "covariances", "pose_cov", "poses_cov")
POSE_COV_KEYS = ("expected_cov", "predicted_cov", "pred_cov", "cov")

_BLUE, _FADED, _ORANGE = (0.12, 0.47, 0.71, 1.0), (0.12, 0.47, 0.71, 0.35), (1.0, 0.5, 0.05, 0.6)
_GREEN, _GREY, _RED = (0.17, 0.63, 0.17, 1.0), (0.3, 0.3, 0.3, 1.0), (0.84, 0.15, 0.16, 1.0)
_OUTLINE_COLOURS = [(1.0, 0.75, 0.0, 0.9), (0.6, 0.6, 0.6, 0.9), (0.58, 0.4, 0.74, 0.9)]

_LOG_LEVELS = {"collision": fm.LogLevel.Error, "failure": fm.LogLevel.Error,
               "firmware_reset": fm.LogLevel.Error, "stop_failed": fm.LogLevel.Error,
               "lost": fm.LogLevel.Warning, "lost_stop": fm.LogLevel.Warning,
               "plan_fallback": fm.LogLevel.Warning, "clearance_guard": fm.LogLevel.Warning,
               "start_projected": fm.LogLevel.Warning, "plan_truncated": fm.LogLevel.Warning}

STATE_SCHEMA = {
    "title": "terresoro.LoopState", "type": "object",
    "description": "Per camera frame: the measured and true pose, their clearances, the plan's progress.",
    "properties": {k: {"type": t} for k, t in (
        ("t_s", "number"), ("status", "string"), ("markers", "integer"),
        ("x_cm", "number"), ("y_cm", "number"), ("theta_deg", "number"),
        ("true_x_cm", "number"), ("true_y_cm", "number"), ("true_theta_deg", "number"),
        ("localization_err_cm", "number"), ("clearance_cm", "number"), ("clearance_true_cm", "number"),
        ("goal_dist_cm", "number"), ("plan_no", "integer"), ("step", "integer"), ("gait", "string"),
        ("cycles", "integer"), ("pos_err_cm", "number"), ("state", "integer"),
        ("collided", "boolean"), ("lag_s", "number"))},
}


@dataclass
class Scene:
    """The static world of a run, as plain numbers (cm, the world frame)."""
    bounds_cm: tuple                               # x0, y0, x1, y1
    obstacles_cm: list = field(default_factory=list)    # rectangles (x0, y0, x1, y1)
    outlines_cm: dict = field(default_factory=dict)     # name -> closed polylines (N x 2)
    goal_cm: tuple | None = None
    goal_radius_cm: float = 0.0
    start_cm: tuple | None = None                  # x, y, theta_deg
    robot_radius_cm: float = 5.0
    # Clearance lookup: (distance_cm[iy, ix], origin_cm, cell_cm); row 0 at the lowest y.
    clearance: tuple | None = None

    def clearance_at(self, x_cm: float, y_cm: float) -> float | None:
        if self.clearance is None:
            return None
        grid, (ox, oy), cell = self.clearance
        ix, iy = int(math.floor((x_cm - ox) / cell)), int(math.floor((y_cm - oy) / cell))
        if not (0 <= iy < grid.shape[0] and 0 <= ix < grid.shape[1]):
            return 0.0
        return float(grid[iy, ix])


def ns(t_s) -> int:
    return int(round(float(t_s) * 1e9))


def _ts(t_s) -> fm.Timestamp:
    t = max(0, ns(t_s))
    return fm.Timestamp(t // 1_000_000_000, t % 1_000_000_000)


def _pose(x_cm, y_cm, theta_deg, z_cm: float = 0.0) -> fm.Pose:
    qx, qy, qz, qw = yaw_quaternion(theta_deg)
    return fm.Pose(position=fm.Vector3(x=x_cm * M_PER_CM, y=y_cm * M_PER_CM, z=z_cm * M_PER_CM),
                   orientation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw))


def _colour(rgba) -> fm.Color:
    return fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _line(points_cm, rgba, width_cm: float, loop: bool = False, z_cm: float = 0.2) -> fm.LinePrimitive:
    return fm.LinePrimitive(
        type=fm.LinePrimitiveLineType.LineLoop if loop else fm.LinePrimitiveLineType.LineStrip,
        pose=_pose(0, 0, 0), thickness=width_cm * M_PER_CM, color=_colour(rgba),
        points=[fm.Point3(x=float(x) * M_PER_CM, y=float(y) * M_PER_CM, z=z_cm * M_PER_CM)
                for x, y in points_cm])


def _pose3(v):
    """(x, y, theta) from a record's pose field, or None."""
    try:
        x, y, th = (float(v[i]) for i in range(3))
    except (TypeError, ValueError, IndexError, KeyError):
        return None
    return (x, y, th) if all(map(math.isfinite, (x, y, th))) else None


class RunRecorder:
    def __init__(self, sink: Sink, scene: Scene | None = None, camera_hz: float | None = None,
                 jpeg_quality: int = JPEG_QUALITY, camera_max_width: int | None = None,
                 camera_wait: bool = False):
        """camera_hz: camera frames per second of run time written (None: every frame, 0: none);
        camera_max_width: frames wider than this are written scaled down to it (None: as they are),
        the marker circles with them; camera_wait: when the JPEG thread is behind, wait for it
        instead of leaving the frame out (a lockstep simulation: the wait costs wall time only,
        and the recording stays the same run after run)."""
        self.camera_wait = bool(camera_wait)
        self.sink = sink
        self.scene = scene
        self.camera_hz = camera_hz
        self.camera_max_width = camera_max_width
        self.jpeg_quality = int(jpeg_quality)
        self._scene_sent = False
        self._next_camera_t = None
        self.camera_frames = 0
        self.camera_dropped = 0           # frames left out: the JPEG thread was behind
        self.camera_error = None
        self.cost_s = 0.0                 # the loop's time in on_record / on_frame (for the bench)
        self.encode_s = 0.0               # the JPEG thread's time
        self._frames: queue.Queue = queue.Queue(maxsize=CAMERA_QUEUE)
        self._encoder = None
        # what the records told so far
        self._plans: dict[int, dict] = {}       # plan_no -> plan record
        self._plan_no = None
        self._cycles_of: dict[int, int] = {}    # plan_no -> cycle records seen
        self._step, self._gait, self._cycles, self._pos_err = 0, "-", 0, None
        self._last_t = 0.0

    # ---- records --------------------------------------------------------------------------
    def on_record(self, rec: dict) -> None:
        """A RunLog listener: one plain record."""
        t0 = time.perf_counter()
        kind, t = str(rec.get("type", "?")), rec.get("t")
        t = float(t) if isinstance(t, (int, float)) and math.isfinite(t) else self._last_t
        self._last_t = max(self._last_t, t)
        if not self._scene_sent:
            self._send_scene(t)
        handler = getattr(self, f"_on_{kind}", None)
        # A field of a shape this recorder does not know: that record is not drawn (or not
        # mirrored), the recording goes on, and says so where the user looks.
        steps = [("drawn", handler)] if handler is not None else []
        if kind != "frame":      # frames are /loop/state, /robot/*, /tf
            steps.append(("mirrored", lambda r, tt: self.sink.log_json(f"/log/{kind}", r, ns(tt),
                                                                       record_schema(kind, r))))
        for what, step in steps:
            try:
                step(rec, t)
            except (TypeError, ValueError, KeyError, IndexError, AttributeError) as exc:
                self.sink.log("/events", fm.Log(
                    timestamp=_ts(t), level=fm.LogLevel.Warning, name="recorder",
                    message=f"{kind} record not {what}: {type(exc).__name__}: {exc}"), ns(t))
        try:
            text = self._describe(kind, rec)
        except (TypeError, ValueError, KeyError, IndexError, AttributeError):
            text = f"{kind}: {rec}"
        if text is not None:
            self.sink.log("/events", fm.Log(timestamp=_ts(t), level=_LOG_LEVELS.get(kind, fm.LogLevel.Info),
                                            message=text, name="firmware" if kind == "event" else "loop"),
                          ns(t))
        self.cost_s += time.perf_counter() - t0

    def _on_frame(self, rec: dict, t: float) -> None:
        pose, truth = _pose3(rec.get("pose")), _pose3(rec.get("truth"))
        transforms = []
        state = {"t_s": t, "status": rec.get("status"), "markers": rec.get("markers"),
                 "plan_no": self._plan_no, "step": self._step, "gait": self._gait,
                 "cycles": self._cycles, "pos_err_cm": self._pos_err,
                 "state": rec.get("state"), "collided": rec.get("collided"), "lag_s": rec.get("lag")}
        if pose is not None:
            self.sink.log("/robot/pose", fm.PoseInFrame(timestamp=_ts(t), frame_id=WORLD, pose=_pose(*pose)), ns(t))
            transforms.append(self._tf(t, ROBOT, pose))
            state.update(x_cm=pose[0], y_cm=pose[1], theta_deg=pose[2])
            if self.scene is not None:
                state["clearance_cm"] = self.scene.clearance_at(pose[0], pose[1])
                if self.scene.goal_cm is not None:
                    state["goal_dist_cm"] = math.hypot(pose[0] - self.scene.goal_cm[0],
                                                       pose[1] - self.scene.goal_cm[1])
        if truth is not None:
            self.sink.log("/robot/pose_true", fm.PoseInFrame(timestamp=_ts(t), frame_id=WORLD,
                                                             pose=_pose(*truth)), ns(t))
            transforms.append(self._tf(t, ROBOT_TRUE, truth))
            state.update(true_x_cm=truth[0], true_y_cm=truth[1], true_theta_deg=truth[2])
            if self.scene is not None:
                state["clearance_true_cm"] = self.scene.clearance_at(truth[0], truth[1])
            if pose is not None:
                state["localization_err_cm"] = math.hypot(pose[0] - truth[0], pose[1] - truth[1])
        if transforms:
            self.sink.log("/tf", fm.FrameTransforms(transforms=transforms), ns(t))
        predicted = _pose3(rec.get("predicted"))
        if predicted is not None:
            self._predicted(t, predicted, _first(rec, POSE_COV_KEYS))
        self.sink.log_json("/loop/state", {k: v for k, v in state.items() if v is not None}, ns(t),
                           STATE_SCHEMA)

    def _tf(self, t, child, pose) -> fm.FrameTransform:
        qx, qy, qz, qw = yaw_quaternion(pose[2])
        return fm.FrameTransform(timestamp=_ts(t), parent_frame_id=WORLD, child_frame_id=child,
                                 translation=fm.Vector3(x=pose[0] * M_PER_CM, y=pose[1] * M_PER_CM, z=0.0),
                                 rotation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw))

    def _on_plan(self, rec: dict, t: float) -> None:
        no = rec.get("plan_no", len(self._plans) + 1)
        prev = self._plans.get(self._plan_no)
        self._plans[no], self._plan_no = rec, no
        self._cycles_of.setdefault(no, 0)
        steps = rec.get("steps") or []
        self._step, self._gait = 0, (steps[0][0] if steps and steps[0] else "-")
        entities = [self._plan_entity(t, rec, "plan/current", _BLUE, 0.6)]
        if prev is not None:
            entities.append(self._abandoned_entity(t, prev))
        spread = self._plan_spread(t, rec)
        deletions = []
        if spread is not None:
            entities.append(spread)
        else:
            deletions.append(fm.SceneEntityDeletion(timestamp=_ts(t), id="plan/spread"))
        self.sink.log("/plan/scene", fm.SceneUpdate(deletions=deletions,
                                                    entities=[e for e in entities if e is not None]), ns(t))
        poses = [_pose(p[2], p[3], p[4]) for p in rec.get("poses") or [] if len(p) >= 5]
        self.sink.log("/plan/poses", fm.PosesInFrame(timestamp=_ts(t), frame_id=WORLD, poses=poses), ns(t))

    def _plan_entity(self, t, rec, eid, rgba, width_cm):
        path = rec.get("path") or []
        if len(path) < 2:
            return None
        return fm.SceneEntity(timestamp=_ts(t), frame_id=WORLD, id=eid,
                              lines=[_line(path, rgba, width_cm, z_cm=0.4)])

    def _abandoned_entity(self, t, prev):
        """A replaced plan: the part it ran thin, the part given up faded orange."""
        path = prev.get("path") or []
        if len(path) < 2:
            return None
        ran = min(len(path), 1 + self._cycles_of.get(prev.get("plan_no"), 0))
        lines = [_line(path[:ran], _FADED, 0.3)] if ran >= 2 else []
        if ran < len(path):
            lines.append(_line(path[max(ran - 1, 0):], _ORANGE, 0.3))
        return fm.SceneEntity(timestamp=_ts(t), frame_id=WORLD, id=f"plan/{prev.get('plan_no')}",
                              lines=lines, metadata=[fm.KeyValuePair(key="end_reason", value="replaced")])

    def _plan_spread(self, t, rec):
        covs, poses = _first(rec, PLAN_COV_KEYS), rec.get("poses") or []
        if not isinstance(covs, (list, tuple)):
            return None
        if len(covs) == len(poses) + 1:
            covs = covs[1:]          # one for the start too
        if len(covs) != len(poses):
            return None
        lines = []
        for p, c in zip(poses, covs):
            pts = ellipse_points(p[2], p[3], c, SPREAD_SIGMA) if len(p) >= 5 else None
            if pts is not None:
                lines.append(_line(pts, _FADED, 0.15, loop=True))
        if not lines:
            return None
        return fm.SceneEntity(timestamp=_ts(t), frame_id=WORLD, id="plan/spread", lines=lines)

    def _on_cycle(self, rec: dict, t: float) -> None:
        self._cycles = rec.get("cycle", self._cycles + 1)
        if rec.get("plan_no") in self._cycles_of:
            self._cycles_of[rec["plan_no"]] += 1
        self._step = rec.get("step", self._step)
        self._gait = rec.get("gait", self._gait)
        if isinstance(rec.get("pos_err_cm"), (int, float)):
            self._pos_err = rec["pos_err_cm"]
        exp = _pose3(rec.get("expected"))
        if exp is not None:
            self._predicted(t, exp, _first(rec, POSE_COV_KEYS))

    def _predicted(self, t, pose, cov) -> None:
        self.sink.log("/robot/pose_predicted", fm.PoseInFrame(timestamp=_ts(t), frame_id=WORLD,
                                                              pose=_pose(*pose)), ns(t))
        pts = ellipse_points(pose[0], pose[1], cov, SPREAD_SIGMA) if cov is not None else None
        if pts is not None:
            self.sink.log("/robot/spread", fm.SceneUpdate(entities=[fm.SceneEntity(
                timestamp=_ts(t), frame_id=WORLD, id="predicted/spread",
                lines=[_line(pts, _ORANGE, 0.3, loop=True)])]), ns(t))

    def _on_state(self, rec: dict, t: float) -> None:
        """A gait run's pose at rest in a state (record.taps.RecordingRunner)."""
        pose = _pose3(rec.get("pose"))
        if pose is not None:
            self.sink.log("/robot/pose_state", fm.PoseInFrame(timestamp=_ts(t), frame_id=WORLD,
                                                              pose=_pose(*pose)), ns(t))

    def _on_event(self, rec: dict, t: float) -> None:
        if not rec.get("current", True):
            return
        if rec.get("kind") == "STEP_DONE" and isinstance(rec.get("step"), int):
            self._step = rec["step"] + 1
            steps = (self._plans.get(self._plan_no) or {}).get("steps") or []
            if self._step < len(steps):
                self._gait = steps[self._step][0]

    # ---- the static world -------------------------------------------------------------------
    def _send_scene(self, t: float) -> None:
        self._scene_sent = True
        sc = self.scene
        if sc is None:
            return
        entities = []
        x0, y0, x1, y1 = sc.bounds_cm
        entities.append(fm.SceneEntity(timestamp=_ts(t), frame_id=WORLD, id="world/bounds", lines=[
            _line([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], _GREY, 0.3, loop=True, z_cm=0.0)]))
        h = OBSTACLE_HEIGHT_CM
        cubes = [fm.CubePrimitive(pose=_pose((a + c) / 2, (b + d) / 2, 0, h / 2),
                                  size=fm.Vector3(x=(c - a) * M_PER_CM, y=(d - b) * M_PER_CM, z=h * M_PER_CM),
                                  color=_colour((0.25, 0.25, 0.25, 1.0)))
                 for a, b, c, d in sc.obstacles_cm]
        entities.append(fm.SceneEntity(timestamp=_ts(t), frame_id=WORLD, id="world/obstacles", cubes=cubes))
        for i, (name, polys) in enumerate(sc.outlines_cm.items()):
            rgba = _OUTLINE_COLOURS[i % len(_OUTLINE_COLOURS)]
            entities.append(fm.SceneEntity(
                timestamp=_ts(t), frame_id=WORLD, id=f"world/outline/{name}",
                lines=[_line(p, rgba, 0.2, loop=True, z_cm=0.1) for p in polys if len(p) >= 2],
                metadata=[fm.KeyValuePair(key="what", value=name)]))
        if sc.goal_cm is not None:
            gx, gy = sc.goal_cm
            r = sc.goal_radius_cm
            circle = [(gx + r * math.cos(a), gy + r * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 48, endpoint=False)]
            entities.append(fm.SceneEntity(
                timestamp=_ts(t), frame_id=WORLD, id="world/goal", lines=[_line(circle, _GREEN, 0.4, loop=True)],
                cylinders=[fm.CylinderPrimitive(pose=_pose(gx, gy, 0, 0.05),
                                                size=fm.Vector3(x=2 * r * M_PER_CM, y=2 * r * M_PER_CM, z=0.001),
                                                bottom_scale=1.0, top_scale=1.0,
                                                color=_colour((0.17, 0.63, 0.17, 0.25)))]))
        if sc.start_cm is not None:
            entities.append(fm.SceneEntity(timestamp=_ts(t), frame_id=WORLD, id="world/start", arrows=[
                self._arrow(_pose(*sc.start_cm), (0.12, 0.47, 0.71, 0.8))]))
        # The robot's body, carried by the transforms on /tf.
        for frame, rgba in ((ROBOT, (0.84, 0.15, 0.16, 0.5)), (ROBOT_TRUE, (0.17, 0.63, 0.17, 0.35))):
            d = 2 * sc.robot_radius_cm * M_PER_CM
            entities.append(fm.SceneEntity(
                timestamp=_ts(t), frame_id=frame, id=f"{frame}/body", frame_locked=True,
                cylinders=[fm.CylinderPrimitive(pose=_pose(0, 0, 0, 0.5), size=fm.Vector3(x=d, y=d, z=0.01),
                                                bottom_scale=1.0, top_scale=1.0, color=_colour(rgba))],
                arrows=[self._arrow(_pose(0, 0, 0, 1.0), rgba[:3] + (1.0,))]))
        self.sink.log("/world/scene", fm.SceneUpdate(entities=entities), ns(t))

    def _arrow(self, pose, rgba) -> fm.ArrowPrimitive:
        return fm.ArrowPrimitive(pose=pose, shaft_length=0.05, shaft_diameter=0.008,
                                 head_length=0.02, head_diameter=0.02, color=_colour(rgba))

    # ---- camera ---------------------------------------------------------------------------
    def on_frame(self, t_s: float, image: np.ndarray, points=None) -> None:
        """A camera frame (BGR) at run time t_s, and the image points of the markers found. The
        frame is copied when it is kept (a camera may draw the next frame into the same array). The JPEG is made on a thread of its own: at full HD
        it costs about as much as localizing the frame, and the loop must not wait for it.
        When that thread is CAMERA_QUEUE frames behind, a frame is left out of the recording
        (counted in camera_dropped) rather than delaying the loop."""
        if self.camera_hz == 0:
            return
        if self.camera_hz is not None:
            if self._next_camera_t is not None and t_s < self._next_camera_t - 1e-9:
                return
            # Keep the phase (7 Hz out of 30 fps is 7 frames a second, not every 5th frame)
            # unless the frames fell behind by more than a period.
            step = 1.0 / self.camera_hz
            nxt = (self._next_camera_t or t_s) + step
            self._next_camera_t = nxt if nxt > t_s else t_s + step
        t0 = time.perf_counter()
        if self._encoder is None:
            self._encoder = threading.Thread(target=self._encode_frames, name="mcap-camera", daemon=True)
            self._encoder.start()
        try:
            self._frames.put((t_s, image.copy(), points), block=self.camera_wait)
        except queue.Full:
            self.camera_dropped += 1
        self.cost_s += time.perf_counter() - t0

    def _encode_frames(self) -> None:
        while True:
            item = self._frames.get()
            if item is None:
                return
            if self.camera_error is not None:
                continue
            t0 = time.perf_counter()
            try:
                self._log_camera(*item)
            except Exception as exc:     # reported in the summary; the run goes on
                self.camera_error = f"{type(exc).__name__}: {exc}"
            self.encode_s += time.perf_counter() - t0

    def _log_camera(self, t_s, image, points) -> None:
        scale = 1.0
        if self.camera_max_width and image.shape[1] > self.camera_max_width:
            scale = self.camera_max_width / image.shape[1]
            image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise ValueError(f"cannot encode a {image.shape} frame as JPEG")
        self.sink.log("/camera/image", fm.CompressedImage(timestamp=_ts(t_s), frame_id=CAMERA,
                                                          data=jpeg.tobytes(), format="jpeg"), ns(t_s))
        pts = scale * (np.asarray(points, dtype=float).reshape(-1, 2) if points is not None else np.zeros((0, 2)))
        circles = [fm.CircleAnnotation(timestamp=_ts(t_s), position=fm.Point2(x=float(u), y=float(v)),
                                       diameter=12.0, thickness=2.0, outline_color=_colour((1.0, 1.0, 0.0, 1.0)))
                   for u, v in pts if math.isfinite(u) and math.isfinite(v)]
        self.sink.log("/camera/markers", fm.ImageAnnotations(circles=circles), ns(t_s))
        self.camera_frames += 1

    # ---- the end ----------------------------------------------------------------------------
    def on_summary(self, summary: dict) -> None:
        self.sink.log_json("/log/summary", summary, ns(self._last_t), record_schema("summary", summary))

    def flush(self) -> None:
        """Wait until every camera frame handed over is written."""
        if self._encoder is not None:
            self._frames.put(None)
            self._encoder.join()
            self._encoder = None

    def close(self) -> None:
        self.flush()
        self.sink.close()

    def discard(self) -> None:
        """Close, and remove the MCAP file: nothing was recorded worth keeping."""
        self.close()
        if self.sink.mcap_path is not None:
            self.sink.mcap_path.unlink(missing_ok=True)

    # ---- text for /events -------------------------------------------------------------------
    @staticmethod
    def _describe(kind: str, rec: dict) -> str | None:
        g = rec.get
        if kind in ("frame", "cycle", "state"):
            return None
        if kind == "event":
            return (f"{g('kind')} plan {g('plan_id')} step {g('step')} cycle {g('cycle')}"
                    + (f" reason {g('reason')}" if g("reason") not in (None, "", "NONE") else "")
                    + ("" if g("current", True) else " (not the current plan)"))
        if kind == "plan":
            steps = " ".join(f"{s[0]}x{s[1]}" for s in g("steps") or [] if len(s) >= 2)
            return (f"plan #{g('plan_no')} ({g('reason')}): {steps}; {_num(g('length_cm'))} cm,"
                    f" margin {_num(g('margin_cm'))} cm")
        if kind == "gait_switch":
            return f"gait switch after step {g('step')}: error {_num(g('pos_err_cm'))} cm"
        if kind == "failure":
            return f"FAILED: {g('reason')}"
        if kind == "goal_reached":
            return f"goal reached, {_num(g('dist_cm'))} cm from the goal"
        fields = ", ".join(f"{k}={v}" for k, v in rec.items() if k not in ("type", "t", "wall"))
        return f"{kind}: {fields}" if fields else kind


_JSON_TYPES = ((bool, "boolean"), (int, "number"), (float, "number"), (str, "string"),
               (list, "array"), (tuple, "array"), (dict, "object"))


def record_schema(kind: str, rec: dict) -> dict:
    """A JSON schema for the records of a kind, from the first one (fields may be null, and
    later records may add fields): Foxglove offers the fields by name in its plot paths."""
    props = {}
    for k, v in rec.items():
        t = next((name for cls, name in _JSON_TYPES if isinstance(v, cls)), None)
        props[k] = {"type": [t, "null"]} if t else {}
    return {"title": f"terresoro.log.{kind}", "type": "object", "properties": props,
            "additionalProperties": True}


def _first(rec: dict, keys):
    for k in keys:
        if rec.get(k) is not None:
            return rec[k]
    return None


def _num(v) -> str:
    return f"{v:.1f}" if isinstance(v, (int, float)) else "?"
