"""Learning the gaits while walking: a conjugate Bayesian estimate of each gait's per-cycle
twist, with the gait library as the prior and exponential forgetting.

Each gait's per-cycle motion x = (dx_cm, dy_cm, dtheta_deg) (body frame at the cycle's start,
the library's units) is modelled as x ~ N(mu, S) with a Normal-Inverse-Wishart prior
NIW(mu0, kappa0, Psi0, nu0): mu0 = the library's motion, Psi0 / (nu0 - 4) = the library's
covariance, kappa0 = nu0 - 4 = ``prior_cycles`` (the library counts as that many cycles).
One measured cycle x updates it (Murphy, "Conjugate Bayesian analysis of the Gaussian
distribution", eqs. 251-254):

    kappa' = kappa + 1,  mu' = (kappa mu + x) / kappa',  nu' = nu + 1,
    Psi' = Psi + kappa / kappa' (x - mu)(x - mu)^T.

Forgetting: before each update the evidence is discounted by ``forgetting`` (kappa, nu - 4 and
Psi scaled by it), so the estimate remembers about 1 / (1 - forgetting) cycles and follows a
change of substrate. The planner uses the posterior predictive (mean mu, covariance
Psi (kappa + 1) / (kappa (nu - 2))): the motion's spread plus the remaining doubt about its mean.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from terresoro.gaitlib import GaitLibrary

D = 3
GATE_D2 = 25.0     # a "cycle" 5 sigma off the current estimate is a localizer glitch, not a twist
# ... unless the model is what is wrong: this many gated cycles of a gait in a row that agree
# with each other better than with the estimate (a glitch corrupts the two twists on either
# side of the bad pose, in opposite directions; a wrong prior shifts every cycle the same way)
# re-seed the estimate from them (GaitEstimator.update).
RESEED_CYCLES = 3


@dataclass
class _NIW:
    mu: np.ndarray
    kappa: float
    nu: float
    psi: np.ndarray
    n: int = 0          # cycles learned from
    rejected: int = 0
    gated: list = None  # the gated twists since the last accepted one
    reseeded: int = 0

    def predictive_cov(self) -> np.ndarray:
        return self.psi * (self.kappa + 1.0) / (self.kappa * (self.nu - D + 1.0))

    def mean_cov(self) -> np.ndarray:
        """The posterior spread of the mean itself (the scale of its Student-t marginal)."""
        return self.psi / (self.kappa * (self.nu - D + 1.0))


class GaitEstimator:
    """Per-gait NIW estimates seeded by a library; ``library()`` gives the updated library."""

    def __init__(self, library: GaitLibrary, prior_cycles: float = 5.0, forgetting: float = 0.98,
                 default_cov=None):
        if not prior_cycles > 0:
            raise ValueError(f"prior_cycles must be > 0, got {prior_cycles!r}")
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        self.base = library
        self.forgetting = float(forgetting)
        self.post: dict[str, _NIW] = {}
        for g in library.gaits:
            cov = g.covariance if g.covariance is not None else (
                default_cov if default_cov is not None else np.diag([0.1, 0.1, 4.0]))
            nu = prior_cycles + D + 1.0
            self.post[g.name] = _NIW(np.array([g.dx_cm, g.dy_cm, g.dtheta_deg], float),
                                     float(prior_cycles), nu, np.asarray(cov, float) * (nu - D - 1.0))

    def update(self, gait: str, twist) -> bool:
        """Learn from one measured cycle of ``gait`` (dx_cm, dy_cm, dtheta_deg); False when the
        cycle is gated out as an outlier."""
        p = self.post[gait]
        x = np.asarray(twist, dtype=float)
        e = x - p.mu
        cov = p.predictive_cov()
        if float(e @ np.linalg.solve(cov, e)) > GATE_D2:
            p.rejected += 1
            p.gated = (p.gated or [])[-(RESEED_CYCLES - 1):] + [x]
            if len(p.gated) == RESEED_CYCLES:
                return self._reseed(p, cov)
            return False
        p.gated = None
        lam = self.forgetting
        p.kappa *= lam
        p.nu = D + 1.0 + lam * (p.nu - D - 1.0)
        p.psi = p.psi * lam
        k1 = p.kappa + 1.0
        p.psi = p.psi + (p.kappa / k1) * np.outer(e, e)
        p.mu = (p.kappa * p.mu + x) / k1
        p.kappa, p.nu, p.n = k1, p.nu + 1.0, p.n + 1
        return True

    @staticmethod
    def _reseed(p: _NIW, cov) -> bool:
        """Gated cycles in a row that agree: the estimate (the library, at first) is wrong, not
        the localizer. Start again from them: their mean, counted as that many cycles, and
        the estimate's spread widened by theirs. False (and keep waiting) when they scatter."""
        xs = np.array(p.gated)
        m = xs.mean(axis=0)
        inv = np.linalg.inv(cov)
        spread = max(float((x - m) @ inv @ (x - m)) for x in xs)
        if not spread < float((m - p.mu) @ inv @ (m - p.mu)):
            return False
        k = float(len(xs))
        new_cov = cov + np.cov(xs.T, ddof=1)
        p.mu, p.kappa, p.nu = m, k, k + D + 1.0
        p.psi = new_cov * (p.nu - D - 1.0)
        p.n += len(xs)
        p.reseeded += 1
        p.gated = None
        return True

    def mean(self, gait: str) -> np.ndarray:
        return self.post[gait].mu.copy()

    def cov(self, gait: str) -> np.ndarray:
        return self.post[gait].predictive_cov()

    def differs(self, gait: str) -> float:
        """How far the base library's mean motion of ``gait`` lies from the estimate, in the
        estimate's own doubt about its mean: a squared Mahalanobis distance (chi-square, 3 dof,
        when the base is right)."""
        p = self.post[gait]
        g = self.base[gait]
        e = np.array([g.dx_cm, g.dy_cm, g.dtheta_deg], float) - p.mu
        return float(e @ np.linalg.solve(p.mean_cov(), e))

    def library(self, evidence_d2: float | None = None) -> GaitLibrary:
        """The library with the estimated motions and covariances (same gaits, states, hash).

        ``evidence_d2``: only gaits whose base mean the estimate rules out (``differs`` above
        it) take the estimate; the others keep the base's motion and covariance. A library
        measured over hundreds of cycles is then not replaced by the mean of the last few
        dozen, which carries their noise, when those cycles agree with it."""
        gaits = []
        for g in self.base.gaits:
            p = self.post[g.name]
            if p.n == 0 or (evidence_d2 is not None and not self.differs(g.name) > evidence_d2):
                gaits.append(g)
                continue
            dx, dy, dth = (float(v) for v in p.mu)
            gaits.append(replace(g, dx_cm=round(dx, 4), dy_cm=round(dy, 4), dtheta_deg=round(dth, 3),
                                 covariance=np.round(p.predictive_cov(), 6)))
        learned = {n: p.n for n, p in self.post.items() if p.n}
        note = (f" Learned online (terresoro.plan.gait_estimate, forgetting {self.forgetting}):"
                f" cycles per gait {learned}.") if learned else ""
        return replace(self.base, gaits=tuple(gaits), provenance=self.base.provenance + note)

    def snapshot(self, gait: str) -> dict:
        """The estimate of one gait, for the run log."""
        p = self.post[gait]
        return {"gait": gait, "mean": [round(float(v), 4) for v in p.mu],
                "cov": np.round(p.predictive_cov(), 5).tolist(), "cycles": p.n,
                "rejected": p.rejected, "reseeded": p.reseeded}
