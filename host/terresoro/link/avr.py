"""AvrEmulator: the flashed firmware image (the `uno` ELF) run under simavr on a pty.

`build/avr-emulator/avr-emulator` (tools/avr-emulator, built by `make firmware-avr` or
`make -C tools/avr-emulator`) loads `.pio/build/uno/firmware.elf` into an emulated ATmega328P at
16 MHz, bridges its UART0 to a pseudo-terminal and prints `PTY /dev/pts/N`, exactly as the native
program does. So this class has NativeFirmware's shape (start, `port`, `trace`, `read_trace`,
stop, kill) and RobotLink talks to the emulated board through pyserial as to a real one.

Differences from the native program, all consequences of emulating the real chip:
- the clock is the AVR's cycle counter, paced to `speed` x wall time if the emulation keeps up
  (speed=None: real time, what the firmware's Info.clock_speed = 1 tells the host);
  speed="max" never waits (about 2 x real time on this project's machines, load-dependent);
- trace times are decimals (ms from the cycle counter, 0.1 us resolution), and the `S` lines are
  derived from the pins (a line whenever the set of curled limbs changes);
- the image boots with the boards' watchdog (3000 ms, as a flashed board does); a `watchdog_ms`
  given here is sent as a Configure command after start, and an emulation paced faster than real
  time (or in lockstep) turns it off unless one is given (the host feeds it on wall time).

lockstep=True: the runner's clock is the host's (`--lockstep-fd`, LOCKSTEP.md): the AVR stands
still until `advance(t_ms)` runs its cycle counter to t_ms (docs/avr-emulation.md "Lockstep").
start() runs it through its boot (LOCKSTEP_BOOT_MS), so on return it takes serial commands.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from terresoro.link.errors import FirmwareNotFound, LinkError
from terresoro.link.native import REPO, NativeFirmware, find_build_output

DEFAULT_ELF = REPO / ".pio" / "build" / "uno" / "firmware.elf"
DEFAULT_EMULATOR = REPO / "build" / "avr-emulator" / "avr-emulator"
ELF_ENV_VAR = "TERRESORO_AVR_ELF"
EMULATOR_ENV_VAR = "TERRESORO_AVR_EMULATOR"
ELF_HINT = "scripts/pio run -e uno   (or make firmware-avr, from the repo root)"
EMULATOR_HINT = "make -C tools/avr-emulator   (or make firmware-avr; needs Debian's libsimavr-dev)"
AVR_HZ = 16_000_000
# [ms of AVR time] lockstep start() runs the image this far: reset to Serial.begin() and the BOOT
# event's first byte take 1.3 ms (measured, uart log); before that the UART drops what it gets.
LOCKSTEP_BOOT_MS = 5
# The seq numbers of start()'s own Configure link: fixed (lockstep: the same bytes every run, so
# the same AVR time) and far from a host link's first seq (1), which the firmware would take
# for a resend of start()'s last command if they were equal.
SETUP_FIRST_SEQ = 1_000_000
# [ms of AVR time] lockstep: how long the UART transmitter must stay idle after a frame that came
# while the clock stood before the AVR stands still again. LOCKSTEP.md says 2 ms (the runner's
# default), but the firmware computes for 12.4 ms on a 32-step Plan (the queue's depth; nanopb's
# decoder, bench/avr_timing.py) before its Ack's first byte, and a Stop that meets a state's
# events waits up to 9.5 ms: with 2 ms the board would stand still before answering, and
# RobotLink would wait on the wall for an Ack only an ADVANCE can bring.
LOCKSTEP_IDLE_MS = 20


def find_elf(path: str | Path | None = None) -> Path:
    """The AVR image: `path`, else $TERRESORO_AVR_ELF, else PlatformIO's uno build."""
    return find_build_output(path, ELF_ENV_VAR, DEFAULT_ELF, "AVR firmware image", ELF_HINT,
                             executable=False)


def find_emulator(path: str | Path | None = None) -> Path:
    """The simavr runner: `path`, else $TERRESORO_AVR_EMULATOR, else build/avr-emulator/."""
    return find_build_output(path, EMULATOR_ENV_VAR, DEFAULT_EMULATOR, "AVR emulator",
                             EMULATOR_HINT)


def ram_layout(elf: str | Path) -> dict:
    """Where the image's RAM goes, from its symbols (binutils-avr's avr-nm): `static` bytes of
    .data + .bss from the start of RAM, `painted` bytes from _end to the top of RAM, which the
    firmware fills with 0xC5 at reset and Status.stack_free counts back (stack used =
    painted - stack_free)."""
    nm = shutil.which("avr-nm")
    if nm is None:
        raise FirmwareNotFound("avr-nm (Debian's binutils-avr) is needed to read the RAM layout")
    out = subprocess.run([nm, str(elf)], capture_output=True, text=True, check=True).stdout
    sym = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3:
            sym[parts[2]] = int(parts[0], 16) & 0xFFFF   # data addresses carry 0x800000
    missing = [s for s in ("__data_start", "_end", "__stack") if s not in sym]
    if missing:
        raise LinkError(f"{elf}: symbols {', '.join(missing)} not found: not an avr-gcc image?")
    return {"static": sym["_end"] - sym["__data_start"], "painted": sym["__stack"] - sym["_end"] + 1,
            "ram_start": sym["__data_start"], "ram_end": sym["__stack"]}


