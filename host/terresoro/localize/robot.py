"""The robot file (YAML): marker layout, marker colour and body outline.

Read by localization (markers and colour), the simulator's overhead-camera renderer (everything)
and the plots (body outline). Lengths in cm in the body frame: origin at the hub centre, x forward,
y to the left, angles counter-clockwise from +x. See ``robots/terresoro.yaml`` and
docs/localization.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from terresoro.docfile import read_yaml

DEFAULT_ROBOT = Path(__file__).resolve().parents[3] / "robots" / "terresoro.yaml"


class RobotFileError(ValueError):
    """A robot file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Body:
    colour_bgr: tuple[int, int, int]
    hub_radius_cm: float
    limb_length_cm: float            # hub centre to limb tip, uncurled
    limb_width_cm: float
    curled_length_factor: float      # tip distance of a curled limb = factor * limb_length_cm
    limb_angles_deg: tuple[float, ...]  # limb i points this way in the body frame (limb0 = MSB)

    def limb_tip_cm(self, limb: int, state: int) -> np.ndarray:
        """Body-frame tip of one limb in a curl state (bit 3 - limb set = curled)."""
        curled = (state >> (3 - limb)) & 1
        length = self.limb_length_cm * (self.curled_length_factor if curled else 1.0)
        a = math.radians(self.limb_angles_deg[limb])
        return np.array([length * math.cos(a), length * math.sin(a)])

    @property
    def radius_cm(self) -> float:
        """Radius of a disc that holds the whole robot in any state."""
        return max(self.hub_radius_cm, self.limb_length_cm + 0.5 * self.limb_width_cm)


@dataclass(frozen=True)
class Robot:
    name: str
    markers_cm: np.ndarray           # (N, 2) marker centres, body frame
    marker_radius_cm: float
    hsv_low: tuple[int, int, int]    # OpenCV HSV, H in 0..179
    hsv_high: tuple[int, int, int]
    body: Body
    marker_colour_bgr: tuple[int, int, int] = (255, 140, 20)  # only the renderer uses it
    path: Path | None = field(default=None, compare=False)

    @property
    def n_markers(self) -> int:
        return len(self.markers_cm)

    def marker_distances_cm(self) -> np.ndarray:
        d = self.markers_cm[:, None, :] - self.markers_cm[None, :, :]
        return np.hypot(d[..., 0], d[..., 1])


def _fail(path, msg):
    raise RobotFileError(f"{path}: {msg}")


# A body dimension beyond this is in another unit (mm): the footprint grid and the rendered
# body scale with it (limb_length_cm 1e9 ran the simulator out of memory). TerreSoRo is 22 cm
# across, limb tip to limb tip.
MAX_BODY_CM = 100.0      # [cm]


def _number_list(path, raw, key, n=None):
    if not isinstance(raw, (list, tuple)) or (n is not None and len(raw) != n):
        want = f"a list of {n} numbers" if n else "a list of numbers"
        _fail(path, f"'{key}' must be {want}, got {raw!r}")
    try:        # (float(): a number written as a string, '11', is taken as before)
        values = [float(v) for v in raw if not isinstance(v, bool)]
    except (TypeError, ValueError):
        values = []
    if len(values) != len(raw) or not all(math.isfinite(v) for v in values):
        _fail(path, f"'{key}' must hold finite numbers, got {raw!r}")
    return values


def _colour(path, raw, key):
    """A BGR colour: three whole numbers 0..255."""
    bgr = _number_list(path, raw, key, 3)
    if not all(v == int(v) and 0 <= v <= 255 for v in bgr):
        _fail(path, f"'{key}' must be 3 whole numbers 0..255 (B, G, R), got {raw!r}")
    return tuple(int(v) for v in bgr)


def _positive(path, raw, key, most: float = math.inf, unit: str = ""):
    try:
        v = math.nan if isinstance(raw, bool) else float(raw)
    except (TypeError, ValueError):
        v = math.nan
    if not math.isfinite(v):
        _fail(path, f"'{key}' must be a finite number, got {raw!r}")
    if not v > 0:
        _fail(path, f"'{key}' must be positive, got {v}")
    if v > most:
        _fail(path, f"'{key}' is {v:g}, over {most:g}{unit}")
    return v


