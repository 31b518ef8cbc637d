"""NativeFirmware: the firmware's native build run as a process that serves a pty.

The native program (`.pio/build/native/terresoro-firmware`) is the real firmware with a host HAL: with
`--pty` it opens a pseudo-terminal, prints one line `PTY /dev/pts/N` and serves it until
SIGTERM. Anything that takes a serial port (RobotLink, `terresoro send`) can then talk to it as
to the robot. The simulator, `terresoro firmware-sim` and the tests use this class.
"""
from __future__ import annotations

import os
import re
import select
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

from terresoro.link.errors import FirmwareNotFound, LinkError
from terresoro.link.lockstep import LockstepClock

REPO = Path(__file__).resolve().parents[3]
DEFAULT_BINARY = REPO / ".pio" / "build" / "native" / "terresoro-firmware"
ENV_VAR = "TERRESORO_FIRMWARE"
BUILD_HINT = "make firmware   (from the repo root; it runs scripts/pio run -e native)"
_PTY_LINE = re.compile(r"^PTY (\S+)\s*$")


def find_build_output(path, env_var: str, default: Path, what: str, hint: str,
                      executable: bool = True) -> Path:
    """A built file the host runs: `path`, else $`env_var`, else `default`; FirmwareNotFound
    names the file, where the name came from and the command that builds it."""
    if path is not None:
        candidate, source = Path(path), "the given path"
    elif os.environ.get(env_var):
        candidate, source = Path(os.environ[env_var]), f"${env_var}"
    else:
        candidate, source = default, "the default build output"
    if not candidate.is_file() or (executable and not os.access(candidate, os.X_OK)):
        raise FirmwareNotFound(f"{what} {candidate} ({source}) does not exist"
                               f"{' or is not executable' if executable else ''}; build it with: {hint}")
    return candidate


def find_binary(path: str | Path | None = None) -> Path:
    """The native firmware binary: `path`, else $TERRESORO_FIRMWARE, else the PlatformIO build."""
    return find_build_output(path, ENV_VAR, DEFAULT_BINARY, "native firmware binary", BUILD_HINT)


