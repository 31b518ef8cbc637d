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
from terresoro.gaitlib import GaitLibrary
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


def characterize_gait(states: Sequence[int], runner: Runner, cycles: int, on_step=None) -> np.ndarray:
    """Run one gait ``cycles`` times in a row; returns the (cycles, 3) per-cycle motions."""
    if cycles < 2:
        raise ValueError(f"need at least 2 cycles to estimate a covariance, got {cycles}")
    sequence = list(states) * cycles + [states[0]]
    return cycle_motions(states, runner(sequence, on_step=on_step), cycles)


def characterize_library(library: GaitLibrary, runner: Runner, cycles: int, provenance: str,
                         progress: Callable[[str, int], Callable] | None = None,
                         name: str | None = None) -> tuple[GaitLibrary, dict[str, np.ndarray]]:
    """Every gait of ``library`` run ``cycles`` times: a library with the measured mean and covariance.

    ``progress(label, total)`` may return an ``on_step`` callable (e.g. a ProgressBar) per gait;
    it is closed afterwards if it has ``close``. Returns the library and the raw per-cycle motions.
    """
    gaits, raw = [], {}
    for i, g in enumerate(library.gaits):
        bar = progress(f"{g.name} ({i + 1}/{len(library.gaits)})", len(g.states) * cycles) if progress else None
        motions = characterize_gait(g.states, runner, cycles, on_step=bar)
        if bar is not None and hasattr(bar, "close"):
            bar.close()
        raw[g.name] = motions
        mean = motions.mean(axis=0)
        extra = dict(g.extra)
        extra["characterization"] = {"cycles": cycles, "predicted_motion_per_cycle": {
            "dx_cm": g.dx_cm, "dy_cm": g.dy_cm, "dtheta_deg": g.dtheta_deg}}
        gaits.append(replace(g, dx_cm=round(float(mean[0]), 4), dy_cm=round(float(mean[1]), 4),
                             dtheta_deg=round(math.degrees(mean[2]), 3),
                             covariance=np.round(covariance_deg(motions), 6), extra=extra))
    out = replace(library, name=name or library.name, gaits=tuple(gaits), path=None,
                  provenance=f"CHARACTERIZED: each gait run {cycles} cycles on {provenance}; "
                             f"motion_per_cycle is the mean per-cycle motion, covariance over cycles. "
                             f"Gaits from: {library.provenance}")
    return out, raw
