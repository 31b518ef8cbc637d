"""`terresoro firmware-sim --avr`: the uno image under simavr served on a pty by the CLI."""
import os
import signal
import subprocess
import sys
from pathlib import Path

from terresoro.link import RobotLink

CLI = [str(Path(sys.executable).with_name("terresoro"))]   # the installed console script


def test_firmware_sim_avr_serves_the_uno_image_until_terminated(avr_files, tmp_path):
    trace = tmp_path / "trace.txt"
    proc = subprocess.Popen(CLI + ["firmware-sim", "--avr", "--speed", "max", "--trace", str(trace)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "TERRESORO_AVR_ELF": str(avr_files[1])})
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/"), proc.stderr.read()
        with RobotLink.open(port, timeout=2.0) as link:
            assert (link.info.board, link.info.clock_speed) == ("uno", 1)
            pid = link.send_plan([("T1", 1)])
            end, _ = link.wait_plan_end(pid, timeout=30)
            assert end.kind == "PLAN_DONE"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "AVR emulator (uno image)" in proc.stderr.read()
    states = [line.split()[2] for line in trace.read_text().splitlines() if " S " in line]
    assert states == ["2", "14", "0"]


def test_speed_max_without_avr_is_refused():
    run = subprocess.run(CLI + ["firmware-sim", "--speed", "max"], capture_output=True, text=True, timeout=30)
    assert run.returncode == 2
    assert "--speed max and --elf need --avr" in run.stderr


def test_a_missing_image_is_named(avr_files, tmp_path):
    run = subprocess.run(CLI + ["firmware-sim", "--avr", "--elf", str(tmp_path / "gone.elf")],
                         capture_output=True, text=True, timeout=30)
    assert run.returncode == 2
    assert "gone.elf" in run.stderr and "pio run -e uno" in run.stderr