class NativeFirmware:
    """Start the native firmware on a pty; `port` is the device path to open.

        with NativeFirmware(speed=20, trace="/tmp/trace.txt") as fw:
            link = RobotLink.open(fw.port)

    With ``lockstep=True`` the program's clock is the host's: it stands at 0 until
    ``fw.clock.advance(t_ms)`` moves it (terresoro.link.lockstep); ``speed`` is then unused.
    """

    def __init__(self, binary: str | Path | None = None, *, speed: float | None = None,
                 trace: str | Path | None = None, watchdog_ms: int | None = None,
                 extra_args: list[str] | None = None, start_timeout: float = 5.0,
                 lockstep: bool = False):
        self.binary = find_binary(binary)
        self.args = [str(self.binary), "--pty"]
        self.lockstep = bool(lockstep)
        self.clock: LockstepClock | None = None
        self._child_end: socket.socket | None = None
        if speed is not None and not self.lockstep:
            self.args += ["--speed", f"{speed:g}"]
        if trace is not None:
            self.args += ["--trace", str(trace)]
        if watchdog_ms is not None:
            self.args += ["--watchdog-ms", str(int(watchdog_ms))]
        self.args += list(extra_args or [])
        self.trace = Path(trace) if trace is not None else None
        self.start_timeout = start_timeout
        self.proc: subprocess.Popen | None = None
        self.port: str | None = None

    def start(self) -> str:
        """Start the process and return the pty path it serves."""
        args, fds = self.args, ()
        if self.lockstep:
            mine, theirs = socket.socketpair()
            self.clock, self._child_end = LockstepClock(mine, who=str(self.binary)), theirs
            args, fds = args + ["--lockstep-fd", str(theirs.fileno())], (theirs.fileno(),)
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     stdin=subprocess.DEVNULL, pass_fds=fds)
        if self._child_end is not None:
            self._child_end.close()     # the child holds its own copy; EOF reaches it when we close
            self._child_end = None
        deadline = time.monotonic() + self.start_timeout
        seen = b""
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.05)
            if ready:
                line = self.proc.stdout.readline()
                seen += line
                m = _PTY_LINE.match(line.decode(errors="replace"))
                if m:
                    self.port = m.group(1)
                    self._start_drains()
                    return self.port
                if not line:   # EOF: the program ended
                    break
            elif self.proc.poll() is not None:
                break
        err = self._stop_and_collect()
        if b"[==========]" in seen:
            raise LinkError(f"{self.binary} is the firmware's unit-test runner (`pio test -e native`"
                            f" builds it into the same place), not the native program; rebuild the"
                            f" program with: {BUILD_HINT}")
        raise LinkError(f"native firmware {self.binary} did not announce its pty (`PTY /dev/pts/N`)"
                        f" within {self.start_timeout:g} s; args {' '.join(self.args[1:])};"
                        f" exit code {self.proc.returncode}; stdout {seen!r}; stderr {err!r}")

    def _start_drains(self) -> None:
        # Nobody reads the program's output after the PTY line; drain it so a chatty build can
        # never block on a full pipe, and keep stderr's tail for error messages.
        self._stderr_tail = bytearray()

        def drain(stream, keep):
            for line in iter(stream.readline, b""):
                if keep is not None:
                    keep += line
                    del keep[:-4096]

        self._drains = [threading.Thread(target=drain, args=(stream, keep), daemon=True)
                        for stream, keep in ((self.proc.stdout, None), (self.proc.stderr, self._stderr_tail))]
        for t in self._drains:
            t.start()

    @property
    def stderr_tail(self) -> str:
        return bytes(getattr(self, "_stderr_tail", b"")).decode(errors="replace")

    def advance(self, t_ms: int) -> tuple[int, int]:
        """Lockstep: run the board to t_ms of its clock; (t_ms reached, serial bytes written)."""
        return self._lockstep_clock().advance(t_ms)

    def now(self) -> tuple[int, int]:
        """Lockstep: the board's time and serial bytes written, without advancing."""
        return self._lockstep_clock().now()

    def _lockstep_clock(self) -> LockstepClock:
        if not self.lockstep:
            raise LinkError(f"{self.binary} was started without lockstep: its clock runs on its own")
        if self.clock is None:
            raise LinkError(f"{self.binary} is not started")
        return self.clock

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, timeout: float = 3.0) -> int | None:
        """SIGTERM, wait, SIGKILL if it lingers; returns the exit code."""
        if self.proc is None:
            return None
        self._stop_and_collect(timeout)
        return self.proc.returncode

    def kill(self) -> None:
        """SIGKILL at once (tests: the firmware dies mid-plan)."""
        if self.alive():
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(timeout=5)

    def _stop_and_collect(self, timeout: float = 3.0) -> bytes:
        if self.clock is not None:
            self.clock.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        # The program has ended, so its pipes are at EOF: let the drains copy the last of its
        # output, so stderr_tail is whole after stop() (a test read it while the drain thread
        # still held the emulator's last line, "avr-emulator: ... cycles": seen once in make test).
        for t in getattr(self, "_drains", ()):
            t.join(timeout=2.0)
        err = b""
        if self.port is None and self.proc.stderr is not None:   # no drain threads yet
            err = self.proc.stderr.read() or b""
        return err

    def read_trace(self) -> list[tuple[int, str, tuple]]:
        """The trace file as [(t_ms, 'L', (limb, 'F'|'R'|'C')) | (t_ms, 'S', (state,))]."""
        if self.trace is None:
            raise LinkError("this firmware was started without --trace")
        return parse_trace(self.trace.read_text())

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()


def parse_trace(text: str) -> list[tuple[int, str, tuple]]:
    """Trace lines `<t_ms> L <limb> <F|R|C>` and `<t_ms> S <state>`; other lines are skipped.
    t_ms is an int from the native program, a float (sub-ms, from the cycle counter) from the
    AVR emulator (terresoro.link.avr)."""
    out = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) not in (3, 4) or (t := _trace_time(parts[0])) is None:
            continue
        if len(parts) == 4 and parts[1] == "L":
            out.append((t, "L", (int(parts[2]), parts[3])))
        elif len(parts) == 3 and parts[1] == "S":
            out.append((t, "S", (int(parts[2]),)))
    return out


def _trace_time(word: str):
    if word.isdigit():
        return int(word)
    whole, dot, frac = word.partition(".")
    return float(word) if dot and whole.isdigit() and frac.isdigit() else None
