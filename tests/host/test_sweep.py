"""`terresoro sweep`: a grid of simulator runs on a local Ray, resumable, failures as rows.

Each run is a short task (about 8 cm from a fixed start, camera at 0.4 scale) so a run costs a few
seconds; Ray starts once for the module (the sweep uses a Ray that is already running and leaves
it running), with 2 CPUs like the CI machine; the tests of the grid alone need no Ray.
"""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import ray   # never skipped: scripts/setup.sh installs it (host[sweep])

from terresoro.cli import main
from terresoro.sweep import grid as G
from terresoro.sweep import settings as S
from terresoro.loop.runlog import WALL_TIME_FIELDS
from terresoro.sweep.pool import RayPool
from terresoro.sweep.record import RESULT_COLUMNS
from terresoro.sweep.runner import run_sweep

# Start (30, 50) cm heading +y, goal 8 cm ahead: free in both worlds (checked by the planner).
SHORT = ["--set", "start=30:50:90", "--set", "goal=30:58", "--set", "camera_scale=0.4"]
WORLDS = ["--world", "worlds/world2.yaml", "--world", "worlds/open.yaml"]


@pytest.fixture(scope="module")
def local_ray():
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=100 * 1024 * 1024)
    yield
    ray.shutdown()


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def sweep(*argv, figure=False):
    return main(["sweep", *argv, "--quiet"] + ([] if figure else ["--no-figure"]))


# ---- the grid, without Ray --------------------------------------------------------------------

def test_seeds_parse_ranges_and_lists():
    assert G.parse_seeds("1-3") == [1, 2, 3]
    assert G.parse_seeds("7") == [7]
    assert G.parse_seeds("5,1-2,2") == [1, 2, 5]
    for bad in ("", "a", "3-1", "1-", "-2", "1.5"):
        with pytest.raises(G.GridError):
            G.parse_seeds(bad)


def test_set_values_follow_the_options_field_types():
    assert S.parse_set("replan_every=5,10") == ("replan_every", [5, 10])
    assert S.parse_set("replan_threshold_cm=3,inf") == ("replan_threshold_cm", [3.0, float("inf")])
    assert S.parse_set("goal=22:78") == ("goal", [(22.0, 78.0)])
    assert S.parse_set("video=true,no") == ("video", [True, False])
    assert S.parse_set("speed=auto,8") == ("speed", ["auto", 8])
    assert S.parse_set("search=greedy") == ("search", ["greedy"])
    assert S.parse_set("loop=classic,uncertainty") == ("loop", ["classic", "uncertainty"])
    for bad in ("replan_every=2.5", "camera_scale=0", "goal=1:2:3", "search=bfs", "video=maybe",
                "loop=smart", "epsilon=0.5", "epsilon=0",
                "seed=1", "out=x", "nokey=1", "replan_every", "margin_cm=-1", "speed=0",
                "replan_every=5,5", "gaits=no/such.json", "gaits=worlds/open.yaml",
                "primitives=worlds/open.yaml"):
        with pytest.raises(S.SettingError):
            S.parse_set(bad)


def test_run_names_are_stable_safe_and_distinct():
    a = G.Grid.build(["worlds/world1.yaml"], [3], [("replan_every", [5]), ("goal", [(22.0, 78.5)])])
    b = G.Grid.build(["worlds/world1.yaml"], [3], [("goal", [(22.0, 78.5)]), ("replan_every", [5])])
    assert a.runs[0].name == b.runs[0].name == "world1-goal=22_78.5-replan_every=5-seed3"
    g = G.Grid.build(["worlds/world1.yaml", "worlds/open.yaml"], [1, 2],
                     [("replan_every", [5, 10]), ("camera_scale", [0.4])])
    names = [r.name for r in g.runs]
    assert len(set(names)) == len(names) == 8
    assert all(set(n) <= set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._=+-")
               for n in names)
    assert g.runs[0].options_kwargs()["world"] == os.path.abspath("worlds/world1.yaml")


def test_only_the_pool_imports_ray():
    pkg = Path(__file__).resolve().parents[2] / "host" / "terresoro"
    importers = sorted(str(p.relative_to(pkg)) for p in pkg.rglob("*.py")
                       if any(l.strip().startswith(("import ray", "from ray"))
                              for l in p.read_text().splitlines()))
    assert importers == ["sweep/pool.py"]


