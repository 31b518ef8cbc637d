"""Write a survey as a world file: map_server YAML + PNG, and a preview for the user to check."""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import yaml

from terresoro.plan.world import PLANNER_DEFAULTS

GOAL_RADIUS_CM = 3.0


def write_world(survey, out_yaml, *, name=None, goal_radius_cm: float = GOAL_RADIUS_CM,
                provenance: dict | None = None) -> dict:
    """Writes OUT.yaml, OUT.png (white free, black obstacle or unseen) and OUT.preview.png.
    Returns the paths written."""
    out_yaml = Path(out_yaml)
    png = out_yaml.with_suffix(".png")
    preview = out_yaml.with_name(out_yaml.stem + ".preview.png")
    occupied = survey.obstacles | ~survey.seen
    image = np.where(occupied, 0, 255).astype(np.uint8)
    x, y, th = survey.start
    doc = {
        "name": name or out_yaml.stem,
        "description": "Made by `terresoro world capture` from the overhead camera.",
        "image": png.name,
        "resolution": survey.resolution_cm / 100.0,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "start": {"x_cm": round(x, 2), "y_cm": round(y, 2), "theta_deg": round(th, 1)},
        "goal": {"x_cm": round(survey.goal_cm[0], 2), "y_cm": round(survey.goal_cm[1], 2)},
        "goal_radius_cm": float(goal_radius_cm),
        "planner": dict(PLANNER_DEFAULTS),
        "survey": {**survey.info, **(provenance or {})},
    }
    out_yaml.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(png), image):
        raise OSError(f"{png}: cannot write")
    cv2.imwrite(str(preview), draw_preview(survey))
    out_yaml.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return {"world": out_yaml, "image": png, "preview": preview}


def draw_preview(survey) -> np.ndarray:
    """The rectified view with the obstacles outlined (red), unseen ground greyed, the goal
    (green ring) and the start pose (yellow arrow)."""
    img = survey.rectified.copy()
    img[~survey.seen] = (img[~survey.seen] // 3 + 60).astype(np.uint8)
    contours, _ = cv2.findContours(survey.obstacles.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(img, contours, -1, (0, 0, 255), 2)
    r = survey.resolution_cm
    h = img.shape[0]

    def px(xc, yc):
        return int(round(xc / r - 0.5)), int(round(h - yc / r - 0.5))

    cv2.circle(img, px(*survey.goal_cm), int(round(3.0 / r)), (0, 200, 0), 2)
    x, y, th = survey.start
    tip = (x + 8 * math.cos(math.radians(th)), y + 8 * math.sin(math.radians(th)))
    cv2.arrowedLine(img, px(x, y), px(*tip), (0, 230, 255), 3, tipLength=0.3)
    return img
