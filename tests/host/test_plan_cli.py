"""`terresoro plan`: plan.json contents, the plot, and the failures' exit codes and messages."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from terresoro.cli import main
from terresoro.gaitlib import load_library
from terresoro.plan import PlanFileError, load_plan

REPO = Path(__file__).resolve().parents[2]


def test_plan_command_writes_plan_json_and_plot(tmp_path, capsys):
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    rc = main(["plan", "--world", str(REPO / "worlds" / "world1.yaml"),
               "--out", str(out), "--plot", str(png)])
    assert rc == 0
    assert "world1: complete search" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    lib = load_library()
    assert doc["gait_library"] == {"name": "reference", "hash": f"0x{lib.hash:08x}",
                                   "file": str(lib.path)}
    assert doc["start"] == {"x_cm": 20.0, "y_cm": 62.0, "theta_deg": 90.0}
    assert doc["goal"] == {"x_cm": 72.0, "y_cm": 62.0}
    assert doc["world"]["name"] == "world1"
    assert sum(s["cycles"] for s in doc["steps"]) == len(doc["poses"]) == doc["summary"]["cycles"]
    last = doc["poses"][-1]
    assert math.hypot(last["x_cm"] - 72.0, last["y_cm"] - 62.0) <= doc["goal_radius_cm"]
    assert set(doc["poses"][0]) == {"step", "cycle", "x_cm", "y_cm", "theta_deg"}
    assert doc["planner"]["robot_radius_cm"] == 11.0 and doc["planner"]["search"] == "complete"
    plan = load_plan(out)
    assert [s.gait for s in plan.steps] == [s["gait"] for s in doc["steps"]]
    assert plan.params == doc["planner"]
    assert plan.library_hash == lib.hash
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000


def test_greedy_dead_end_exits_non_zero_with_reason(tmp_path, capsys):
    out = tmp_path / "plan.json"
    rc = main(["plan", "--world", str(REPO / "worlds" / "deadend.yaml"), "--search", "greedy",
               "--out", str(out)])
    assert rc == 1 and not out.exists()
    err = capsys.readouterr().err
    assert "no plan: greedy search stuck" in err and "try --search complete" in err


def test_start_override_and_bad_inputs(tmp_path, capsys):
    out = tmp_path / "p.json"
    world = str(REPO / "worlds" / "open.yaml")
    assert main(["plan", "--world", world, "--start", "40,40,45", "--out", str(out),
                 "--set", "max_translation_cycles=6"]) == 0
    assert load_plan(out).start == (40.0, 40.0, 45.0)
    assert main(["plan", "--world", world, "--start", "40,40", "--out", str(out)]) == 2
    assert "argument --start: must be X,Y,THETA" in capsys.readouterr().err
    assert main(["plan", "--world", str(tmp_path / "none.yaml"), "--out", str(out)]) == 2
    assert "world file not found" in capsys.readouterr().err
    assert main(["plan", "--world", world, "--start", "3,50,0", "--out", str(out)]) == 1
    assert "start (3.0, 50.0) cm is in the c-space obstacle" in capsys.readouterr().err
    assert main(["plan", "--world", world, "--set", "cell_cm=-1", "--out", str(out)]) == 2
    assert "--set: field 'cell_cm' must be a positive number" in capsys.readouterr().err
    # a number in e-notation without a point is a number (PyYAML's YAML 1.1 read it as a string)
    assert main(["plan", "--world", world, "--set", "cell_cm=1e0", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["planner"]["cell_cm"] == 1.0


def test_plan_file_errors_name_the_field(tmp_path):
    out = tmp_path / "plan.json"
    assert main(["plan", "--world", str(REPO / "worlds" / "open.yaml"), "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    doc["poses"][3].pop("y_cm")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(PlanFileError, match=r"bad.json: missing field 'poses\[3\].y_cm'"):
        load_plan(bad)
    doc = json.loads(out.read_text())
    doc["gait_library"]["hash"] = "xyz"
    bad.write_text(json.dumps(doc))
    with pytest.raises(PlanFileError, match="'gait_library.hash' must be a hex string"):
        load_plan(bad)


def test_a_failed_search_is_drawn_where_it_stopped(tmp_path, capsys):
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    rc = main(["plan", "--world", str(REPO / "worlds" / "deadend.yaml"), "--search", "greedy",
               "--out", str(out), "--plot", str(png)])
    assert rc == 1 and not out.exists()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
    assert f"wrote {png} (the failed search)" in capsys.readouterr().out


def test_a_failed_search_says_where_it_stopped():
    import re

    from terresoro.plan import Planner, PlanningError, load_world
    from terresoro.plan.plot import where_it_stopped
    world, lib = load_world(REPO / "worlds" / "deadend.yaml"), load_library()
    planner = Planner(world, lib)
    with pytest.raises(PlanningError) as err:
        planner.plan(search="greedy")
    # the judge: the position the greedy search's own message names
    x, y = (float(v) for v in re.search(r"stuck at \(([-\d.]+), ([-\d.]+)\)", str(err.value)).groups())
    expanded, explored, at = where_it_stopped(planner, "greedy", world.goal)
    assert at[:2] == pytest.approx((x, y), abs=0.06)
    assert len(expanded) >= 1 and len(explored) > 0
    # the complete search, cut short: shown at the expanded pose nearest the goal by cost-to-go
    planner = Planner(world, lib, max_expansions=40)
    with pytest.raises(PlanningError, match="max_expansions"):
        planner.plan(search="complete")
    expanded, _, at = where_it_stopped(planner, "complete", world.goal)
    assert len(expanded) == 40
    ctg = planner.cost_to_go(world.goal)
    costs = [ctg[planner.costmap.cell_of(e[0], e[1])] for e in expanded]
    assert at[:2] == pytest.approx(tuple(expanded[int(np.argmin(costs))][:2]))
