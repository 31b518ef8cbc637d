"""`terresoro info`, `send` and `firmware-sim` against the real native firmware."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from terresoro import gaitlib
from terresoro.cli import main
from terresoro.link import RobotLink
from terresoro.link.messages import pb

from conftest import TARGET

LIB = gaitlib.load_library()
CLI = [str(Path(sys.executable).with_name("terresoro"))]   # the installed console script


def write_plan(path, steps, library_hash=LIB.hash):
    """A complete plan file (format terresoro-plan/1) of these steps; poses all at the origin."""
    path.write_text(json.dumps({
        "format": "terresoro-plan/1",
        "gait_library": {"name": LIB.name, "hash": f"0x{library_hash:08x}"},
        "world": {"name": "world1", "file": "worlds/world1.yaml"},
        "start": {"x_cm": 0, "y_cm": 0, "theta_deg": 0}, "goal": {"x_cm": 10, "y_cm": 0},
        "goal_radius_cm": 3.0,
        "steps": [{"gait": g, "cycles": c} for g, c in steps],
        "poses": [{"step": i, "cycle": k, "x_cm": 0, "y_cm": 0, "theta_deg": 0}
                  for i, (_, c) in enumerate(steps) for k in range(1, c + 1)]}))
    return path


def test_info_shows_version_hash_and_gaits(firmware_port, capsys):
    assert main(["info", "--port", firmware_port]) == 0
    out = capsys.readouterr().out
    assert f"0x{LIB.hash:08x} (matches" in out
    for g in LIB.gaits:
        assert f"  {g.name:<8} {' '.join(f'{s:04b}' for s in g.states)}" in out


def test_info_flags_another_library(firmware_port, tmp_path, capsys):
    doc = json.loads(gaitlib.DEFAULT_LIBRARY.read_text())
    doc["gaits"] = doc["gaits"][:2]
    other = tmp_path / "two-gaits.json"
    other.write_text(json.dumps(doc))
    assert main(["info", "--port", firmware_port, "--library", str(other)]) == 1
    assert f"DIFFERS from {other}" in capsys.readouterr().out


def test_send_shows_progress_cycle_by_cycle(firmware_port, tmp_path, capsys):
    plan = write_plan(tmp_path / "plan.json", [("T1", 2), ("R", 1)])
    assert main(["send", "--port", firmware_port, "--plan", str(plan)]) == 0
    lines = capsys.readouterr().out.splitlines()
    progress = [ln.split("(")[0].strip() for ln in lines if ln.startswith("  step")]
    assert progress == ["step 1/2 T1: cycle 1/2", "step 1/2 T1: cycle 2/2", "step 1/2 T1 done",
                        "step 2/2 R: cycle 1/1", "step 2/2 R done"]
    assert lines[-1].startswith("plan ") and " done at t=" in lines[-1]


def test_send_a_plan_longer_than_the_queue(firmware_port, tmp_path, capsys):
    with RobotLink.open(firmware_port) as link:
        cap = link.info.max_steps
    steps = [("T1" if i % 2 else "T2", 1) for i in range(cap + 5)]
    plan = write_plan(tmp_path / "long.json", steps)
    assert main(["send", "--port", firmware_port, "--plan", str(plan)]) == 0
    out = capsys.readouterr().out
    assert f"step {cap + 5}/{cap + 5} {steps[-1][0]} done" in out


def test_send_refuses_a_plan_for_another_library(firmware_port, tmp_path, capsys):
    plan = write_plan(tmp_path / "plan.json", [("T1", 1)], library_hash=0x12345678)
    assert main(["send", "--port", firmware_port, "--plan", str(plan)]) == 2
    err = capsys.readouterr().err
    assert str(plan) in err and "0x12345678" in err and f"0x{LIB.hash:08x}" in err


def test_send_names_the_bad_field(firmware_port, tmp_path, capsys):
    plan = write_plan(tmp_path / "bad.json", [("T1", 1)])
    doc = json.loads(plan.read_text())
    doc["steps"][0]["cycles"] = 0
    plan.write_text(json.dumps(doc))
    assert main(["send", "--port", firmware_port, "--plan", str(plan)]) == 2
    assert "steps[0].cycles" in capsys.readouterr().err


def test_send_ctrl_c_stops_the_robot(firmware_port, tmp_path):
    plan = write_plan(tmp_path / "plan.json", [("R", 200)])
    proc = subprocess.Popen(CLI + ["send", "--port", firmware_port, "--plan", str(plan)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:
            if "cycle 1/200" in line:
                break
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=5) == 130
        assert "robot stopped" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    with RobotLink.open(firmware_port) as link:
        assert link.status().run == pb.RUN_IDLE


@pytest.mark.skipif(TARGET == "avr", reason="starts the native program through `firmware-sim`;"
                    " the uno image's `firmware-sim --avr` is tests/host/test_avr_cli.py")
def test_firmware_sim_serves_a_port_until_terminated(firmware_binary):
    proc = subprocess.Popen(CLI + ["firmware-sim", "--speed", "20"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "TERRESORO_FIRMWARE": str(firmware_binary)})
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/"), proc.stderr.read()
        with RobotLink.open(port) as link:
            assert link.info.clock_speed == 20
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.monotonic() + 2
    while os.path.exists(port) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not os.path.exists(port), "the native firmware outlived firmware-sim"


def test_firmware_sim_says_how_to_build_a_missing_binary(tmp_path, capsys):
    os.environ["TERRESORO_FIRMWARE"] = str(tmp_path / "nothing")
    try:
        assert main(["firmware-sim"]) == 2
    finally:
        del os.environ["TERRESORO_FIRMWARE"]
    assert "make firmware" in capsys.readouterr().err
