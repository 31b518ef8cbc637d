"""plan-and-send argument handling (the hardware path cannot run here) and the robustness case."""
import json

import pytest

from terresoro.cli import main


@pytest.mark.parametrize("argv, message", [
    (["--world", "worlds/world1.yaml"], "give either --sim or --port"),
    (["--world", "worlds/world1.yaml", "--sim", "--port", "/dev/null"], "give either --sim or --port"),
    (["--world", "worlds/world1.yaml", "--port", "/dev/ttyACM0"], "--port needs --camera"),
    (["--world", "worlds/nope.yaml", "--sim"], "nope.yaml"),
    (["--world", "worlds/world1.yaml", "--sim", "--realtime", "--speed", "fast"], "--speed must be an integer"),
    (["--world", "worlds/world1.yaml", "--sim", "--speed", "4"], "give it with --realtime"),
    (["--world", "worlds/world1.yaml", "--sim", "--avr", "--speed", "4"], "give it with --realtime"),
    (["--world", "worlds/world1.yaml", "--sim", "--frame-latency-ms", "-1"], "--frame-latency-ms must be a finite number"),
    (["--world", "worlds/world1.yaml", "--sim", "--plan-latency-ms", "nan"], "--plan-latency-ms must be a finite number"),
    (["--world", "worlds/world1.yaml", "--sim", "--camera-fault", "dark@5"], "--camera-fault"),
    (["--world", "worlds/world1.yaml", "--sim", "--gaits", "gaits/missing.json"], "missing.json"),
    (["--world", "worlds/world1.yaml", "--sim", "--avr", "--firmware-reset", "5"], "cannot be combined with --avr"),
    (["--world", "worlds/world1.yaml", "--port", "/dev/ttyACM0", "--camera", "0", "--avr"], "simulator options"),
    (["--world", "worlds/world1.yaml", "--sim", "--avr", "--elf", "/nonexistent/uno.elf"], "/nonexistent/uno.elf"),
])
def test_bad_arguments_are_named(capsys, argv, message):
    assert main(["plan-and-send", *argv, "--quiet"]) == 2
    assert message in capsys.readouterr().err


def test_hardware_port_that_does_not_exist_fails_clearly(capsys):
    code = main(["plan-and-send", "--world", "worlds/world1.yaml", "--port", "/dev/does-not-exist",
                 "--camera", "0", "--quiet"])
    assert code == 2
    assert "/dev/does-not-exist" in capsys.readouterr().err


def test_reference_library_on_the_simulated_robot_replans_its_way_to_the_goal(tmp_path, capsys):
    # The real robot's gait library on the simulated robot: R turns 9.5 deg a cycle in the
    # library and 2.6 on this robot, so predictions are off; the loop must replan its way there.
    # Lockstep makes the run one outcome for this seed: it reaches, without contact, exit 0.
    out = tmp_path / "ref"
    code = main(["plan-and-send", "--world", "worlds/world1.yaml", "--sim", "--seed", "5",
                 "--gaits", "gaits/reference.json", "--camera-scale", "0.4", "--out", str(out),
                 "--no-report", "--quiet", "--max-sim-s", "150", "--goal", "22", "80"])
    s = json.loads((out / "summary.json").read_text())
    assert s["library"] == "reference"
    assert s["reached"], s["failure"]
    assert s["collisions"] == 0 and code == 0
    assert s["replans"] >= 1
