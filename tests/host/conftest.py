"""Shared fixtures for the host tests: the real native firmware on a pty.

    def test_something(firmware_port):          # a fresh firmware at --speed 20, its pty path
        link = RobotLink.open(firmware_port)

    def test_other(start_firmware):             # choose the options yourself
        fw = start_firmware(speed=50, watchdog_ms=1000)
        fw.port, fw.trace, fw.read_trace(), fw.kill()

The binary is `.pio/build/native/terresoro-firmware` (or $TERRESORO_FIRMWARE). If it is missing the
fixture FAILS with the command that builds it: these tests never pass without the firmware.

TERRESORO_TARGET=avr runs the same fixtures on the flashed uno image under simavr instead
(terresoro.link.avr.AvrEmulator, docs/avr-emulation.md), paced to real time (its Info.clock_speed
is 1; TERRESORO_AVR_SPEED=max or a number changes that), so `speed` is ignored and tests that
assume the native program's --speed see a different clock.
"""
from __future__ import annotations

import os

import pytest

from terresoro.link.errors import FirmwareNotFound
from terresoro.link.native import NativeFirmware, find_binary

TEST_SPEED = 20   # firmware ms per wall ms: a 450 ms transition takes 22.5 ms
TARGET = os.environ.get("TERRESORO_TARGET", "native")
if TARGET not in ("native", "avr"):
    raise pytest.UsageError(f"TERRESORO_TARGET must be 'native' or 'avr', got {TARGET!r}")
# The emulated board's pace: real time by default, which is what its Info.clock_speed = 1 tells
# the host (watchdog feeding, state streaming); TERRESORO_AVR_SPEED=max runs it unpaced.
AVR_SPEED = os.environ.get("TERRESORO_AVR_SPEED", "1")
AVR_SPEED = AVR_SPEED if AVR_SPEED == "max" else float(AVR_SPEED)


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "realtime: paced by the wall clock, so load can bend it; `make test-realtime`"
                   " runs these, `make test` deselects them (its summary line counts them)")


@pytest.fixture(scope="session")
def firmware_binary():
    try:
        if TARGET == "avr":
            from terresoro.link.avr import find_elf, find_emulator
            find_emulator()
            return find_elf()
        return find_binary()
    except FirmwareNotFound as exc:
        pytest.fail(str(exc), pytrace=False)


@pytest.fixture
def start_firmware(firmware_binary, tmp_path):
    """Factory: start_firmware(speed=20, trace=True, watchdog_ms=None) -> a started
    NativeFirmware with .port and .trace; every one started is stopped after the test."""
    started = []

    def start(speed: float = TEST_SPEED, trace: bool = True, watchdog_ms: int | None = None):
        trace_path = tmp_path / f"trace{len(started)}.txt" if trace else None
        if TARGET == "avr":
            from terresoro.link.avr import AvrEmulator
            fw = AvrEmulator(firmware_binary, speed=AVR_SPEED, trace=trace_path, watchdog_ms=watchdog_ms)
        else:
            fw = NativeFirmware(firmware_binary, speed=speed, trace=trace_path, watchdog_ms=watchdog_ms)
        fw.start()
        started.append(fw)
        return fw

    yield start
    for fw in started:
        fw.stop()


@pytest.fixture
def native_firmware(start_firmware):
    """A fresh native firmware at TEST_SPEED with a trace file."""
    return start_firmware()


@pytest.fixture
def firmware_port(native_firmware):
    """The pty path of a fresh native firmware at TEST_SPEED."""
    return native_firmware.port


@pytest.fixture(scope="session")
def avr_files():
    """(emulator runner, uno firmware.elf) for the emulated-board tests; fails, never skips, with
    the build command when either is missing (`make firmware-avr` builds both)."""
    from terresoro.link.avr import find_elf, find_emulator
    try:
        return find_emulator(), find_elf()
    except FirmwareNotFound as exc:
        pytest.fail(str(exc), pytrace=False)
