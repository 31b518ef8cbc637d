"""Characterize gaits: run each one N cycles and measure the mean and covariance of its per-cycle motion.

The measuring is done by a *runner*: any callable ``runner(states, on_step=None) -> poses`` that
drives the robot (real, simulated, or the primitives model) through ``states`` in order and
returns one pose (x_cm, y_cm, theta_rad, world frame) per state, the pose at rest in that state.
``on_step(done, total)`` is called as transitions complete, for a progress bar.

:class:`ModelRunner` composes motions sampled from a learned :class:`EdgeModel`: that characterises
the *model*, not a robot, and the library it produces says so in its provenance.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable, Sequence

import numpy as np

from terresoro import se2
from terresoro.gaitlib import EntryMotion, Gait, GaitLibrary, Transition
from terresoro.primitives import EdgeModel, path_edges

from .library import covariance_deg

Runner = Callable[..., np.ndarray]


class ModelRunner:
    """A runner that draws each transition's motion from an EdgeModel's Gaussian (no robot involved)."""

    describes = "the primitives model (sampled edge motions composed in SE(2)), not a robot"

    def __init__(self, model: EdgeModel, rng: np.random.Generator):
        self.model = model
        self.rng = rng

    def __call__(self, states: Sequence[int], on_step=None) -> np.ndarray:
        deltas = self.model.sample(np.array(path_edges(states), dtype=int), self.rng)
        poses = np.zeros((len(states), 3))
        for k, d in enumerate(deltas):
            poses[k + 1] = se2.compose(poses[k], d)
            if on_step is not None:
                on_step(k + 1, len(deltas))
        return poses


def cycle_motions(states: Sequence[int], poses: np.ndarray, cycles: int) -> np.ndarray:
    """Per-cycle body-frame motions (cycles, 3) from the poses of ``states * cycles + [states[0]]``."""
    n = len(states)
    poses = np.asarray(poses, dtype=float)
    if len(poses) != n * cycles + 1:
        raise ValueError(f"runner returned {len(poses)} poses for {n * cycles + 1} states")
    starts = poses[0:n * cycles:n]
    ends = poses[n:n * cycles + 1:n]
    return se2.between(starts, ends)


def transition_motions(states: Sequence[int], poses: np.ndarray, cycles: int) -> list[np.ndarray]:
    """Per-transition body-frame motions from the poses of ``states * cycles + [states[0]]``:
    one (cycles, 3) array per state, in Gait.transitions' order (into states[0], from states[-1];
    into states[1]; ...)."""
    n = len(states)
    poses = np.asarray(poses, dtype=float)
    steps = se2.between(poses[:-1], poses[1:])          # step k enters states[(k + 1) % n]
    return [steps[np.arange(n - 1, n * cycles, n)]] + [steps[np.arange(j - 1, n * cycles, n)]
                                                       for j in range(1, n)]


def run_cycles(states: Sequence[int], runner: Runner, cycles: int, on_step=None) -> np.ndarray:
    """Run one gait ``cycles`` times in a row; returns the poses of ``states * cycles + [states[0]]``."""
    if cycles < 2:
        raise ValueError(f"need at least 2 cycles to estimate a covariance, got {cycles}")
    return np.asarray(runner(list(states) * cycles + [states[0]], on_step=on_step), dtype=float)


def characterize_gait(states: Sequence[int], runner: Runner, cycles: int, on_step=None) -> np.ndarray:
    """Run one gait ``cycles`` times in a row; returns the (cycles, 3) per-cycle motions."""
    return cycle_motions(states, run_cycles(states, runner, cycles, on_step), cycles)


def transitions_of(states: Sequence[int], per_transition: list[np.ndarray]) -> tuple:
    """Gait.transitions from ``transition_motions``: each one's mean and covariance."""
    out = []
    for state, m in zip(states, per_transition):
        mean = m.mean(axis=0)
        out.append(Transition(int(state), round(float(mean[0]), 4), round(float(mean[1]), 4),
                              round(math.degrees(mean[2]), 3), np.round(covariance_deg(m), 6)))
    return tuple(out)


def switch_pairs(library: GaitLibrary) -> list[tuple[Gait, Gait]]:
    """The pairs of gaits whose last states differ: a switch between them enters each from a
    state that is not its own (a gait's first cycle there moves otherwise, ``Gait.entries``)."""
    gs = library.gaits
    return [(a, b) for i, a in enumerate(gs) for b in gs[i + 1:] if a.states[-1] != b.states[-1]]


