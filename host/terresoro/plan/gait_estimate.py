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

A gait's first cycle after a switch (entered from another state than its own last one) is
another motion (gaitlib.Gait.entries): it is learned as an estimate of its own per (gait,
from-state), with the library's entry motion as prior, or the gait's own cycle where the
library has none (the reference library: then the first run learns what its switches do and
``library()`` carries it as ``entry_motions`` into the next).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from terresoro.gaitlib import EntryMotion, GaitLibrary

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
        self.prior_cycles = float(prior_cycles)
        self.default_cov = default_cov if default_cov is not None else np.diag([0.1, 0.1, 4.0])
        self.post: dict[str, _NIW] = {}
        self.entry_post: dict[tuple[str, int], _NIW] = {}     # (gait, from_state): first cycles
        for g in library.gaits:
            self.post[g.name] = self._prior(g.dx_cm, g.dy_cm, g.dtheta_deg, g.covariance)

    def _prior(self, dx, dy, dth, cov) -> _NIW:
        cov = cov if cov is not None else self.default_cov
        nu = self.prior_cycles + D + 1.0
        return _NIW(np.array([dx, dy, dth], float), self.prior_cycles, nu,
                    np.asarray(cov, float) * (nu - D - 1.0))

    def _post_of(self, gait: str, from_state: int | None) -> _NIW:
        g = self.base[gait]
        if from_state is None or from_state == g.states[-1]:
            return self.post[gait]
        key = (gait, int(from_state))
        if key not in self.entry_post:
            e = g.entries.get(int(from_state))
            self.entry_post[key] = (self._prior(e.dx_cm, e.dy_cm, e.dtheta_deg, e.covariance) if e
                                    else self._prior(g.dx_cm, g.dy_cm, g.dtheta_deg, g.covariance))
        return self.entry_post[key]

    def update(self, gait: str, twist, from_state: int | None = None) -> bool:
        """Learn from one measured cycle of ``gait`` (dx_cm, dy_cm, dtheta_deg) entered from
        ``from_state`` (None or the gait's own last state: its own cycle; else a first cycle
        after a switch); False when the cycle is gated out as an outlier."""
        p = self._post_of(gait, from_state)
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

    def library(self) -> GaitLibrary:
        """The library with the estimated motions and covariances (same gaits, states, hash),
        first cycles after a switch included (``entries``)."""
        gaits = []
        for g in self.base.gaits:
            p = self.post[g.name]
            entries = dict(g.entries)
            for (name, frm), e in self.entry_post.items():
                if name == g.name and e.n:
                    old = g.entries.get(frm)
                    entries[frm] = EntryMotion(frm, *(round(float(v), 4) for v in e.mu[:2]),
                                               round(float(e.mu[2]), 3), np.round(e.predictive_cov(), 6),
                                               (old.cycles if old else 0) + e.n)
            if p.n == 0:
                gaits.append(replace(g, entries=entries))
                continue
            dx, dy, dth = (float(v) for v in p.mu)
            gaits.append(replace(g, dx_cm=round(dx, 4), dy_cm=round(dy, 4), dtheta_deg=round(dth, 3),
                                 covariance=np.round(p.predictive_cov(), 6), entries=entries))
        learned = {n: p.n for n, p in self.post.items() if p.n}
        learned.update({f"{n} from {s}": p.n for (n, s), p in self.entry_post.items() if p.n})
        note = (f" Learned online (terresoro.plan.gait_estimate, forgetting {self.forgetting}):"
                f" cycles per gait {learned}.") if learned else ""
        return replace(self.base, gaits=tuple(gaits), provenance=self.base.provenance + note)

    def snapshot(self, gait: str, from_state: int | None = None) -> dict:
        """The estimate of one gait (its first cycle from ``from_state``), for the run log."""
        p = self._post_of(gait, from_state)
        return {"gait": gait, "from_state": from_state, "mean": [round(float(v), 4) for v in p.mu],
                "cov": np.round(p.predictive_cov(), 5).tolist(), "cycles": p.n,
                "rejected": p.rejected, "reseeded": p.reseeded}
