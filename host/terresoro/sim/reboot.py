"""A native firmware whose board can be rebooted behind the same serial port.

A real board that resets (brown-out, watchdog, a loose USB cable's glitch) keeps its port: the
host's open file stays valid and the next bytes come from a fresh firmware, starting with BOOT.
``NativeFirmware --pty`` cannot do that (its pty dies with the process), so this class holds the
pty itself and hands its master side to the program's ``--stdio``, the way
``tests/host/test_faults_link.py`` does. ``reboot()`` kills the process and starts a new one on
the same pty.

Each boot writes its own limb trace (the program truncates its trace file, and its clock starts
again at 0): boot 0 writes ``trace``, boot k writes ``<stem>.boot<k><suffix>`` next to it.
With ``lockstep=True`` every boot gets a clock control channel of its own (``clock``, at 0).
"""
from __future__ import annotations

import os
import socket
import subprocess
import tty
from pathlib import Path

from terresoro.link.lockstep import LockstepClock
from terresoro.link.native import find_binary


class RebootableFirmware:
    """start() -> port; reboot() -> the trace path of the new boot; alive(); stop()."""

    def __init__(self, binary=None, *, speed: float = 1.0, trace: str | Path, lockstep: bool = False):
        self.binary = find_binary(binary)
        self.speed = speed
        self.lockstep = bool(lockstep)
        self.clock: LockstepClock | None = None
        self.trace = Path(trace)
        self.boots = 0
        self.proc: subprocess.Popen | None = None
        self._master, self._slave = os.openpty()
        tty.setraw(self._master)
        self.port = os.ttyname(self._slave)

    def trace_of_boot(self, k: int) -> Path:
        return self.trace if k == 0 else self.trace.with_name(f"{self.trace.stem}.boot{k}{self.trace.suffix}")

    def _boot(self) -> None:
        args = [str(self.binary), "--stdio", "--trace", str(self.trace_of_boot(self.boots))]
        fds = ()
        if self.lockstep:
            if self.clock is not None:
                self.clock.close()
            mine, theirs = socket.socketpair()
            self.clock = LockstepClock(mine, who=f"{self.binary} (boot {self.boots})")
            args += ["--lockstep-fd", str(theirs.fileno())]
            fds = (theirs.fileno(),)
        else:
            args += ["--speed", f"{self.speed:g}"]
        self.proc = subprocess.Popen(args, stdin=self._master, stdout=self._master,
                                     stderr=subprocess.DEVNULL, pass_fds=fds)
        if self.lockstep:
            theirs.close()

    def start(self) -> str:
        self._boot()
        return self.port

    def reboot(self) -> Path:
        """Kill the running firmware (no goodbye: a reset) and boot a fresh one on the same pty."""
        self.kill()
        self.boots += 1
        self._boot()
        return self.trace_of_boot(self.boots)

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill(self) -> None:
        if self.alive():
            self.proc.kill()
            self.proc.wait(timeout=5)

    def stop(self) -> None:
        if self.clock is not None:
            self.clock.close()
        if self.alive():
            self.proc.terminate()
            try:
                self.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self.kill()
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None