def characterize_entries(library: GaitLibrary, runner: Runner, cycles: int,
                         progress: Callable[[str, int], Callable] | None = None) -> dict[str, dict[int, np.ndarray]]:
    """The first cycle after a switch, per gait and state it is entered from: for every pair of
    ``switch_pairs``, the two gaits alternate one cycle each, ``cycles`` times. Returns
    {gait: {from_state: (n, 3) per-cycle motions}}, pooled over the pairs that enter it from
    the same state (the motion depends only on that state: the first edge leaves it)."""
    out: dict[str, dict[int, list]] = {}
    pairs = switch_pairs(library)
    for j, (a, b) in enumerate(pairs):
        na, nb = len(a.states), len(b.states)
        sequence = (list(a.states) + list(b.states)) * cycles
        label = f"{a.name}/{b.name} switches ({j + 1}/{len(pairs)})"
        bar = progress(label, len(sequence)) if progress else None
        poses = np.asarray(runner(sequence, on_step=bar), dtype=float)
        if bar is not None and hasattr(bar, "close"):
            bar.close()
        if len(poses) != len(sequence):
            raise ValueError(f"runner returned {len(poses)} poses for {len(sequence)} states")
        block = na + nb
        a_end = np.arange(cycles) * block + na - 1          # a's last state, each block
        b_end = a_end + nb
        # b from a's last state (every block); a from b's last state (every block but the first)
        for g, frm, starts, ends in ((b, a.states[-1], a_end, b_end),
                                     (a, b.states[-1], b_end[:-1], a_end[1:])):
            out.setdefault(g.name, {}).setdefault(int(frm), []).append(se2.between(poses[starts], poses[ends]))
    return {g: {s: np.concatenate(v) for s, v in by.items()} for g, by in out.items()}


def entry_motions(measured: dict[int, np.ndarray]) -> dict[int, EntryMotion]:
    """EntryMotion per from-state from the per-cycle motions of characterize_entries."""
    out = {}
    for s, m in sorted(measured.items()):
        mean = m.mean(axis=0)
        out[s] = EntryMotion(s, round(float(mean[0]), 4), round(float(mean[1]), 4),
                             round(math.degrees(mean[2]), 3),
                             np.round(covariance_deg(m), 6) if len(m) > 1 else None, len(m))
    return out


def characterize_library(library: GaitLibrary, runner: Runner, cycles: int, provenance: str,
                         progress: Callable[[str, int], Callable] | None = None,
                         name: str | None = None,
                         switches: bool = False) -> tuple[GaitLibrary, dict[str, np.ndarray]]:
    """Every gait of ``library`` run ``cycles`` times: a library with the measured mean and covariance.

    ``switches``: also each gait's first cycle after a switch (characterize_entries, ``cycles``
    switches per pair), as its ``entries``.
    ``progress(label, total)`` may return an ``on_step`` callable (e.g. a ProgressBar) per gait;
    it is closed afterwards if it has ``close``. Returns the library and the raw per-cycle motions.
    """
    gaits, raw = [], {}
    for i, g in enumerate(library.gaits):
        bar = progress(f"{g.name} ({i + 1}/{len(library.gaits)})", len(g.states) * cycles) if progress else None
        poses = run_cycles(g.states, runner, cycles, on_step=bar)
        motions = cycle_motions(g.states, poses, cycles)
        if bar is not None and hasattr(bar, "close"):
            bar.close()
        raw[g.name] = motions
        mean = motions.mean(axis=0)
        extra = dict(g.extra)
        extra["characterization"] = {"cycles": cycles, "predicted_motion_per_cycle": {
            "dx_cm": g.dx_cm, "dy_cm": g.dy_cm, "dtheta_deg": g.dtheta_deg}}
        gaits.append(replace(g, dx_cm=round(float(mean[0]), 4), dy_cm=round(float(mean[1]), 4),
                             dtheta_deg=round(math.degrees(mean[2]), 3),
                             covariance=np.round(covariance_deg(motions), 6), extra=extra,
                             entries={},
                             transitions=transitions_of(g.states, transition_motions(g.states, poses, cycles))))
    note = ""
    if switches:
        measured = characterize_entries(library, runner, cycles, progress)
        gaits = [replace(g, entries=entry_motions(measured.get(g.name, {}))) for g in gaits]
        note = (f" entry_motions: each gait's first cycle after a switch, from the other gait's last"
                f" state, measured over {cycles} alternations of every pair of gaits whose last"
                f" states differ.")
    out = replace(library, name=name or library.name, gaits=tuple(gaits), path=None,
                  provenance=f"CHARACTERIZED: each gait run {cycles} cycles on {provenance}; "
                             f"motion_per_cycle is the mean per-cycle motion, covariance over cycles;"
                             f" transitions: each transition of the cycle, mean and covariance over cycles."
                             f"{note} Gaits from: {library.provenance}")
    return out, raw
