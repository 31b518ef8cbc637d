"""World files: the shipped worlds load, the pixel convention, and bad files name the field."""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from terresoro.plan import WorldError, load_world

REPO = Path(__file__).resolve().parents[2]
WORLDS = sorted((REPO / "worlds").glob("*.yaml"))


def test_all_six_worlds_ship():
    assert {p.stem for p in WORLDS} >= {"world1", "world2", "world3", "open", "deadend", "maze"}


@pytest.mark.parametrize("path", WORLDS, ids=lambda p: p.stem)
def test_world_loads(path):
    w = load_world(path)
    assert w.obstacle_mask.dtype == bool and w.obstacle_mask.shape == (1080, 1920)
    assert w.resolution_cm == pytest.approx(0.106314)
    width, height = w.size_cm
    assert width == pytest.approx(204.12, abs=0.01) and height == pytest.approx(114.82, abs=0.01)
    # start-goal distances kept moderate for the simulated closed loop
    d = math.hypot(w.start[0] - w.goal[0], w.start[1] - w.goal[1])
    assert 40 <= d <= 130
    assert not w.is_obstacle(np.array([w.start[0]]), np.array([w.start[1]]))[0]


def test_paper_world_obstacles_are_the_png():
    w = load_world(REPO / "worlds" / "world1.yaml")
    # the first wall of World 1 (bounding box columns 394..453, rows 332..1069, slightly tilted)
    assert w.obstacle_mask[700, 405:440].all() and not w.obstacle_mask[700, 370:385].any()


def test_pixel_convention():
    w = load_world(REPO / "worlds" / "open.yaml")
    r, h = w.resolution_cm, w.height_px
    # bottom-left pixel's centre
    assert np.allclose(w.px_to_world(0, h - 1), (0.5 * r, 0.5 * r))
    # top-right pixel's centre
    assert np.allclose(w.px_to_world(w.width_px - 1, 0), ((w.width_px - 0.5) * r, (h - 0.5) * r))
    u, v = np.array([3.0, 700.25, 1919.0]), np.array([0.0, 12.5, 1079.0])
    assert np.allclose(w.world_to_px(*w.px_to_world(u, v)), (u, v))


def test_negate_and_thresholds(tmp_path):
    # a negated map: white pixels are obstacles
    img = np.zeros((50, 80), np.uint8)
    img[10:20, 30:40] = 255
    import cv2
    cv2.imwrite(str(tmp_path / "m.png"), img)
    doc = _doc(image="m.png", resolution=0.01, negate=1,
               start={"x_cm": 10, "y_cm": 10, "theta_deg": 0}, goal={"x_cm": 70, "y_cm": 40})
    doc["planner"] = {"robot_radius_cm": 2.0, "cell_cm": 0.5, "cost_decay_cm": 3.0}
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(doc))
    w = load_world(tmp_path / "m.yaml")
    assert w.obstacle_mask.sum() == 100 and w.obstacle_mask[15, 35]
    assert w.is_obstacle(np.array([35.0]), np.array([35.0]))[0]   # pixel (35, 15): y = 50 - 15.5


def _doc(**kw):
    doc = yaml.safe_load((REPO / "worlds" / "open.yaml").read_text())
    doc["image"] = str(REPO / "worlds" / "open.png")
    doc.update(kw)
    return doc


def _write(tmp_path, doc):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize("edit, field", [
    (lambda d: d.pop("image"), "'image'"),
    (lambda d: d.pop("resolution"), "'resolution'"),
    (lambda d: d.update(resolution=-1), "'resolution'"),
    (lambda d: d.update(origin=[0, 0]), "'origin'"),
    (lambda d: d.update(origin=[0, 0, 0.5]), "'origin'"),
    # a NaN origin was taken, and the error blamed 'start' (the map's y range "nan..nan")
    (lambda d: d.update(origin=[0, float("nan"), 0]), "'origin'"),
    (lambda d: d.update(negate=2), "'negate'"),
    (lambda d: d.update(free_thresh=0.9), "'free_thresh'"),
    (lambda d: d.pop("start"), "'start'"),
    (lambda d: d["start"].pop("x_cm"), "'start.x_cm'"),
    (lambda d: d["start"].update(theta_deg="north"), "'start.theta_deg'"),
    (lambda d: d["goal"].pop("y_cm"), "'goal.y_cm'"),
    (lambda d: d.update(goal={"x_cm": 500, "y_cm": 10}), "'goal'"),
    (lambda d: d.update(goal_radius_cm=0), "'goal_radius_cm'"),
    (lambda d: d.pop("goal_radius_cm"), "'goal_radius_cm'"),
    (lambda d: d["planner"].update(decay_cm=5), "'decay_cm'"),
    (lambda d: d["planner"].update(max_translation_cycles=2.5), "'max_translation_cycles'"),
    (lambda d: d["planner"].update(search="dfs"), "'search'"),
    (lambda d: d["planner"].update(border_is_obstacle="yes"), "'border_is_obstacle'"),
    # inflation 10 * ln(1/0.5) = 6.9 cm < robot radius 11 + cell 0.67: the body would touch
    (lambda d: d["planner"].update(occupancy_threshold=0.5), "'occupancy_threshold'"),
    (lambda d: d["planner"].update(robot_radius_cm=15), "robot_radius_cm"),
])
def test_bad_world_names_file_and_field(tmp_path, edit, field):
    doc = _doc()
    edit(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(WorldError) as exc:
        load_world(path)
    assert str(path) in str(exc.value) and field in str(exc.value), str(exc.value)


def test_numbers_in_e_notation_without_a_point_are_numbers(tmp_path):
    # YAML 1.1 (PyYAML's) reads 3e0 as a string: "must be a finite number, got '3e0'"
    path = _write(tmp_path, _doc())
    path.write_text(path.read_text().replace("goal_radius_cm: 3.0", "goal_radius_cm: 3e0"))
    assert "3e0" in path.read_text()
    assert load_world(path).goal_radius_cm == 3.0


def test_missing_image_file_and_bad_yaml(tmp_path):
    path = _write(tmp_path, _doc(image="nowhere.png"))
    with pytest.raises(WorldError, match=r"field 'image': file .*nowhere.png not found"):
        load_world(path)
    (tmp_path / "broken.yaml").write_text("image: [unclosed")
    with pytest.raises(WorldError, match="broken.yaml: not valid YAML"):
        load_world(tmp_path / "broken.yaml")
    with pytest.raises(WorldError, match="world file not found"):
        load_world(tmp_path / "absent.yaml")
