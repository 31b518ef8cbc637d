"""The simulator's truth model: how the robot really moves, from the measured primitives.

Each transition between two curl states moves the robot by one draw from that edge's Gaussian
(mean and covariance over the real robot's Euler-cycle trials, ``terresoro.primitives``), in the
body frame of the pose at the start of the transition. The robot's asymmetries (four
"symmetric" gaits that are not) come with the data; nothing here is tuned.

The random stream is a numpy Generator seeded once: the n-th completed transition always gets
the n-th draw, so the same state sequence gives the same motion.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from terresoro import primitives, se2

REPO = Path(__file__).resolve().parents[3]
DEFAULT_PRIMITIVES = REPO / "data" / "primitives" / "terresoro-ns.csv"


class TruthModel:
    """``draw(from_state, to_state) -> (dx_cm, dy_cm, dtheta_rad)``, body frame of the from-state.

    primitives: one or more primitives CSV paths (default: data/primitives/terresoro-ns.csv),
                or an already learned ``primitives.EdgeModel``.
    noise:      scale of the per-edge covariance (1 = as measured, 0 = every draw is the mean).
    """

    def __init__(self, source=None, seed: int = 0, noise: float = 1.0):
        if isinstance(source, primitives.EdgeModel):
            self.model = source
        else:
            paths = [DEFAULT_PRIMITIVES] if source is None else (
                [source] if isinstance(source, (str, Path)) else list(source))
            self.model = primitives.learn(primitives.read_many(paths))
        if not noise >= 0:
            raise ValueError(f"noise must be >= 0, got {noise!r}")
        self.noise = float(noise)
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.draws = 0

    @property
    def source(self) -> str:
        return self.model.source

    def draw(self, from_state: int, to_state: int) -> np.ndarray:
        edge = primitives.edge_index(from_state, to_state)
        self.draws += 1
        if self.noise == 0:
            # Draw anyway so that the stream stays aligned with a noisy run of the same trace.
            self.rng.standard_normal(3)
            return self.model.mean[edge].copy()
        mean = self.model.mean[edge]
        return mean + self.noise * (self.model.sample(edge, self.rng) - mean)

    def mean_cycle(self, states) -> np.ndarray:
        """Exact composition of the mean motions around a closed state cycle."""
        return self.model.chain(list(states), closed=True)


def interpolate(start, delta, s: float) -> np.ndarray:
    """Pose a fraction s (0..1) of the way through a transition: start * (s * delta).

    A straight scaling of the body-frame increment: the position moves linearly along the chord
    and the heading turns at a constant rate. Limb motion inside a 450 ms transition was never
    measured, so nothing finer would be better founded.
    """
    s = min(max(float(s), 0.0), 1.0)
    return se2.compose(start, s * np.asarray(delta, dtype=float))