class AvrEmulator(NativeFirmware):
    """Start the uno image under simavr; `port` is the pty to open.

        with AvrEmulator(speed="max", trace="/tmp/trace.txt") as fw:
            link = RobotLink.open(fw.port)

        with AvrEmulator(lockstep=True, trace="/tmp/trace.txt") as fw:   # the host's clock
            link = RobotLink.open(fw.port, first_seq=1)
            plan_id = link.send_plan([("T1", 2)])    # Ack comes while the clock stands
            t_ms, tx = fw.advance(fw.now()[0] + 2000)
            link.wait_rx_bytes(...)                  # see terresoro.sim.clock.LockstepTime
    """

    def __init__(self, elf: str | Path | None = None, *, speed: float | str | None = None,
                 trace: str | Path | None = None, watchdog_ms: int | None = None,
                 uart_log: str | Path | None = None, emulator: str | Path | None = None,
                 extra_args: list[str] | None = None, start_timeout: float = 10.0,
                 lockstep: bool = False):
        self.elf = find_elf(elf)
        self.binary = find_emulator(emulator)
        self.lockstep = bool(lockstep)
        self.clock = None            # lockstep: NativeFirmware.start() makes the channel
        self._child_end = None
        if self.lockstep and speed is not None:
            raise ValueError("AvrEmulator: speed is for the paced mode; lockstep=True runs the AVR"
                             " only as far as the host advances it")
        if speed is not None and speed != "max":
            if not isinstance(speed, (int, float)) or not speed > 0:
                raise ValueError(f"AvrEmulator speed must be a number > 0 or 'max', got {speed!r}")
        self.speed = speed
        self.args = [str(self.binary), str(self.elf)]
        if speed is not None:
            self.args += ["--speed", speed if speed == "max" else f"{speed:g}"]
        if trace is not None:
            self.args += ["--trace", str(trace)]
        if uart_log is not None:
            self.args += ["--uart-log", str(uart_log)]
        if self.lockstep:
            self.args += ["--lockstep-idle-ms", str(LOCKSTEP_IDLE_MS)]
        self.args += list(extra_args or [])
        self.trace = Path(trace) if trace is not None else None
        self.uart_log = Path(uart_log) if uart_log is not None else None
        self.watchdog_ms = watchdog_ms
        self.start_timeout = start_timeout
        self.proc = None
        self.port = None

    def start(self) -> str:
        try:
            port = super().start()
        except LinkError as exc:
            raise LinkError(f"AVR emulator ({' '.join(self.args)}) did not start: {exc}") from None
        if self.lockstep:
            _, tx = self.advance(LOCKSTEP_BOOT_MS)
            if tx == 0:
                self.stop()
                raise LinkError(f"AVR emulator ({' '.join(self.args)}): the image wrote nothing in"
                                f" its first {LOCKSTEP_BOOT_MS} ms (no BOOT event): did it start?")
        watchdog_ms = self.watchdog_ms
        if watchdog_ms is None and (self.lockstep or (self.speed is not None and self.speed != 1)):
            # The image reports clock_speed 1, so a host feeds the board's watchdog on wall time;
            # an emulation running faster than real time would starve it. Off unless asked for.
            watchdog_ms = 0
        if watchdog_ms is not None:
            self._configure_watchdog(int(watchdog_ms))
        return port

    def _configure_watchdog(self, watchdog_ms: int) -> None:
        from terresoro.link.robot import RobotLink   # robot imports native; keep avr light
        try:
            with RobotLink.open(self.port, library=None, boot_wait=2.0,
                                first_seq=SETUP_FIRST_SEQ) as link:
                link.configure(watchdog_ms)
        except LinkError as exc:
            self.stop()
            raise LinkError(f"AVR emulator on {self.port}: setting the watchdog to {watchdog_ms} ms"
                            f" failed: {exc}") from None

    def read_uart_log(self) -> list[tuple[int, str, int]]:
        """The UART log as [(cycle, 'R'|'T', byte)]: bytes the firmware read / wrote."""
        if self.uart_log is None:
            raise LinkError("this emulator was started without uart_log")
        return parse_uart_log(self.uart_log.read_text())


def parse_uart_log(text: str) -> list[tuple[int, str, int]]:
    out = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[1] in ("R", "T") and parts[0].isdigit():
            out.append((int(parts[0]), parts[1], int(parts[2], 16)))
    return out
