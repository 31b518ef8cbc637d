"""`make run`, the README's main job, as a user runs it: the closed loop in simulation on World 1
with every default (1080p camera, gaits/sim.json, the lockstep clock), to the end."""
import json
import math
import subprocess
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]


def test_make_run_reaches_world1s_goal_and_writes_its_record(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(["make", "-s", "run", f"OUT={out}"], cwd=REPO, capture_output=True, text=True,
                       timeout=1800)
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    world = yaml.safe_load((REPO / "worlds" / "world1.yaml").read_text())
    assert s["world"] == "world1" and s["clock_mode"] == "lockstep"
    assert s["reached"] and s["collisions"] == 0, s["failure"]
    assert s["final_error_cm"] <= world["goal_radius_cm"]
    # in truth too, within the localizer's error at 1080p
    assert s["final_error_true_cm"] <= world["goal_radius_cm"] + 0.5
    assert (out / "report.png").stat().st_size > 10_000
    assert (out / "log.jsonl").stat().st_size > 0 and (out / "trace.txt").stat().st_size > 0
    gx, gy = world["goal"]["x_cm"], world["goal"]["y_cm"]
    last = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()
            if '"type":"frame"' in line][-1]
    assert math.hypot(last["truth"][0] - gx, last["truth"][1] - gy) == \
        pytest.approx(s["final_error_true_cm"], abs=0.01)
