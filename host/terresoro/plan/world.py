"""World files: a ROS map_server map plus the navigation task and the planner's parameters.

A world file is YAML. It keeps map_server's keys with their meanings, so an existing occupancy map
loads unchanged (``image``, ``resolution`` in m/pixel, ``origin`` [x, y, yaw] in m, ``negate``,
``occupied_thresh``, ``free_thresh``), and adds the task and the planner's parameters with the
units in the key names. See docs/planner.md for the full format.

World frame: x right, y up, origin at the bottom-left corner of the image (map_server's
``origin``), heading counter-clockwise from +x; cm and degrees at every interface.
Pixel convention shared with localization and the simulator (resolution r cm/px, image height H):
pixel centre (u, v) (u right, v down, integers at pixel centres) <->
x_cm = (u + 0.5) * r + origin_x, y_cm = (H - v - 0.5) * r + origin_y.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from terresoro.docfile import read_yaml


class WorldError(ValueError):
    """A world file that cannot be used; the message names the file and the field."""


# Planner parameters a world file may set, with their defaults and a check for each.
# Everything here can also be overridden per Planner (Planner(world, library, **overrides)).
PLANNER_DEFAULTS = {
    "robot_radius_cm": 11.0,         # half the body's width, limbs included (robots/terresoro.yaml)
    "cost_decay_cm": 10.0,           # C(d) = exp(-d / cost_decay_cm), d = distance to an obstacle
    "occupancy_threshold": 0.30,     # cells with C > threshold are occupied (c-space)
    "cell_cm": 0.67,                 # planner grid cell (the authors' grid: 0.67 cm)
    "cost_weight": 1.0,              # cost-to-go edge weight: length * (1 + cost_weight * C)
    "max_translation_cycles": 10,    # N_T: most consecutive cycles of one translation gait
    "border_is_obstacle": True,      # the robot must stay inside the camera's view
    "search": "complete",            # default search: "complete" or "greedy"
    "objective": "cycles",           # complete search minimises "cycles", "length" or "time"
    # How a successor is checked against obstacles: "margin" = the hub stays in the inflated
    # c-space above (a fixed margin); "chance" = at every cycle the footprint (a disc of
    # robot_radius_cm) clears the obstacles with probability >= 1 - epsilon under the pose
    # spread propagated from the gaits' covariances (spread.py, docs/planner.md).
    "collision_check": "margin",
    "epsilon": 0.01,                 # chance check: most collision probability per cycle
    "spread_horizon_cycles": 10,     # chance check: the spread grows for this many cycles, then holds
    "start_sigma_cm": 0.5,           # chance check: spread of the start pose (the localizer's)
    "start_sigma_deg": 2.0,
    "gait_switch_s": 0.45,           # time objective: what a switch between two gaits costs
    "heuristic_weight": 3.0,         # weighted A*: f = g + w * h (speed over optimality)
    "closed_xy_cm": 2.0,             # closed-set bins of the complete search
    "closed_theta_deg": 15.0,
    "max_expansions": 20000,         # the complete search gives up after this many expansions
}
# The chance check's epsilon must stay below this: at 0.5 the constraint's z is 0 (a plan may
# pass with its mean on the obstacle's edge), above it negative.
EPSILON_BELOW = 0.5
# Size guards, refused when the world is loaded (before any allocation): a world image and a
# planner grid beyond these take minutes and gigabytes (a 20000 x 20000 image: 41 s, 7.5 GB).
MAX_IMAGE_PIXELS = 25_000_000        # the world image (5000 x 5000); World 1 is 1920 x 1080
MAX_GRID_CELLS = 4_000_000           # planner grid cells (2000 x 2000); World 1 is 305 x 172
# Above this many cells the cost map takes seconds (4 M cells: 12 s, 1 GB), so the commands say
# what they are doing before they start.
LARGE_GRID_CELLS = 500_000
SEARCHES = ("complete", "greedy")
OBJECTIVES = ("cycles", "length", "time")
COLLISION_CHECKS = ("margin", "chance")
_CHOICES = {"search": SEARCHES, "objective": OBJECTIVES, "collision_check": COLLISION_CHECKS}
_MAY_BE_ZERO = ("gait_switch_s", "start_sigma_cm", "start_sigma_deg")


def check_planner_params(params: dict, where: str) -> dict:
    """Validate planner parameters; ``where`` prefixes every message (file and section)."""
    out = dict(PLANNER_DEFAULTS)
    for key, value in params.items():
        if key not in PLANNER_DEFAULTS:
            raise WorldError(f"{where}: unknown planner parameter '{key}'"
                             f" (known: {', '.join(PLANNER_DEFAULTS)})")
        default = PLANNER_DEFAULTS[key]
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise WorldError(f"{where}: field '{key}' must be true or false, got {value!r}")
        elif isinstance(default, str):
            allowed = _CHOICES[key]
            if value not in allowed:
                raise WorldError(f"{where}: field '{key}' must be one of {allowed}, got {value!r}")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise WorldError(f"{where}: field '{key}' must be a positive integer, got {value!r}")
        else:
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value) or value < 0 or (value == 0 and key not in _MAY_BE_ZERO)):
                raise WorldError(f"{where}: field '{key}' must be a positive number, got {value!r}")
            value = float(value)
        out[key] = value
    if not out["epsilon"] < EPSILON_BELOW:
        raise WorldError(f"{where}: field 'epsilon' must be below {EPSILON_BELOW:g} (a collision"
                         f" probability per cycle), got {out['epsilon']}")
    if not out["occupancy_threshold"] < 1.0:
        raise WorldError(f"{where}: field 'occupancy_threshold' must be below 1 (cost is 1 on an"
                         f" obstacle), got {out['occupancy_threshold']}")
    # The c-space rule: a cell is occupied when C = exp(-d / decay) > threshold, i.e. when the
    # distance d to the nearest obstacle is below decay * ln(1 / threshold). That inflation must
    # cover the robot's radius plus one grid cell (rasterisation and sampling between checks),
    # or the hub centre could be planned close enough for the body to touch an obstacle.
    inflation = inflation_cm(out)
    needed = out["robot_radius_cm"] + out["cell_cm"]
    if inflation < needed:
        raise WorldError(
            f"{where}: fields 'cost_decay_cm' ({out['cost_decay_cm']}) and 'occupancy_threshold'"
            f" ({out['occupancy_threshold']}) inflate obstacles by only {inflation:.2f} cm;"
            f" need at least robot_radius_cm + cell_cm = {needed:.4g} cm")
    return out


def check_grid_size(size_cm, cell_cm: float, where: str) -> int:
    """The planner grid's cell count for a world of size_cm (w, h); WorldError over MAX_GRID_CELLS."""
    w_cells = math.ceil(size_cm[0] / cell_cm - 1e-9)
    h_cells = math.ceil(size_cm[1] / cell_cm - 1e-9)
    if w_cells * h_cells > MAX_GRID_CELLS:
        raise WorldError(f"{where}: a {size_cm[0]:.4g} x {size_cm[1]:.4g} cm world in cells of"
                         f" {cell_cm:g} cm is {w_cells:,} x {h_cells:,} cells, over the limit of"
                         f" {MAX_GRID_CELLS:,}")
    return w_cells * h_cells


