"""Runs on Ray: the only module of the project that imports ray.

A local Ray on this machine's cores by default (`ray.init(address="local", num_cpus=N)`: always a
fresh instance of our own, never someone else's cluster found on the machine), or an existing
cluster with `address`. One run = one task of one CPU. At most `workers` tasks are in flight, so
stopping (Ctrl-C) leaves only those to end (RayPool.map): the rest were never scheduled.

On a cluster every node must have this repository set up at the same path (worlds, gait
libraries and the native firmware are read there) and see the sweep's output folder at the same
path (a shared filesystem): each task writes its run folder itself.
"""
from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable


class PoolError(Exception):
    """Ray is missing or could not start / connect."""


def _ray():
    try:
        import ray
    except ImportError:
        raise PoolError("the sweep needs Ray: scripts/setup.sh installs it "
                        "(pip install -e 'host[sweep]')") from None
    return ray


class RayPool:
    """with RayPool(workers, address) as pool: pool.map(fn, items, on_done) -> None"""

    def __init__(self, workers: int | None = None, address: str | None = None):
        self.workers = workers
        self.address = address
        self._started = False
        self.ray = None

    def __enter__(self) -> "RayPool":
        ray = self.ray = _ray()
        if ray.is_initialized():            # the caller (a test module, a notebook) owns it
            pass
        else:
            try:
                if self.address:
                    ray.init(address=self.address, log_to_driver=False, logging_level=logging.WARNING)
                else:
                    ray.init(address="local", num_cpus=self.workers or os.cpu_count() or 1,
                             include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING,
                             object_store_memory=100 * 1024 * 1024)
            except Exception as exc:        # noqa: BLE001 - connection refused, bad address...
                where = f"the Ray cluster at {self.address}" if self.address else "a local Ray"
                raise PoolError(f"could not start {where}: {type(exc).__name__}: {exc}") from None
            self._started = True
        if self.workers is None:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        return self

    def __exit__(self, *exc) -> None:
        if self._started:
            try:
                self.ray.shutdown()
            except Exception:               # noqa: BLE001 - Ray's errors when it is gone vary
                # On the way out of a Ctrl-C Ray's own processes took the same SIGINT: a
                # failing shutdown must not replace the interrupt (exit 130, the runs written).
                if exc[0] is None:
                    raise

    def map(self, fn: Callable, items: Iterable, on_done: Callable, on_error: Callable) -> None:
        """fn(item) as a task for every item, at most `workers` at once; on_done(item, result)
        for each finished task (in the order they finish), on_error(item, exc) for a task whose
        worker died or that Ray could not run. KeyboardInterrupt: no more are scheduled and the
        interrupt goes on to the caller; the tasks in flight are not cancelled. A terminal's
        Ctrl-C reaches the whole process group, so a local Ray's tasks are being interrupted
        themselves, and its workers end at ray.shutdown() (SIGTERM, which only the driver
        gets, ends them there too); on a cluster they run to their end and their runs count as
        done at the next call. Why not ray.cancel: cancelling a task (forced or not) that is
        ending at that moment aborted the driver inside Ray, "Check failed: ... Tried to
        complete task that was not pending" (task_manager.cc): exit 1 instead of 130, in CI with
        a forced cancel and here in 2 of 8 Ctrl-C tests with an unforced one; 0 of 8 without."""
        ray = self.ray
        task = ray.remote(num_cpus=1, max_retries=0)(fn)
        pending = iter(items)
        flight: dict = {}
        for item in pending:
            flight[task.remote(item)] = item
            if len(flight) >= self.workers:
                break
        while flight:
            ready, _ = ray.wait(list(flight), num_returns=1)
            ref = ready[0]
            item = flight.pop(ref)
            try:
                result = ray.get(ref)
            except ray.exceptions.RayError as exc:
                on_error(item, exc)
            else:
                on_done(item, result)
            nxt = next(pending, None)
            if nxt is not None:
                flight[task.remote(nxt)] = nxt

