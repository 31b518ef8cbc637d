"""survey/: a world from camera frames, on frames the simulator's camera renders (no twin)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from terresoro.localize import load_robot
from terresoro.localize.plane import Calibration, ScaleMapping
from terresoro.plan.world import load_world
from terresoro.sim.camera import OverheadCamera
from terresoro.survey import SurveyError, load_colours, survey_frames
from terresoro.survey.survey import Colours, in_range


@pytest.fixture(scope="module")
def scene():
    world = load_world("worlds/world2.yaml")
    scale = 0.5
    w, h = int(world.width_px * scale), int(world.height_px * scale)
    mask = cv2.resize(world.obstacle_mask.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
    s = scale / world.resolution_cm
    robot = load_robot()
    cam = OverheadCamera(robot, mask, px_per_cm=s, size=(w, h), target_cm=world.goal, seed=4)
    frames = [cam.render(world.start, 0, t_s=k / 30) for k in range(4)]
    cal = Calibration(plane=ScaleMapping(s, h), image_size=(w, h))
    return world, frames, cal, robot


def test_obstacles_goal_and_start_come_back(scene):
    world, frames, cal, robot = scene
    res = 2 * world.resolution_cm                    # half the world image's pixels: quicker
    s = survey_frames(frames, cal, robot, resolution_cm=res, size_cm=world.size_cm)
    truth = cv2.resize(world.obstacle_mask.astype(np.uint8), s.size_px, interpolation=cv2.INTER_AREA) > 0
    assert s.obstacles.shape == truth.shape
    for a, b in ((s.obstacles, truth), (truth, s.obstacles)):
        d = cv2.distanceTransform((~b).astype(np.uint8), cv2.DIST_L2, 5) * res
        assert d[a].max() <= 1.0 + res
    assert np.hypot(s.goal_cm[0] - world.goal[0], s.goal_cm[1] - world.goal[1]) < 0.3
    assert np.hypot(s.start[0] - world.start[0], s.start[1] - world.start[1]) < 0.3


def test_nothing_found_is_said(scene, tmp_path):
    world, frames, cal, robot = scene
    blank = [np.full_like(frames[0], 150)]
    with pytest.raises(SurveyError, match="no target found"):
        survey_frames(blank, cal, robot, size_cm=world.size_cm, resolution_cm=0.5)
    with pytest.raises(SurveyError, match="no obstacles found"):
        survey_frames(frames, cal, robot, Colours(obstacle=((100, 250, 250), (101, 255, 255))),
                      size_cm=world.size_cm, resolution_cm=0.5)
    other = Calibration(plane=cal.plane, image_size=(640, 480))
    with pytest.raises(SurveyError, match="640x480"):
        survey_frames(frames, other, robot)


def test_a_hue_range_may_wrap_round_red():
    hsv = np.array([[[175, 200, 200], [2, 200, 200], [12, 200, 200], [90, 200, 200]]], np.uint8)
    assert in_range(hsv, ((150, 60, 70), (5, 255, 255))).tolist() == [[True, True, False, False]]


@pytest.mark.parametrize("text, words", [("target_hsv: {low: [0, 0]}\n", "high"),
                                         ("target_hsv: {low: [0, 0, 0], high: [200, 1, 1]}\n", "0..179"),
                                         ("other: 1\n", "needs 'obstacle_hsv'")])
def test_bad_colour_files_are_named(tmp_path, text, words):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    with pytest.raises(SurveyError) as exc:
        load_colours(p)
    assert str(p) in str(exc.value) and words in str(exc.value)
