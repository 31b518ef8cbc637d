"""Steering's value solved inline (the lockstep clock) or in a thread (hardware, --realtime):
loop/value_solver.py. Judge: the inline solve, the code path every lockstep run takes, must
give the very value the background one does."""
import time
from pathlib import Path

import numpy as np
import pytest

from terresoro.gaitlib import load_library
from terresoro.loop.value_solver import ValueSolver
from terresoro.plan import Planner, load_world

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def planner():
    return Planner(load_world(REPO / "worlds" / "world1.yaml"), load_library(REPO / "gaits" / "sim.json"),
                   collision_check="chance")


def wait_ready(solver, timeout_s=120.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        value = solver.ready()
        if value is not None:
            return value
        time.sleep(0.05)
    raise AssertionError("the background solve did not end")


def test_a_background_solve_gives_the_inline_value_while_the_caller_goes_on(planner):
    background = ValueSolver(background=True)
    assert background.request(planner, warm=None) is None        # begun, not waited for
    assert background.solving() and background.ready() is None
    with pytest.raises(RuntimeError, match="being solved"):
        background.request(planner, warm=None)                    # one at a time
    value = wait_ready(background)
    assert not background.solving() and background.ready() is None   # given once
    inline = ValueSolver(background=False).request(planner, warm=None)
    assert np.array_equal(value.values, inline.values)


def test_a_background_solve_that_fails_raises_in_the_callers_thread():
    solver = ValueSolver(background=True)
    solver.request(None, warm=None)               # no planner: SteeringValue fails in the thread
    with pytest.raises(AttributeError):
        wait_ready(solver)
    assert not solver.solving()
