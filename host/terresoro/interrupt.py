"""Ctrl-C that cannot cut the clean-up short.

Inside `first_interrupt_only()`, the first SIGINT (Ctrl-C) or SIGTERM raises KeyboardInterrupt
as usual, and the handler ignores every later one until the block ends. The code that catches
the first one (send Stop to the robot, write the run's summary and report) therefore runs to
its end however often the user presses Ctrl-C: on main, a second Ctrl-C during `send` skipped
the Stop in 2 of 4 tries and left the robot walking.

Signals are delivered to the main thread only; elsewhere (a worker thread of a sweep) the block
changes nothing. This module sits below the ground floors.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def first_interrupt_only():
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in _SIGNALS}

    def handler(signum, frame):
        # Ignore the rest first: the KeyboardInterrupt below is the only one this block raises.
        for s in _SIGNALS:
            signal.signal(s, signal.SIG_IGN)
        raise KeyboardInterrupt(signal.Signals(signum).name)

    for s in _SIGNALS:
        signal.signal(s, handler)
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