def inflation_cm(params: dict) -> float:
    """Distance from an obstacle below which a cell is occupied in the c-space."""
    return params["cost_decay_cm"] * math.log(1.0 / params["occupancy_threshold"])


@dataclass(frozen=True)
class World:
    name: str
    path: Path | None
    image: np.ndarray            # grayscale image as loaded, rows top-down
    obstacle_mask: np.ndarray    # bool, True = obstacle (occupied or unknown), rows top-down
    resolution_cm: float         # cm per pixel
    origin_cm: tuple[float, float]
    start: tuple[float, float, float]   # x_cm, y_cm, theta_deg
    goal: tuple[float, float]           # x_cm, y_cm
    goal_radius_cm: float
    planner: dict = field(default_factory=dict)
    description: str = ""
    image_file: Path | None = None      # the image file it was read from (None: given in memory)

    @property
    def height_px(self) -> int:
        return self.obstacle_mask.shape[0]

    @property
    def width_px(self) -> int:
        return self.obstacle_mask.shape[1]

    @property
    def size_cm(self) -> tuple[float, float]:
        return (self.width_px * self.resolution_cm, self.height_px * self.resolution_cm)

    def world_to_px(self, x_cm, y_cm):
        """World (cm) -> pixel coordinates (u, v), floats; integers are pixel centres."""
        r, (ox, oy) = self.resolution_cm, self.origin_cm
        u = (np.asarray(x_cm, dtype=float) - ox) / r - 0.5
        v = self.height_px - (np.asarray(y_cm, dtype=float) - oy) / r - 0.5
        return u, v

    def px_to_world(self, u, v):
        """Pixel coordinates (u, v) -> world (x_cm, y_cm)."""
        r, (ox, oy) = self.resolution_cm, self.origin_cm
        x = (np.asarray(u, dtype=float) + 0.5) * r + ox
        y = (self.height_px - np.asarray(v, dtype=float) - 0.5) * r + oy
        return x, y

    def is_obstacle(self, x_cm, y_cm):
        """True where (x, y) falls on an obstacle pixel or outside the image."""
        u, v = self.world_to_px(x_cm, y_cm)
        iu, iv = np.rint(u).astype(int), np.rint(v).astype(int)
        inside = (iu >= 0) & (iu < self.width_px) & (iv >= 0) & (iv < self.height_px)
        out = np.ones(np.shape(iu), dtype=bool)
        out[inside] = self.obstacle_mask[iv[inside], iu[inside]]
        return out

    def with_task(self, start=None, goal=None, goal_radius_cm=None) -> "World":
        """A copy with another start (x, y, theta_deg), goal (x, y) or goal radius."""
        return replace(self,
                       start=self.start if start is None else tuple(float(v) for v in start),
                       goal=self.goal if goal is None else tuple(float(v) for v in goal),
                       goal_radius_cm=self.goal_radius_cm if goal_radius_cm is None
                       else float(goal_radius_cm))


