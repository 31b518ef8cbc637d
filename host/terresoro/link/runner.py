"""Run a whole gait plan to its end, however long: what `terresoro send` and the closed loop use.

A plan longer than the firmware's step queue (Info.max_steps) is sent as a first part that
fits, and the rest is appended (mode APPEND, same plan_id) as finished steps free the queue.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

from terresoro.link.errors import CommandRejected, LinkError, LinkTimeout
from terresoro.link.messages import LinkEvent
from terresoro.link.robot import END_LOST, TERMINAL_EVENTS, RobotLink


MAX_CYCLES = 0xFFFF_FFFF      # Step.cycles is a uint32 on the wire


class PlanNotRunnable(LinkError):
    """A plan the firmware cannot run to its end, found before anything was sent."""


def check_plan(info, steps) -> None:
    """PlanNotRunnable unless the firmware described by `info` (its Info) can run every step.

    Checked as a whole before the first byte: a plan longer than the queue is streamed, and
    a step the firmware refuses halfway (an unknown gait at step 35) would otherwise leave the
    first 32 steps running."""
    if not steps:
        raise PlanNotRunnable("the plan has no steps")
    known = [g.name for g in info.gaits]
    for i, (gait, cycles) in enumerate(steps):
        if gait not in known:
            raise PlanNotRunnable(f"step {i + 1} of {len(steps)}: gait {gait!r} is not in the firmware's"
                                  f" gait library ({', '.join(known) or 'none'}); nothing was sent")
        if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= MAX_CYCLES:
            raise PlanNotRunnable(f"step {i + 1} of {len(steps)} (gait {gait!r}): cycles must be"
                                  f" 1..{MAX_CYCLES}, got {cycles!r}; nothing was sent")


def _named(exc: CommandRejected, steps, first: int) -> LinkError:
    """A Nack whose detail is a step index inside the chunk sent from steps[first], as a message
    naming the plan's step and gait."""
    if exc.error in ("UNKNOWN_GAIT", "INVALID_CYCLES") and 0 <= first + exc.detail < len(steps):
        i = first + exc.detail
        return CommandRejected(f"plan step {i + 1} of {len(steps)} (gait {steps[i][0]!r},"
                               f" {steps[i][1]} cycles)", exc.error, exc.detail, exc.seq)
    return exc


@dataclass
class PlanRun:
    plan_id: int
    steps: tuple
    events: list[LinkEvent] = field(default_factory=list)
    end: LinkEvent | None = None

    @property
    def done(self) -> bool:
        return self.end is not None and self.end.kind == "PLAN_DONE"

    @property
    def end_lost(self) -> bool:
        """The end was concluded from Status: the firmware's end event never arrived."""
        return self.end is not None and self.end.reason == END_LOST


def run_plan(link: RobotLink, steps, *, mode="now", on_event=None, slack_s: float = 5.0) -> PlanRun:
    """Send `steps` [(gait, cycles), ...] and follow the plan's events until PLAN_DONE or STOPPED.

    on_event(run, event) is called for each event of this plan. An end event damaged on the line
    is recovered from Status (run.end.reason == 'END_LOST', run.end_lost). Gives up with
    LinkTimeout if the firmware goes silent for longer than the longest step plus slack_s (wall
    seconds) while Status says the plan still runs.
    """
    steps = tuple((g, c) for g, c in steps)
    check_plan(link.info, steps)
    cap = max(1, link.info.max_steps or len(steps))
    try:
        plan_id = link.send_plan(steps[:cap], mode=mode)
    except CommandRejected as exc:
        raise _named(exc, steps, 0) from None
    run = PlanRun(plan_id, steps)
    sent = min(cap, len(steps))
    quiet = max([link.plan_wall_time([s]) for s in steps] or [0.0]) + slack_s
    heard = time.monotonic()
    while True:
        # Events are never resent: after a short silence the firmware's Status says whether the
        # plan ended with its end event lost (RobotLink.recover_end).
        ev = link.next_event(timeout=min(quiet, link.end_overdue_s()))
        if ev is None:
            if time.monotonic() - heard >= quiet:
                raise LinkTimeout(f"plan {plan_id}: no event from the firmware for {quiet:.1f} s")
            ev = link.recover_end(plan_id, total_steps=sent)
            if ev is None:
                continue
        else:
            heard = time.monotonic()
        if ev.plan_id != plan_id:
            continue
        run.events.append(ev)
        if on_event is not None:
            on_event(run, ev)
        if ev.kind in TERMINAL_EVENTS:
            run.end = ev
            return run
        if ev.kind == "STEP_DONE" and sent < len(steps):
            try:
                sent += _append_what_fits(link, plan_id, steps[sent:])
            except CommandRejected as exc:
                raise _named(exc, steps, sent) from None


def _append_what_fits(link: RobotLink, plan_id: int, rest) -> int:
    """Append as many of `rest` as the queue takes; returns how many were sent."""
    n = len(rest)
    while n > 0:
        try:
            link.send_plan(rest[:n], mode="append", plan_id=plan_id)
            return n
        except CommandRejected as exc:
            if exc.error != "QUEUE_FULL":
                raise
            n = min(n - 1, exc.detail)   # detail = free slots
    return 0