def robot_from_dict(data: dict, path: str | Path = "<robot>") -> Robot:
    if not isinstance(data, dict):
        _fail(path, "the file must hold a mapping")
    for key in ("markers_cm", "marker_hsv", "body"):
        if key not in data:
            _fail(path, f"missing key '{key}'")

    raw = data["markers_cm"]
    if not isinstance(raw, list) or len(raw) < 3:
        _fail(path, f"'markers_cm' must list at least 3 markers as [x, y], got {raw!r}")
    markers = np.array([_number_list(path, m, f"markers_cm[{i}]", 2) for i, m in enumerate(raw)])
    d = np.hypot(*(markers[:, None, :] - markers[None, :, :]).transpose(2, 0, 1))
    radius = _positive(path, data.get("marker_radius_cm", 0.6), "marker_radius_cm", MAX_BODY_CM, " cm")
    close = np.argwhere(np.triu(d < 3 * radius, 1))
    if len(close):
        i, j = close[0]
        _fail(path, f"markers_cm[{i}] and markers_cm[{j}] are {d[i, j]:.2f} cm apart; "
                    f"they must be at least 3 marker radii ({3 * radius:.2f} cm) apart")

    hsv = data["marker_hsv"]
    if not isinstance(hsv, dict) or "low" not in hsv or "high" not in hsv:
        _fail(path, "'marker_hsv' must be a mapping with 'low' and 'high'")
    low = [int(v) for v in _number_list(path, hsv["low"], "marker_hsv.low", 3)]
    high = [int(v) for v in _number_list(path, hsv["high"], "marker_hsv.high", 3)]
    limits = (179, 255, 255)
    for name, vals in (("low", low), ("high", high)):
        for ch, v, top in zip("HSV", vals, limits):
            if not 0 <= v <= top:
                _fail(path, f"marker_hsv.{name}: {ch} = {v} is outside 0..{top}")
    for ch, lo, hi in zip("HSV", low, high):
        if lo > hi:
            _fail(path, f"marker_hsv: {ch} low {lo} is above high {hi}")

    b = data["body"]
    if not isinstance(b, dict):
        _fail(path, "'body' must be a mapping")
    try:
        angles = tuple(_number_list(path, b["limb_angles_deg"], "body.limb_angles_deg", 4))
        body = Body(
            colour_bgr=_colour(path, b["colour_bgr"], "body.colour_bgr"),
            hub_radius_cm=_positive(path, b["hub_radius_cm"], "body.hub_radius_cm", MAX_BODY_CM, " cm"),
            limb_length_cm=_positive(path, b["limb_length_cm"], "body.limb_length_cm", MAX_BODY_CM, " cm"),
            limb_width_cm=_positive(path, b["limb_width_cm"], "body.limb_width_cm", MAX_BODY_CM, " cm"),
            # a curled limb's tip comes closer to the hub, never further
            curled_length_factor=_positive(path, b["curled_length_factor"], "body.curled_length_factor", 1.0),
            limb_angles_deg=angles,
        )
    except KeyError as exc:
        _fail(path, f"missing key 'body.{exc.args[0]}'")
    far = float(np.max(np.hypot(markers[:, 0], markers[:, 1])))
    if far + radius > body.hub_radius_cm:
        _fail(path, f"a marker reaches {far + radius:.2f} cm from the hub centre, "
                    f"outside the hub (body.hub_radius_cm = {body.hub_radius_cm})")
    colour = data.get("marker_colour_bgr", (255, 140, 20))
    colour = _colour(path, colour, "marker_colour_bgr")
    return Robot(name=str(data.get("name", Path(str(path)).stem)), markers_cm=markers,
                 marker_radius_cm=radius, hsv_low=tuple(low), hsv_high=tuple(high), body=body,
                 marker_colour_bgr=colour, path=Path(path) if path != "<robot>" else None)


def load_robot(path: str | Path | None = None) -> Robot:
    """Read and check a robot file; ``None`` reads the default robot shipped with the repo."""
    path = Path(path) if path is not None else DEFAULT_ROBOT
    return robot_from_dict(read_yaml(path, "robot file", RobotFileError), path)
