"""`terresoro gaits pipeline`: end to end on the simulator (small), and its bad inputs."""
import json
import os
import subprocess
from pathlib import Path

import pytest

from terresoro.cli import main
from terresoro.gaitlib import load_library
from terresoro.primitives import read_primitives

REPO = Path(__file__).resolve().parents[2]
REF = REPO / "gaits" / "reference.json"


def test_pipeline_on_the_simulator_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    # Small: 2 tours (a covariance needs two trials), 4 cycles per gait, cycles of up to 3 states.
    assert main(["gaits", "pipeline", "--sim", "--out", str(out), "--trials", "2", "--cycles", "4",
                 "--max-length", "3", "--seed", "3", "--no-progress"]) == 0
    text = capsys.readouterr().out
    for k, phase in enumerate(("tours", "learn", "synthesize", "characterize", "firmware", "report"), start=1):
        assert f"[{k}/6] {phase}:" in text
    assert len(read_primitives(out / "primitives.csv")) == 480
    lib = load_library(out / "library.json")
    assert lib.names() == ["R", "T1", "T2", "T3", "T4"]
    assert all(g.covariance is not None and len(g.states) <= 3 for g in lib.gaits)
    assert lib.hash == load_library(out / "predicted.json").hash
    assert f"hash 0x{lib.hash:08x}" in text and "scripts/pio run -e uno -t upload" in text
    # the firmware's own generator and build accepted it: the native program carries its hash
    table = (out / "gait_table" / "gait_table.h").read_text()
    assert f"{lib.hash:08x}" in table.lower()
    native = out / "firmware-native" / "native" / "terresoro-firmware"
    assert native.is_file()
    assert (out / "report.png").stat().st_size > 10000
    assert "| T1 |" in (out / "synthesis.md").read_text()

    # plan-and-send plans with it on a firmware that carries it (the handshake checks the hash)
    env = dict(os.environ, TERRESORO_FIRMWARE=str(native))
    proc = subprocess.run([str(REPO / ".venv" / "bin" / "terresoro"), "plan-and-send", "--sim", "--world",
                           str(REPO / "worlds" / "open.yaml"), "--gaits", str(out / "library.json"),
                           "--goal", "60", "50", "--seed", "1", "--max-sim-s", "40", "--camera-scale", "0.4",
                           "--out", str(tmp_path / "loop"), "--no-report", "--quiet"],
                          cwd=REPO, env=env, capture_output=True, text=True)
    assert proc.returncode in (0, 1), proc.stderr
    summary = json.loads((tmp_path / "loop" / "summary.json").read_text())
    assert summary["gait_cycles"] > 0, summary


@pytest.mark.parametrize("argv, message", [
    (["--sim", "--out", "{tmp}/o", "--trials", "0"], "--trials must be >= 1"),
    (["--sim", "--out", "{tmp}/o", "--cycles", "1"], "--cycles must be >= 2"),
    (["--port", "/dev/null", "--out", "{tmp}/o"], "--port needs --camera"),
    (["--port", "/dev/null", "--camera", "0", "--out", "{tmp}/o"], "--port needs --calibration"),
    (["--port", "/dev/null", "--camera", "0", "--calibration", "{tmp}/none.yaml", "--out", "{tmp}/o"],
     "--calibration {tmp}/none.yaml: file not found"),
    (["--sim", "--camera", "0", "--out", "{tmp}/o"], "--camera and --calibration go with --port"),
    (["--sim", "--truth", "{tmp}/none.csv", "--out", "{tmp}/o"], "--truth {tmp}/none.csv: primitives file not found"),
    (["--sim", "--reference", "{tmp}/none.json", "--out", "{tmp}/o"], "--reference {tmp}/none.json"),
    (["--sim", "--out", "{tmp}/full"], "already exists and is not an empty folder"),
    (["--sim", "--out", "{tmp}/full/keep.txt"], "already exists"),
])
def test_bad_pipeline_inputs_are_one_clear_line_and_nothing_is_written(tmp_path, capsys, argv, message):
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    argv = ["gaits", "pipeline"] + [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("terresoro gaits pipeline: ") and message.replace("{tmp}", str(tmp_path)) in err
    assert err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (full / "keep.txt").read_text() == "mine\n"


def test_a_failing_phase_names_itself_and_keeps_what_was_measured(tmp_path, capsys):
    # No cycle meets a zero drift bound with 2-state cycles: synthesis (phase 3) fails after the
    # tours and the learning were written.
    out = tmp_path / "run"
    assert main(["gaits", "pipeline", "--sim", "--out", str(out), "--trials", "2", "--cycles", "3",
                 "--max-length", "2", "--max-drift", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "pipeline phase 3 'synthesize' failed" in err and "infeasible" in err
    assert str(out / "primitives.csv") in err and str(out / "model.json") in err
    assert len(read_primitives(out / "primitives.csv")) == 480
    assert not (out / "library.json").exists()
