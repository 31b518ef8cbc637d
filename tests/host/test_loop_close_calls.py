"""The closed loop near obstacles, judged by the test's own eyes.

The other loop tests walk short tasks far from every obstacle, where ``collisions == 0`` cannot
fail. Here the tasks pass a few centimetres from an obstacle's edge (found by planning random
short tasks across obstacle corners, `docs/robustness.md`), one task starts with the body on an
obstacle, and every frame's true pose is judged again by an independent footprint check written
here — the robot file and the world's PNG read raw, a distance transform, each limb as its axis
with a half-width — so a simulator that stops seeing contacts fails this file.
"""
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from terresoro.loop import session

REPO = Path(__file__).resolve().parents[2]
SCALE = 0.4
# (world, start (x, y, theta), goal): planned paths come within about 5 cm of an obstacle edge
CLOSE_PASSES = [
    ("world1", (154.8, 90.3, 0.0), (180.6, 73.0)),
    ("world2", (92.7, 67.8, 45.0), (114.8, 86.6)),
    ("world3", (98.2, 18.8, 90.0), (85.3, 47.0)),
]
TOLERANCE_CM = 0.3       # the two judges sample the footprint differently


class Judge:
    """Clearance of the robot's body from the world's obstacles, from the raw files."""

    def __init__(self, world_name):
        spec = yaml.safe_load((REPO / "worlds" / f"{world_name}.yaml").read_text())
        img = cv2.imread(str(REPO / "worlds" / spec["image"]), cv2.IMREAD_GRAYSCALE)
        occupied = (255 - img.astype(float)) / 255.0 > spec["occupied_thresh"]   # map_server, negate 0
        self.cm_per_px = spec["resolution"] * 100.0
        self.h, self.w = img.shape
        free = (~occupied).astype(np.uint8)
        free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = 0        # the image's edge is a wall
        self.dist_cm = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * self.cm_per_px
        body = yaml.safe_load((REPO / "robots" / "terresoro.yaml").read_text())["body"]
        self.hub_r = body["hub_radius_cm"]
        self.half_w = 0.5 * body["limb_width_cm"]
        self.length = body["limb_length_cm"]
        self.curled = body["curled_length_factor"]
        self.angles = [math.radians(a) for a in body["limb_angles_deg"]]

    def _clear(self, x, y):
        u = np.clip(np.rint(x / self.cm_per_px - 0.5).astype(int), 0, self.w - 1)
        v = np.clip(np.rint(self.h - 0.5 - y / self.cm_per_px).astype(int), 0, self.h - 1)
        return self.dist_cm[v, u]

    def margin_cm(self, x, y, theta_deg, state):
        """Smallest clearance of any part of the body (negative: overlapping an obstacle)."""
        th = math.radians(theta_deg)
        worst = float(self._clear(np.array([x]), np.array([y]))[0]) - self.hub_r
        for limb, a in enumerate(self.angles):
            curled = (state >> (3 - limb)) & 1
            reach = self.length * (self.curled if curled else 1.0)
            s = np.linspace(self.hub_r, reach - self.half_w, 24)
            px, py = x + s * math.cos(th + a), y + s * math.sin(th + a)
            worst = min(worst, float(self._clear(px, py).min()) - self.half_w)
        return worst


def run(tmp_path, world, start, goal, seed=11):
    out = tmp_path / world
    opts = session.Options(world=f"worlds/{world}.yaml", sim=True, seed=seed, out=str(out),
                           camera_scale=SCALE, progress=False, report=False, start=start, goal=goal)
    summary = session.run(opts)
    frames = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    return summary, [f for f in frames if f["type"] == "frame"]


@pytest.mark.parametrize("world,start,goal", CLOSE_PASSES, ids=[c[0] for c in CLOSE_PASSES])
def test_a_close_pass_reaches_the_goal_and_the_simulator_sees_what_the_judge_sees(tmp_path, world, start, goal):
    summary, frames = run(tmp_path, world, start, goal)
    judge = Judge(world)
    margins = [judge.margin_cm(*f["truth"], f["state"]) for f in frames]
    # The task does pass close: the hub centre comes within 8 cm of a limb's full reach (11 cm)
    # from an obstacle (the loop plans 4.5 cm clear: the world's c-space plus its 3.5 cm margin).
    # The straight lines of these tasks cross obstacles or pass within a centimetre.
    centre = min(float(judge._clear(np.array([f["truth"][0]]), np.array([f["truth"][1]]))[0]) for f in frames)
    assert centre - judge.length < 8.0, f"the closest pass was {centre - judge.length:.1f} cm: not a close call"
    for f, m in zip(frames, margins):
        if m < -TOLERANCE_CM:
            assert f["collided"], f"t={f['t']}: the body overlaps an obstacle by {-m:.2f} cm, simulator saw no contact"
        if m > TOLERANCE_CM:
            assert not f["collided"], f"t={f['t']}: {m:.2f} cm clear, simulator saw a contact"
    assert summary["reached"], summary["failure"]
    assert summary["collisions"] == 0
    # the goal is reached in truth, not only as measured
    radius = yaml.safe_load((REPO / "worlds" / f"{world}.yaml").read_text())["goal_radius_cm"]
    tx, ty = frames[-1]["truth"][:2]
    assert math.hypot(tx - goal[0], ty - goal[1]) <= radius + 1.0
    assert summary["final_error_true_cm"] == pytest.approx(math.hypot(tx - goal[0], ty - goal[1]), abs=0.01)


def test_a_body_on_an_obstacle_is_a_collision_and_is_counted(tmp_path):
    """Start with the hub 7 cm from World 2's first block, facing it: limbs of 11 cm reach into
    it. The run cannot plan from there; the contact is counted. (Steering by the field could
    not lead the robot off the block and the run failed on no progress; steering by value
    takes it off and on to the goal: the contact is counted all the same.)"""
    judge = Judge("world2")
    # find the point 7 cm from the block's left edge, at the height of its middle
    spec = yaml.safe_load((REPO / "worlds" / "world2.yaml").read_text())
    y = 50.0
    xs = np.arange(5.0, 150.0, 0.1)
    clear = judge._clear(xs, np.full_like(xs, y))
    x_edge = float(xs[np.argmax(clear < 0.05)])
    start = (x_edge - 7.0, y, 0.0)
    assert judge.margin_cm(*start, 0) < -2.0          # the judge: overlapping by centimetres
    summary, frames = run(tmp_path, "world2", start, tuple(spec["goal"].values()))
    assert frames[0]["collided"]
    assert summary["collisions"] >= 1
