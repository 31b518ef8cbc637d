"""Bad input to the CLI, as a new user gives it (issue 15): every case runs the installed
`terresoro` in a subprocess and must end with

- the exit code of its class (2 bad input, 1 ran and did not succeed, 130 interrupted),
- one line on stderr, `terresoro <command>: ...`, naming the option, file or field,
- no traceback,
- every input file byte-identical afterwards (hashed before and after; the repository's shipped
  data too), and no output file where the case says none may be written.

The classes of bad input are listed in docs/robustness.md ("The CLI's bad-input classes").
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from terresoro import gaitlib
from terresoro.link import RobotLink
from terresoro.link.messages import pb

REPO = Path(__file__).resolve().parents[2]
CLI = [str(Path(sys.executable).with_name("terresoro"))]     # the installed console script
SHIPPED = [REPO / d for d in ("gaits", "worlds", "data", "robots")]
LIB = gaitlib.load_library()


def _hashes(roots) -> dict:
    out = {}
    for root in roots:
        for p in sorted(Path(root).rglob("*")):
            if p.is_file():
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def run_cli(args, cwd=REPO, timeout=300, **kw):
    return subprocess.run(CLI + [str(a) for a in args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, **kw)


def assert_one_line(proc, code: int, *needles: str):
    err = proc.stderr
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert proc.returncode == code, (proc.returncode, err, proc.stdout[-2000:])
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    assert lines[0].startswith("terresoro "), err
    for n in needles:
        assert n in lines[0], (n, lines[0])


# ---- the inputs every case may use: copies in tmp/in, hashed before and after ----------------
def _png_header(path: Path, w: int, h: int) -> None:
    """A PNG whose header claims w x h pixels (the size guard reads the header, not the pixels)."""
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    chunk = struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk)


def _world_variant(src: Path, dst: Path, **changes) -> Path:
    import yaml
    doc = yaml.safe_load(src.read_text())
    planner = changes.pop("planner", None)
    doc.update(changes)
    if planner:
        doc.setdefault("planner", {}).update(planner)
    dst.write_text(yaml.safe_dump(doc, sort_keys=False))
    return dst


def _library_variant(src: Path, dst: Path, gait: str, **fields) -> Path:
    doc = json.loads(src.read_text())
    for g in doc["gaits"]:
        if g["name"] == gait:
            g.update(fields)
    dst.write_text(json.dumps(doc))
    return dst


def _plan_doc(steps, library_hash=LIB.hash, **changes) -> dict:
    doc = {"format": "terresoro-plan/1",
           "gait_library": {"name": LIB.name, "hash": f"0x{library_hash:08x}"},
           "world": {"name": "world1", "file": None},
           "start": {"x_cm": 0, "y_cm": 0, "theta_deg": 0}, "goal": {"x_cm": 10, "y_cm": 0},
           "goal_radius_cm": 3.0,
           "steps": [{"gait": g, "cycles": c} for g, c in steps],
           "poses": [{"step": i, "cycle": k, "x_cm": 0, "y_cm": 0, "theta_deg": 0}
                     for i, (_, c) in enumerate(steps) for k in range(1, c + 1)]}
    doc.update(changes)
    return doc


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("in")
    for f in ("worlds/world1.yaml", "worlds/world1.png", "gaits/reference.json", "gaits/sim.json",
              "data/primitives/terresoro-ns.csv", "robots/terresoro.yaml"):
        shutil.copy(REPO / f, d / Path(f).name)
    _world_variant(d / "world1.yaml", d / "huge-resolution.yaml", resolution=1000000)
    _world_variant(d / "world1.yaml", d / "tiny-cells.yaml", planner={"cell_cm": 0.001})
    _world_variant(d / "world1.yaml", d / "start-in-wall.yaml", start={"x_cm": 45.0, "y_cm": 62.0, "theta_deg": 90.0})
    _png_header(d / "giant.png", 20000, 20000)
    _world_variant(d / "world1.yaml", d / "giant.yaml", image="giant.png")
    _library_variant(d / "reference.json", d / "negative-period.json", "T1", period_s=-1)
    _library_variant(d / "reference.json", d / "negative-variance.json", "T1",
                     covariance=[[-0.5, 0, 0], [0, 0.1, 0], [0, 0, 1.0]])
    (d / "plan-v9.json").write_text(json.dumps(_plan_doc([("T1", 2)], format="terresoro-plan/9")))
    no_poses = _plan_doc([("T1", 2)])
    del no_poses["poses"]
    (d / "plan-no-poses.json").write_text(json.dumps(no_poses))
    huge = _plan_doc([("T1", 1)])
    huge["steps"][0]["cycles"] = 10 ** 12
    (d / "plan-huge-cycles.json").write_text(json.dumps(huge))
    steps = [("T1", 1)] * 34 + [("X9", 1)] + [("R", 1)] * 5        # unknown gait at step 35
    (d / "plan-unknown-gait.json").write_text(json.dumps(_plan_doc(steps)))
    (d / "plan-long.json").write_text(json.dumps(_plan_doc([("R", 200)])))
    frames = d / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "f0000.png"), np.full((48, 64, 3), 90, np.uint8))
    (d / "cal-1080p.yaml").write_text(
        "camera:\n  matrix: [[1000, 0, 960], [0, 1000, 540], [0, 0, 1]]\n  dist: [0, 0, 0, 0, 0]\n"
        "  image_size: [1920, 1080]\nplane:\n  px_per_cm: 9.4\n")
    (d / "boards").mkdir()
    cv2.imwrite(str(d / "boards" / "b0.png"), np.full((48, 64, 3), 200, np.uint8))
    run_dir = d / "earlier-run"
    run_dir.mkdir()
    (run_dir / "summary.json").write_text('{"reached": true}\n')
    (run_dir / "log.jsonl").write_text('{"type": "frame"}\n')
    (d / "a-file").write_text("not a folder\n")
    return d


@pytest.fixture
def unchanged(inputs):
    """Asserts, after the test, that no input and no shipped file changed."""
    before = _hashes([inputs, *SHIPPED])
    yield
    assert _hashes([inputs, *SHIPPED]) == before


# (case id, argv with {in} and {tmp}, exit code, words the one line must hold, files that must not exist)
W = "{in}/world1.yaml"
SIM = ["plan-and-send", "--sim", "--world", W, "--quiet", "--out", "{tmp}/run"]
CASES = [
    # -- tracebacks on main --
    ("plan-start-inf", ["plan", "--world", W, "--start", "20,62,inf", "--out", "{tmp}/p.json"], 2,
     ["--start", "finite"], ["p.json"]),
    ("plan-out-missing-folder", ["plan", "--world", W, "--out", "{tmp}/no/p.json"], 2, ["--out", "does not exist"], []),
    ("plan-out-is-folder", ["plan", "--world", W, "--out", "{tmp}"], 2, ["--out", "is a folder"], []),
    ("plan-out-dev-full", ["plan", "--world", W, "--out", "/dev/full"], 2, ["/dev/full", "No space"], []),
    ("plan-plot-unknown-format", ["plan", "--world", W, "--out", "{tmp}/p.json", "--plot", "{tmp}/p.xyz"], 2,
     ["--plot", "xyz"], ["p.json", "p.xyz"]),
    ("pas-seed-negative", SIM + ["--seed", "-1"], 2, ["--seed", ">= 0"], ["run"]),
    ("pas-camera-scale-zero", SIM + ["--camera-scale", "0"], 2, ["--camera-scale"], ["run"]),
    ("pas-goal-nan", SIM + ["--goal", "nan", "40"], 2, ["--goal", "finite"], ["run"]),
    ("pas-primitives-missing", SIM + ["--primitives", "{tmp}/nope.csv"], 2, ["nope.csv", "not found"], ["run"]),
    ("pas-out-is-file", ["plan-and-send", "--sim", "--world", W, "--quiet", "--out", "{in}/a-file"], 2,
     ["--out", "is a file"], []),
    ("send-plan-is-folder", ["send", "--port", "/dev/null", "--plan", "{in}"], 2, ["is a folder"], []),
    ("euler-seed-negative", ["gaits", "euler", "--seed", "-1"], 2, ["--seed"], []),
    ("synthesize-compare-missing", ["gaits", "synthesize", "--primitives", "{in}/terresoro-ns.csv",
                                    "--out", "{tmp}/lib.json", "--compare", "{tmp}/nope.json"], 2,
     ["nope.json", "not found"], ["lib.json"]),
    ("synthesize-out-missing-folder", ["gaits", "synthesize", "--primitives", "{in}/terresoro-ns.csv",
                                       "--out", "{tmp}/no/lib.json"], 2, ["--out", "does not exist"], []),
    ("characterize-truth-missing", ["gaits", "characterize", "--library", "{in}/reference.json", "--sim",
                                    "--truth", "{tmp}/nope.csv", "--out", "{tmp}/c.json", "--cycles", "2",
                                    "--no-progress"], 2, ["nope.csv"], ["c.json"]),
    ("calibrate-board-1x1", ["calibrate", "camera", "--images", "{in}/boards", "--board", "1x1",
                             "--square-mm", "25", "--out", "{tmp}/c.yaml"], 2, ["--board", "2x2"], ["c.yaml"]),
    ("calibrate-plane-out-missing-folder", ["calibrate", "plane", "--image-points", "0,0", "10,0", "10,10", "0,10",
                                            "--world-points", "0,0", "1,0", "1,1", "0,1", "--out", "{tmp}/no/c.yaml"],
     2, ["--out", "does not exist"], []),
    ("sim-characterize-cycles-zero", ["sim-characterize", "--cycles", "0", "--out", "{tmp}/s.json"], 2,
     ["--cycles"], ["s.json"]),
    ("sim-characterize-speed-zero", ["sim-characterize", "--speed", "0", "--out", "{tmp}/s.json"], 2,
     ["--speed"], ["s.json"]),
    ("world-resolution-huge", ["plan", "--world", "{in}/huge-resolution.yaml", "--out", "{tmp}/p.json"], 2,
     ["resolution", "cells"], ["p.json"]),
    # -- crashes and hangs on main --
    ("localize-camera-negative", ["localize", "--camera", "-1", "--px-per-cm", "5", "--out", "{tmp}/p.csv"], 2,
     ["-1", "no such camera"], ["p.csv"]),
    ("pas-fps-negative", SIM + ["--fps", "-1"], 2, ["--fps"], ["run"]),
    ("world-cell-tiny", ["plan", "--world", "{in}/tiny-cells.yaml", "--out", "{tmp}/p.json"], 2,
     ["cell_cm", "cells"], ["p.json"]),
    ("pas-camera-scale-huge", SIM + ["--camera-scale", "10"], 2, ["--camera-scale"], ["run"]),
    ("world-image-giant", ["plan", "--world", "{in}/giant.yaml", "--out", "{tmp}/p.json"], 2,
     ["giant.png", "20000 x 20000"], ["p.json"]),
    # -- data lost on main --
    ("plan-out-is-world", ["plan", "--world", W, "--out", W], 2, ["--out", "(--world"], []),
    ("plan-out-is-world-image", ["plan", "--world", W, "--out", "{in}/world1.png"], 2,
     ["--out", "(the world's image"], []),
    ("plan-out-is-plot", ["plan", "--world", W, "--out", "{tmp}/p.png", "--plot", "{tmp}/p.png"], 2,
     ["same file"], ["p.png"]),
    ("learn-out-is-input", ["gaits", "learn", "{in}/terresoro-ns.csv", "--out", "{in}/terresoro-ns.csv"], 2,
     ["--out", "input"], []),
    ("synthesize-out-is-input", ["gaits", "synthesize", "--primitives", "{in}/terresoro-ns.csv",
                                 "--out", "{in}/terresoro-ns.csv"], 2, ["--out", "input"], []),
    ("euler-out-primitives-is-input", ["gaits", "euler", "--model", "{in}/terresoro-ns.csv",
                                       "--out-primitives", "{in}/terresoro-ns.csv"], 2, ["--out-primitives", "input"], []),
    ("localize-out-is-frame", ["localize", "--frames", "{in}/frames", "--px-per-cm", "5",
                               "--out", "{in}/frames/f0000.png"], 2, ["--out", "(--frames"], []),
    ("pas-learn-out-is-world", SIM + ["--learn-out", W], 2, ["--learn-out", "(--world"], ["run"]),
    ("pas-learn-out-is-run-log", SIM + ["--learn-out", "{tmp}/run/log.jsonl"], 2,
     ["--learn-out", "same file"], ["run"]),
    ("report-out-is-world-image", ["report", "{in}/earlier-run", "--world", W, "--out", "{in}/world1.png"], 2,
     ["--out", "(the world's image"], []),
    ("report-out-is-run-log", ["report", "{in}/earlier-run", "--world", W,
                               "--out", "{in}/earlier-run/log.jsonl"], 2, ["--out", "(the run folder"], []),
    ("report-out-is-folder", ["report", "{in}/earlier-run", "--world", W, "--out", "{tmp}"], 2,
     ["--out", "is a folder"], []),
    ("report-out-not-a-figure", ["report", "{in}/earlier-run", "--world", W, "--out", "{tmp}/r.txt"], 2,
     ["--out", "not a figure format"], ["r.txt"]),
    ("twin-trace-is-world", ["twin", "--world", W, "--trace", W], 2, ["--trace", "(--world"], []),
    ("twin-trace-is-world-image", ["twin", "--world", W, "--trace", "{in}/world1.png"], 2,
     ["--trace", "(the world's image"], []),
    ("firmware-sim-trace-is-binary", ["firmware-sim", "--binary", "{in}/a-file", "--trace", "{in}/a-file"], 2,
     ["--trace", "(--binary"], []),
    ("pas-out-holds-a-run", ["plan-and-send", "--sim", "--world", W, "--quiet", "--out", "{in}/earlier-run"], 2,
     ["already holds a run", "--force"], []),
    ("sim-characterize-out-is-shipped", ["sim-characterize", "--out", str(REPO / "gaits" / "sim.json")], 2,
     ["shipped"], []),
    # -- wrong success on main --
    ("library-negative-period", ["plan", "--world", W, "--gaits", "{in}/negative-period.json",
                                 "--out", "{tmp}/p.json"], 2, ["period_s", "positive"], ["p.json"]),
    ("library-negative-variance", ["plan", "--world", W, "--gaits", "{in}/negative-variance.json",
                                   "--out", "{tmp}/p.json"], 2, ["covariance", "positive semi-definite"], ["p.json"]),
    ("send-plan-format-9", ["send", "--port", "/dev/null", "--plan", "{in}/plan-v9.json"], 2,
     ["format", "terresoro-plan/9"], []),
    ("send-plan-missing-poses", ["send", "--port", "/dev/null", "--plan", "{in}/plan-no-poses.json"], 2,
     ["'poses'"], []),
    ("calibration-image-size-mismatch", ["localize", "--frames", "{in}/frames", "--calibration", "{in}/cal-1080p.yaml",
                                         "--out", "{tmp}/p.csv"], 2, ["1920x1080", "64x48"], ["p.csv"]),
    ("calibrate-square-negative", ["calibrate", "camera", "--images", "{in}/boards", "--board", "9x6",
                                   "--square-mm", "-25", "--out", "{tmp}/c.yaml"], 2, ["--square-mm"], ["c.yaml"]),
    # -- found on the way --
    ("plan-set-cell-tiny", ["plan", "--world", W, "--set", "cell_cm=0.001", "--out", "{tmp}/p.json"], 2,
     ["cell_cm", "cells"], ["p.json"]),
    ("plan-goal-off-map", ["plan", "--world", W, "--goal", "-5,62", "--out", "{tmp}/p.json"], 1,
     ["goal", "off the map"], ["p.json"]),
    # a point far off the map: a numpy cast warning as a second line, and 300 digits
    ("plan-goal-huge", ["plan", "--world", W, "--goal", "1e308,5", "--out", "{tmp}/p.json"], 1,
     ["goal (1e+308, 5) cm is off the map"], ["p.json"]),
    ("plan-start-huge", ["plan", "--world", W, "--start", "1e300,5,0", "--out", "{tmp}/p.json"], 1,
     ["start (1e+300, 5) cm is off the map"], ["p.json"]),
    ("twin-camera-size-huge", ["twin", "--world", W, "--camera-size", "99999x99999"], 2,
     ["--camera-size", "over the limit"], []),
    ("pas-goal-three-numbers", SIM + ["--goal", "1", "2", "3"], 2, ["--goal"], ["run"]),
    # the option's own range, not the world file's field (it named worlds/world1.yaml)
    ("pas-epsilon-half", SIM + ["--epsilon", "0.5"], 2, ["--epsilon", "(0, 0.5)"], ["run"]),
    # a goal no plan can have, refused before the robot is started (it ended the run at its
    # first plan, exit 1, a run folder written)
    ("pas-goal-off-map", SIM + ["--goal", "300,62"], 2, ["--goal", "off the map"], ["run"]),
    ("pas-goal-in-obstacle", SIM + ["--goal", "45,62"], 2, ["--goal", "c-space obstacle"], ["run"]),
    ("pas-sim-start-in-wall", ["plan-and-send", "--sim", "--world", "{in}/start-in-wall.yaml", "--quiet",
                               "--out", "{tmp}/run"], 2, ["start-in-wall.yaml", "(45.0, 62.0)", "overlap"], ["run"]),
    ("pas-classic-goal-in-obstacle", SIM + ["--loop", "classic", "--goal", "45,62"], 2,
     ["--goal", "c-space obstacle"], ["run"]),
    # graded down from it in 0.5 cm steps: 1e300 - 0.5 is 1e300, and the run never started
    ("pas-classic-margin-huge", SIM + ["--loop", "classic", "--margin-cm", "1e300"], 2,
     ["--margin-cm", "half the world's extent"], ["run"]),
    ("pas-steer-unknown", SIM + ["--steer", "sometimes"], 2, ["--steer", "sometimes"], ["run"]),
    ("pas-classic-steer", SIM + ["--loop", "classic", "--steer", "always"], 2,
     ["--steer", "uncertainty loop"], ["run"]),
    ("pas-steer-by-unknown", SIM + ["--steer-by", "luck"], 2, ["--steer-by", "luck"], ["run"]),
    ("pas-classic-steer-by", SIM + ["--loop", "classic", "--steer-by", "field"], 2,
     ["--steer-by", "uncertainty loop"], ["run"]),
    ("send-plan-huge-cycles", ["send", "--port", "/dev/null", "--plan", "{in}/plan-huge-cycles.json"], 2,
     ["steps[0].cycles"], []),
    ("colors-point-three-numbers", ["calibrate", "colors", "--frame", "{in}/frames/f0000.png",
                                    "--points", "1,2,3"], 2, ["--points", "U,V"], []),
    ("localize-px-per-cm-zero", ["localize", "--frames", "{in}/frames", "--px-per-cm", "0", "--out", "{tmp}/p.csv"], 2,
     ["--px-per-cm"], ["p.csv"]),
    ("localize-px-per-cm-huge", ["localize", "--frames", "{in}/frames", "--px-per-cm", "1e300", "--out", "{tmp}/p.csv"],
     2, ["--px-per-cm", "(0, 1000]"], ["p.csv"]),
    ("colors-radius-over-frame", ["calibrate", "colors", "--frame", "{in}/frames/f0000.png", "--points", "5,5",
                                  "--radius-px", "100000"], 2, ["--radius-px", "larger than the frame"], []),
    ("euler-start-16", ["gaits", "euler", "--start", "16"], 2, ["--start", "15"], []),
    ("synthesize-direction-huge", ["gaits", "synthesize", "--primitives", "{in}/terresoro-ns.csv",
                                   "--out", "{tmp}/lib.json", "--direction", "1e300"], 2,
     ["--direction", "[-360, 360]"], ["lib.json"]),
    ("pipeline-direction-nan", ["gaits", "pipeline", "--sim", "--out", "{tmp}/pl", "--direction", "nan"], 2,
     ["--direction", "finite"], ["pl"]),
    ("synthesize-min-above-max", ["gaits", "synthesize", "--primitives", "{in}/terresoro-ns.csv",
                                  "--out", "{tmp}/lib.json", "--min-length", "8", "--max-length", "4"], 2,
     ["--min-length"], ["lib.json"]),
    ("characterize-out-is-library", ["gaits", "characterize", "--library", "{in}/reference.json",
                                     "--model", "{in}/terresoro-ns.csv", "--out", "{in}/reference.json"], 2,
     ["--out", "(--library"], []),
    ("calibrate-plane-out-is-camera-calibration", ["calibrate", "plane", "--image-points", "0,0", "10,0", "10,10",
                                                   "0,10", "--world-points", "0,0", "1,0", "1,1", "0,1",
                                                   "--camera-calibration", "{in}/cal-1080p.yaml",
                                                   "--out", "{in}/cal-1080p.yaml"], 2, ["--out", "input"], []),
    ("unknown-option", ["plan", "--world", W, "--out", "{tmp}/p.json", "--bogus"], 2, ["--bogus"], ["p.json"]),
]


@pytest.mark.parametrize("case, argv, code, words, absent", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_and_loses_nothing(inputs, unchanged, tmp_path, case, argv, code, words, absent):
    argv = [a.replace("{in}", str(inputs)).replace("{tmp}", str(tmp_path)) for a in argv]
    proc = run_cli(argv)
    assert_one_line(proc, code, *words)
    for name in absent:
        assert not (tmp_path / name).exists(), f"{name} was written"


# ---- the robot is left stopped ---------------------------------------------------------------
def test_send_checks_the_whole_plan_before_the_first_byte(inputs, unchanged, firmware_port):
    proc = run_cli(["send", "--port", firmware_port, "--plan", inputs / "plan-unknown-gait.json"])
    assert_one_line(proc, 2, "step 35 of 40", "'X9'", "nothing was sent")
    with RobotLink.open(firmware_port) as link:
        status = link.status()
        assert status.run == pb.RUN_IDLE and status.plan_id == 0, status


def test_a_second_ctrl_c_cannot_skip_the_stop(inputs, firmware_port):
    proc = subprocess.Popen(CLI + ["send", "--port", firmware_port, "--plan", str(inputs / "plan-long.json")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:
            if "cycle 1/200" in line:
                break
        for _ in range(5):                 # an impatient user: Ctrl-C, Ctrl-C, Ctrl-C...
            proc.send_signal(signal.SIGINT)
            time.sleep(0.002)
        assert proc.wait(timeout=10) == 130
        err = proc.stderr.read()
        assert "robot stopped" in err and "Traceback" not in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
    with RobotLink.open(firmware_port) as link:
        assert link.status().run == pb.RUN_IDLE


def test_sim_characterize_runs_from_any_folder(tmp_path):
    # Its default library is the shipped gaits/reference.json, not one under the working
    # folder (from another folder it ended "gaits/reference.json: gait library file not found").
    proc = run_cli(["sim-characterize", "--cycles", "2", "--out", tmp_path / "s.json"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert gaitlib.load_library(tmp_path / "s.json").hash == gaitlib.load_library().hash


# ---- runs keep their record --------------------------------------------------------------------
def _short_task(world):
    return ["plan-and-send", "--sim", "--world", world, "--camera-scale", "0.4", "--seed", "3",
            "--goal", "22,78", "--quiet", "--no-report"]


def test_a_run_without_out_gets_its_own_folder_and_force_replaces_a_run(inputs, unchanged, tmp_path):
    proc = run_cli(_short_task(inputs / "world1.yaml"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    runs = sorted((tmp_path / "out").iterdir())
    assert len(runs) == 1 and runs[0].name.startswith("run-")
    assert f"output: {Path('out') / runs[0].name}/" in proc.stdout
    summary = json.loads((runs[0] / "summary.json").read_text())
    assert summary["reached"] and summary["interrupted"] is False
    # one path length for the truth, one for the measurement (both at the gait-cycle ends)
    assert {"path_length_true_cm", "path_length_measured_cm"} <= set(summary)
    assert not {"path_length_actual_cm", "path_length_true_frames_cm"} & set(summary)
    assert abs(summary["path_length_true_cm"] - summary["path_length_measured_cm"]) < 3.0
    # the same folder again: refused without --force, replaced with it
    again = run_cli(_short_task(inputs / "world1.yaml") + ["--out", runs[0]], cwd=tmp_path)
    assert_one_line(again, 2, "already holds a run")
    (runs[0] / "report.png").write_bytes(b"an earlier run's report")
    forced = run_cli(_short_task(inputs / "world1.yaml") + ["--out", runs[0], "--force"], cwd=tmp_path)
    assert forced.returncode == 0, forced.stderr
    assert not (runs[0] / "report.png").exists()      # --no-report: the earlier run's is gone, not mixed in


def test_ctrl_c_stops_the_run_and_still_writes_summary_and_report(inputs, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(CLI + ["plan-and-send", "--sim", "--world", str(inputs / "world1.yaml"),
                                   "--camera-scale", "0.4", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        seen = ""
        while not re.search(r"cycle +[1-9]", seen):  # the progress line (redrawn with \r): walking
            chunk = os.read(proc.stderr.fileno(), 4096).decode()
            assert chunk, seen
            seen += chunk
        for _ in range(3):
            proc.send_signal(signal.SIGINT)
            time.sleep(0.01)
        assert proc.wait(timeout=60) == 130
        rest = proc.stderr.read()
        assert "Traceback" not in rest, rest
    finally:
        if proc.poll() is None:
            proc.kill()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and not summary["reached"]
    assert "interrupted" in summary["failure"]
    assert (out / "report.png").stat().st_size > 0
    log = [json.loads(ln) for ln in (out / "log.jsonl").read_text().splitlines()]
    assert log[-1]["type"] == "failure"


# ---- help and version ------------------------------------------------------------------------
def test_help_shows_defaults_and_there_is_a_version():
    proc = run_cli(["plan-and-send", "--help"])
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    assert "at 30 Hz whatever it is) (default: 30.0)" in text      # --fps
    assert "(robot motion, camera) (default: 0)" in text           # --seed
    version = run_cli(["--version"])
    assert version.returncode == 0 and version.stdout.startswith("terresoro ")


def test_debug_shows_the_traceback(inputs, tmp_path):
    proc = run_cli(["--debug", "plan", "--world", str(inputs / "world1.yaml"), "--out", str(tmp_path / "no" / "p.json")])
    assert proc.returncode != 0 and "Traceback" in proc.stderr
