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


def test_planners_sharing_a_cost_to_go_cache_may_use_it_from_two_threads_at_once(planner):
    """The background solve plans with the loop's planner while the loop's thread does
    (planner.CostToGoCache). Judge: each (goal, band) grid computed alone by
    costmap.cost_to_go. Two threads ask for more grids than the cache keeps, switching as
    often as the interpreter allows, so evictions and inserts interleave. (A plain dict's
    race is a window of a few bytecodes: this did not catch it in three runs, so it guards
    the sharing, each thread getting its own request's grid, more than the lock.)"""
    import sys
    import threading

    from terresoro.plan.costmap import cost_to_go

    world, costmap = planner.world, planner.costmap
    requests = [((float(x), 62.0), band) for x in range(66, 84, 3) for band in (0.0, 1.0)]
    alone = {(g, band): cost_to_go(costmap, g, blocked=(costmap.distance_cm < planner.touch_cm + band)
                                   if band else None) for g, band in requests}
    shared = Planner(world, planner.library, costmap=costmap, collision_check="chance")
    shared._ctg.size = 2                                          # evict on nearly every insert
    other = shared.with_library(planner.library)                  # the same cache
    errors, seen = [], []

    def ask(p, order):
        try:
            for _ in range(3):
                for g, band in order:
                    seen.append(((g, band), p.cost_to_go(g, band_cm=band)))
        except BaseException as exc:                              # reported by the test
            errors.append(exc)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=ask, args=(shared, requests)),
                   threading.Thread(target=ask, args=(other, requests[::-1]))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert errors == []
    assert other._ctg is shared._ctg and len(seen) == 2 * 3 * len(requests)
    for key, grid in seen:
        np.testing.assert_array_equal(grid, alone[key])
