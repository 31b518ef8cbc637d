"""Steering's value (plan/steer_value.py), solved where the rig's clock allows.

On the lockstep clock simulated time stands still while the host computes, so a solve costs
the robot nothing and is made at once: the run stays a function of its seed. On hardware (and
``--realtime``) the robot walks on while the host computes, and a solve takes 4-20 s of CPU on
World 1; made inline it would leave the robot running the rest of its last steering command
blind (10 cycles, 13-22 s) and stopped once the solve outlasted that. There the value is solved
in a thread (the sweeps are numba code that releases the GIL), and the choices meanwhile come
from the value before it, or from the field (steer.choose) until the first one is ready.

The thread is a daemon: a run that ends while a solve is under way does not wait for it.
"""
from __future__ import annotations

import threading

from terresoro.plan.steer_value import SteeringValue


class ValueSolver:
    """Solves SteeringValues one at a time: inline (``background`` False) or in a thread."""

    def __init__(self, background: bool, within: bool = True):
        self.background = bool(background)
        self.within = bool(within)          # SteeringValue's: the touches inside a cycle priced
        self._thread: threading.Thread | None = None
        self._result: SteeringValue | None = None
        self._error: BaseException | None = None

    def solving(self) -> bool:
        """Whether a background solve is under way or ended and not yet taken (``ready``)."""
        return self._thread is not None

    def request(self, planner, warm: SteeringValue | None) -> SteeringValue | None:
        """Solve the value of ``planner``'s gaits from ``warm``: the value, made now (inline), or
        None, begun in the background (``ready`` gives it when done). One solve at a time:
        a request while one is under way is a programming error."""
        if not self.background:
            return SteeringValue(planner, warm=warm, within=self.within)
        if self._thread is not None:
            raise RuntimeError("a steering value is being solved already")

        def solve():
            try:
                self._result = SteeringValue(planner, warm=warm, within=self.within)
            except BaseException as exc:       # handed to the loop's thread by ready()
                self._error = exc
        self._thread = threading.Thread(target=solve, name="steering-value", daemon=True)
        self._thread.start()
        return None

    def ready(self) -> SteeringValue | None:
        """The value of a background solve that has ended, once; None while there is none. A
        solve that failed raises its error here, in the caller's thread."""
        if self._thread is None or self._thread.is_alive():
            return None
        self._thread = None
        error, value = self._error, self._result
        self._error = self._result = None
        if error is not None:
            raise error
        return value