def _get(doc: dict, key: str, path, where: str = ""):
    if not isinstance(doc, dict) or key not in doc:
        raise WorldError(f"{path}: missing field '{where}{key}'")
    return doc[key]


def _num(value, name: str, path, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise WorldError(f"{path}: field '{name}' must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise WorldError(f"{path}: field '{name}' must be positive, got {value!r}")
    return float(value)


def obstacle_mask_from_image(image: np.ndarray, negate: int, occupied_thresh: float,
                             free_thresh: float) -> np.ndarray:
    """map_server's trinary interpretation; unknown pixels count as obstacles (conservative)."""
    p = image.astype(float) / 255.0
    occ = p if negate else 1.0 - p
    free = occ < free_thresh
    return ~free   # occupied (occ > occupied_thresh) and unknown in between


def parse_world(doc, path: str | Path, image: np.ndarray | None = None) -> World:
    """Validate a decoded world document; the image is read relative to the file's folder."""
    path = Path(path)
    if not isinstance(doc, dict):
        raise WorldError(f"{path}: expected a YAML mapping at the top level")
    image_name = _get(doc, "image", path)
    if not isinstance(image_name, str) or not image_name:
        raise WorldError(f"{path}: field 'image' must be a file name")
    res_m = _num(_get(doc, "resolution", path), "resolution", path, positive=True)
    origin = _get(doc, "origin", path)
    if (not isinstance(origin, list) or len(origin) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                       for v in origin)):
        raise WorldError(f"{path}: field 'origin' must be [x, y, yaw], finite numbers in metres and radians")
    if abs(origin[2]) > 1e-9:
        raise WorldError(f"{path}: field 'origin': a rotated map (yaw {origin[2]}) is not supported")
    negate = doc.get("negate", 0)
    if negate not in (0, 1):
        raise WorldError(f"{path}: field 'negate' must be 0 or 1, got {negate!r}")
    occ_t = _num(doc.get("occupied_thresh", 0.65), "occupied_thresh", path)
    free_t = _num(doc.get("free_thresh", 0.196), "free_thresh", path)
    if not 0.0 <= free_t <= occ_t <= 1.0:
        raise WorldError(f"{path}: fields 'free_thresh' ({free_t}) and 'occupied_thresh' ({occ_t})"
                         " must satisfy 0 <= free_thresh <= occupied_thresh <= 1")
    mode = doc.get("mode", "trinary")
    if mode != "trinary":
        raise WorldError(f"{path}: field 'mode': only map_server's 'trinary' mode is supported,"
                         f" got {mode!r}")

    start = _get(doc, "start", path)
    sx = _num(_get(start, "x_cm", path, "start."), "start.x_cm", path)
    sy = _num(_get(start, "y_cm", path, "start."), "start.y_cm", path)
    st = _num(_get(start, "theta_deg", path, "start."), "start.theta_deg", path)
    goal = _get(doc, "goal", path)
    gx = _num(_get(goal, "x_cm", path, "goal."), "goal.x_cm", path)
    gy = _num(_get(goal, "y_cm", path, "goal."), "goal.y_cm", path)
    goal_r = _num(_get(doc, "goal_radius_cm", path), "goal_radius_cm", path, positive=True)
    planner_doc = doc.get("planner", {}) or {}
    if not isinstance(planner_doc, dict):
        raise WorldError(f"{path}: field 'planner' must be a mapping of parameters")
    params = check_planner_params(planner_doc, f"{path}: planner")

    image_path = None
    if image is None:
        image_path = path.parent / image_name
        if not image_path.is_file():
            raise WorldError(f"{path}: field 'image': file {image_path} not found")
        _check_png_size(image_path, path)
        image = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise WorldError(f"{path}: field 'image': {image_path} is not a readable image")
    h_px, w_px = image.shape[:2]
    if h_px * w_px > MAX_IMAGE_PIXELS:
        raise WorldError(f"{path}: field 'image': {w_px} x {h_px} pixels is over the limit of"
                         f" {MAX_IMAGE_PIXELS:,} pixels")
    check_grid_size((w_px * res_m * 100.0, h_px * res_m * 100.0), params["cell_cm"],
                    f"{path}: fields 'resolution' ({res_m:g} m/px) and 'planner.cell_cm'")
    mask = obstacle_mask_from_image(image, negate, occ_t, free_t)
    world = World(name=str(doc.get("name", path.stem)), path=path, image=image,
                  obstacle_mask=mask, resolution_cm=res_m * 100.0,
                  origin_cm=(origin[0] * 100.0, origin[1] * 100.0),
                  start=(sx, sy, st), goal=(gx, gy), goal_radius_cm=goal_r, planner=params,
                  description=str(doc.get("description", "")), image_file=image_path)
    w_cm, h_cm = world.size_cm
    ox, oy = world.origin_cm
    for name, (x, y) in (("start", (sx, sy)), ("goal", (gx, gy))):
        if not (ox <= x <= ox + w_cm and oy <= y <= oy + h_cm):
            raise WorldError(f"{path}: field '{name}' ({x}, {y}) cm lies outside the map"
                             f" (x {ox}..{ox + w_cm:.1f}, y {oy}..{oy + h_cm:.1f} cm)")
    return world


def _check_png_size(image_path: Path, path: Path) -> None:
    """Refuse an over-large PNG from its header, before decoding it allocates the pixels."""
    with open(image_path, "rb") as fh:
        head = fh.read(24)
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        w_px, h_px = struct.unpack(">II", head[16:24])
        if w_px * h_px > MAX_IMAGE_PIXELS:
            raise WorldError(f"{path}: field 'image': {image_path} is {w_px} x {h_px} pixels, over"
                             f" the limit of {MAX_IMAGE_PIXELS:,} pixels")


def load_world(path: str | Path) -> World:
    """Load and validate a world file; errors name the file and the field."""
    path = Path(path)
    return parse_world(read_yaml(path, "world file", WorldError), path)
