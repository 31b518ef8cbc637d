"""Characterizing gaits on the simulated robot: a runner for terresoro.gaits.characterize.

``FirmwareRunner(states)`` sends the state sequence to the native firmware (the same binary the
loop uses, sped up), then replays the firmware's limb trace into a :class:`SimRobot` and returns
the true pose at rest in every state of the sequence: what an ideal tracker would measure on the
simulated robot. The camera is not involved (the paper characterized with its tracker; here the
truth is available, and the localizer's own error is measured separately, see docs/simulator.md).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from terresoro.link import NativeFirmware, RobotLink

from .motion import TruthModel
from .robot import SimRobot
from .trace import TraceTail


class FirmwareRunner:
    describes = "the simulated robot (native firmware limb trace + truth model from measured primitives)"

    def __init__(self, truth: TruthModel, library_path, speed: int = 200, binary=None):
        self.truth = truth
        self.library_path = library_path
        self.speed = int(speed)
        self.binary = binary

    def __call__(self, states, on_step=None) -> np.ndarray:
        states = [int(s) for s in states]
        with tempfile.TemporaryDirectory(prefix="terresoro-char-") as tmp:
            trace = Path(tmp) / "trace.txt"
            with NativeFirmware(self.binary, speed=self.speed, trace=trace) as fw:
                with RobotLink.open(fw.port, library=self.library_path) as link:
                    tms = link.info.transition_ms or 450
                    plan_id = link.send_states(states)
                    timeout = 10 + 2 * len(states) * tms / 1000.0 / self.speed
                    link.wait_plan_end(plan_id, timeout=timeout)
            tail = TraceTail(trace)
            records = tail.read()
            tail.close()
        robot = SimRobot(self.truth, (0.0, 0.0, 0.0), transition_ms=tms, state=0)
        robot.feed(records)
        robot.flush()
        # The k-th state change of the sequence (plan-end releases come after the last one).
        poses = []
        changes = [tr for tr in robot.history]
        for k, s in enumerate(states):
            tr = changes[k]
            if tr.to_state != s:
                raise RuntimeError(f"firmware trace: transition {k} went to state {tr.to_state},"
                                   f" the sequence says {s}")
            poses.append(tr.end)
            if on_step is not None:
                on_step(k + 1, len(states))
        return np.asarray(poses)