def test_results_csv_holds_no_wall_time_field():
    assert not set(RESULT_COLUMNS) & WALL_TIME_FIELDS


# ---- the command ------------------------------------------------------------------------------

def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    out = tmp_path / "sw"
    cases = [
        (["--seeds", "1-x"], "--seeds"),
        (["--seeds", "5-2"], "--seeds"),
        (["--seeds", "1", "--set", "replan_evry=5"], "replan_evry"),
        (["--seeds", "1", "--set", "replan_every=fast"], "replan_every=fast"),
        (["--seeds", "1", "--set", "camera_scale=-1"], "camera_scale"),
        (["--seeds", "1", "--set", "seed=4"], "--set seed"),
        (["--seeds", "1", "--workers", "0"], "--workers"),
        (["--seeds", "1", "--gaits", "worlds/open.yaml"], "--gaits worlds/open.yaml"),
        (["--seeds", "1", "--world", "gaits/sim.json"], "--world gaits/sim.json"),
    ]
    for extra, names in cases:
        assert sweep("--world", "worlds/open.yaml", "--out", str(out), *extra) == 2, extra
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and names in err and "Traceback" not in err, err
    assert sweep("--world", "worlds/nowhere.yaml", "--seeds", "1", "--out", str(out)) == 2
    assert "worlds/nowhere.yaml" in capsys.readouterr().err
    assert not out.exists()            # nothing written for a sweep that never started


def test_two_worlds_two_seeds_then_a_rerun_skips_all_four(local_ray, tmp_path, capsys):
    out = tmp_path / "sw"
    assert sweep(*WORLDS, "--seeds", "1-2", *SHORT, "--out", str(out), "--workers", "2") == 0
    table = capsys.readouterr().out
    rows = read_csv(out / "results.csv")
    assert [(r["world"], r["seed"]) for r in rows] == [("world2", "1"), ("world2", "2"),
                                                       ("open", "1"), ("open", "2")]
    for r in rows:
        assert r["reached"] == "true", r["failure"]
        assert r["goal"] == "30:58" and r["camera_scale"] == "0.4"
        assert int(r["gait_cycles"]) > 0 and float(r["duration_s"]) > 0 and r["failure"] == ""
        assert "duration_wall_s" not in r            # wall time lives in timing.csv
        summary = json.loads((out / "runs" / f"{r['world']}-camera_scale=0.4-goal=30_58-start=30_50_90-seed{r['seed']}"
                              / "summary.json").read_text())
        assert summary["gait_cycles"] == int(r["gait_cycles"]) and summary["seed"] == int(r["seed"])
    lines = table.splitlines()
    assert lines[0] == "every run: start=30:50:90 goal=30:58 camera_scale=0.4"
    assert lines[1].split()[:4] == ["world", "setting", "runs", "success"]
    assert lines[3].split()[:5] == ["world2", "all", "runs", "2", "100%"]
    assert lines[4].split()[:5] == ["open", "all", "runs", "2", "100%"]
    assert "4/4 runs (0 from earlier calls, 4 run now" in table
    assert len(read_csv(out / "timing.csv")) == 4

    before = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/*")}
    csv_before = (out / "results.csv").read_text()
    assert sweep(*WORLDS, "--seeds", "1-2", *SHORT, "--out", str(out)) == 0
    assert "4/4 runs (4 from earlier calls, 0 run now" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in out.glob("runs/*/*")} == before   # nothing re-run
    assert (out / "results.csv").read_text() == csv_before

    # One worker instead of two: the same rows (the lockstep clock owns simulated time), here
    # for one world's two runs to keep the test short.
    assert sweep("--world", "worlds/open.yaml", "--seeds", "1-2", *SHORT, "--out", str(tmp_path / "one"),
                 "--workers", "1") == 0
    assert read_csv(tmp_path / "one" / "results.csv") == [r for r in rows if r["world"] == "open"]

    # Other options under the same names: refused, not mixed into the old results.
    assert sweep(*WORLDS, "--seeds", "1-2", *SHORT, "--gaits", "gaits/reference.json",
                 "--out", str(out)) == 2
    assert "other options (gaits)" in capsys.readouterr().err


