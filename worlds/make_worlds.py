"""Regenerate the world files in this folder: `python worlds/make_worlds.py` from the repo root.

The paper's three worlds use the authors' obstacle images (worldN.png, copied unchanged from
shared/data/paper-worlds/); the others are drawn here as rectangles on an image of the same size
and resolution (1920 x 1080 px, 1.06314 mm/px, ~204 x 115 cm). Every YAML is written from the
table below, so the comments and the parameters stay consistent.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
W, H = 1920, 1080
MM_PER_PX = 1.06314
R_CM = MM_PER_PX / 10.0

PLANNER = """\
# The planner. C-space rule: a cell is occupied when C = exp(-d / cost_decay_cm) exceeds
# occupancy_threshold, i.e. when d < cost_decay_cm * ln(1 / occupancy_threshold)
# = 10 * ln(1 / 0.30) = 12.04 cm. That must be >= robot_radius_cm + cell_cm (11 + 0.67 cm), so
# the 22 cm body clears every obstacle while the hub centre stays in free cells.
planner:
  robot_radius_cm: 11.0
  cost_decay_cm: 10.0
  occupancy_threshold: 0.30
  cell_cm: 0.67
  cost_weight: 1.0
  max_translation_cycles: 10
  border_is_obstacle: true
  search: complete
  objective: cycles
"""

# name: (description, start (x, y, theta), goal (x, y), rectangles in cm (x0, y0, x1, y1) or None)
WORLDS = {
    "world1": ("Paper World 1 (three walls). Start left of the first wall, goal right of it:"
               " the plan detours over the wall's top end.",
               (20.0, 62.0, 90.0), (72.0, 62.0), None),
    "world2": ("Paper World 2 (two blocks). Start low on the left, goal above the right block:"
               " the plan zig-zags under the first block, up between them and over the second.",
               (28.0, 20.0, 0.0), (125.0, 92.0), None),
    "world3": ("Paper World 3 (five blocks). Start top-left, goal between the middle and right"
               " blocks: the plan passes between the top pair and the L-shaped pair.",
               (22.0, 92.0, -30.0), (128.0, 60.0), None),
    "open": ("Open field: no obstacles but the border.", (30.0, 30.0, 0.0), (120.0, 80.0), []),
    "deadend": ("Dead end for greedy descent: a wall with a slit only 1.3 cm wider than the"
                " robot's c-space allows. No single rotate-translate pair from the slit's mouth"
                " lowers the cost-to-go, so the greedy search stalls there; the complete search"
                " threads the slit by switching translation gaits.",
                (60.0, 40.0, 0.0), (140.0, 40.0),
                [(98.0, 0.0, 102.0, 27.3), (98.0, 52.7, 102.0, 85.0)]),
    "maze": ("Maze: two staggered walls and a block force an S-shaped path: over the first"
             " wall, under the second, up to the goal beside the block.",
             (35.0, 30.0, 90.0), (130.0, 80.0),
             [(60.0, 0.0, 65.0, 70.0), (100.0, 45.0, 105.0, 115.0), (150.0, 50.0, 175.0, 80.0)]),
}


def draw(rects) -> np.ndarray:
    img = np.full((H, W), 255, np.uint8)
    for x0, y0, x1, y1 in rects:
        u0, u1 = int(round(x0 / R_CM)), int(round(x1 / R_CM))
        v0, v1 = int(round(H - y1 / R_CM)), int(round(H - y0 / R_CM))
        img[max(v0, 0):min(v1, H), max(u0, 0):min(u1, W)] = 0
    return img


def write(name, description, start, goal):
    text = f"""\
# {description}
name: {name}
description: "{description}"
# ROS map_server keys, unchanged meanings
image: {name}.png
resolution: {MM_PER_PX / 1000.0}      # m per pixel
origin: [0.0, 0.0, 0.0]      # m, m, rad: the image's bottom-left corner
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
# The task
start: {{x_cm: {start[0]}, y_cm: {start[1]}, theta_deg: {start[2]}}}
goal: {{x_cm: {goal[0]}, y_cm: {goal[1]}}}
goal_radius_cm: 3.0
{PLANNER}"""
    (HERE / f"{name}.yaml").write_text(text)


def main():
    for name, (description, start, goal, rects) in WORLDS.items():
        if rects is not None:
            cv2.imwrite(str(HERE / f"{name}.png"), draw(rects), [cv2.IMWRITE_PNG_BILEVEL, 1])
        write(name, description, start, goal)


if __name__ == "__main__":
    main()