def test_failing_runs_are_rows_not_a_crashed_sweep(local_ray, tmp_path, capsys):
    out = tmp_path / "sw"
    # goal 2:2 lies inside the border's c-space, and --speed without the free-running clock:
    # the session refuses to start either (a row of its own each, not retried).
    argv = ["--world", "worlds/open.yaml", "--seeds", "1", "--set", "start=30:50:90",
            "--set", "camera_scale=0.4", "--out", str(out)]
    assert sweep(*argv, "--set", "goal=30:58,2:2") == 0
    assert sweep(*argv, "--set", "goal=30:58", "--set", "speed=8") == 0
    capsys.readouterr()
    rows = read_csv(out / "results.csv")
    assert len(rows) == 1 and rows[0]["reached"] == "false"
    assert rows[0]["failure"].startswith("session refused") and "--speed" in rows[0]["failure"]
    assert sweep(*argv, "--set", "goal=30:58", "--set", "speed=8") == 0
    assert "1/1 runs (1 from earlier calls" in capsys.readouterr().out   # refusals are not retried
    # The grid with the refused goal, looked at again (resumed: nothing re-runs), and its
    # figure comparing the two settings.
    assert sweep(*argv, "--set", "goal=30:58,2:2", figure=True) == 0
    assert (out / "sweep.png").stat().st_size > 10_000
    rows = read_csv(out / "results.csv")
    assert [(r["goal"], r["reached"]) for r in rows] == [("30:58", "true"), ("2:2", "false")]
    assert rows[1]["failure"].startswith("session refused: --goal") and "c-space" in rows[1]["failure"]
    assert "2/2 runs (2 from earlier calls" in capsys.readouterr().out


def test_an_exception_inside_a_run_is_its_row_and_it_is_retried(local_ray, tmp_path):
    # A primitives file without its columns (the command refuses it up front; the grid API
    # does not): the simulator raises inside the Ray task.
    bad = tmp_path / "bad.csv"
    bad.write_text("not,a,primitives,file\n")
    grid = G.Grid.build(["worlds/open.yaml"], [1], [("primitives", [[str(bad)]])],
                        fixed={"camera_scale": 0.4, "start": (30.0, 50.0, 90.0), "goal": (30.0, 58.0)})
    for _ in range(2):
        result = run_sweep(grid, tmp_path / "sw", progress=False)
        assert result.ran == 1 and result.skipped == 0          # the second call tries again
        rows = read_csv(tmp_path / "sw" / "results.csv")
        assert len(rows) == 1 and rows[0]["reached"] == "false"
        assert rows[0]["failure"].startswith("crashed: PrimitivesError"), rows[0]["failure"]


def test_a_lost_worker_is_reported_and_the_others_go_on(local_ray):
    done, lost = [], []
    with RayPool(workers=2) as pool:
        pool.map(lambda code: os._exit(code) if code else "fine", [3, 0, 0],
                 lambda item, r: done.append(r), lambda item, exc: lost.append((item, exc)))
    assert done == ["fine", "fine"]
    assert [item for item, _ in lost] == [3]
    assert isinstance(lost[0][1], ray.exceptions.RayError)


def test_ctrl_c_keeps_the_finished_runs_and_the_next_call_does_the_rest(tmp_path):
    out = tmp_path / "sw"
    argv = [str(Path(sys.executable).parent / "terresoro"), "sweep", "--world", "worlds/open.yaml",
            "--seeds", "1-3", *SHORT, "--out", str(out), "--workers", "1", "--no-figure"]
    # SIGINT as a terminal's Ctrl-C delivers it: to the whole process group (the sweep, its
    # Ray, the runs), with SIGINT not ignored (as a background job would start).
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: (signal.signal(signal.SIGINT, signal.SIG_DFL), os.setpgrp()))
    try:
        while not list(out.glob("runs/*/result.json")) and proc.poll() is None:
            time.sleep(0.1)
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr, stderr
    rows = read_csv(out / "results.csv")
    assert 1 <= len(rows) < 3 and all(r["reached"] == "true" for r in rows)
    assert f"{len(rows)}/3 runs" in stdout
    # The next call skips the finished runs and redoes the one cut off (its folder cleared).
    assert sweep("--world", "worlds/open.yaml", "--seeds", "1-3", *SHORT, "--out", str(out)) == 0
    again = read_csv(out / "results.csv")
    assert [r["seed"] for r in again] == ["1", "2", "3"] and again[:len(rows)] == rows
    assert all(r["reached"] == "true" for r in again)
