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

import math
from dataclasses import dataclass, replace

import numpy as np

from terresoro import se2
from terresoro.gaitlib import EntryMotion, GaitLibrary, Transition

from .spread import compose_cov, to_rad, to_rad_cov

D = 3
# A twist this far off the current estimate (squared Mahalanobis distance, 5 sigma, under
# GaitEstimator._gate_cov) is held before it is learned: it may be a localizer glitch
# (GaitEstimator.update).
GATE_D2 = 25.0
# Held twists in a row are judged together at most this many at a time; that many held twists
# of one gait in a row that agree with each other better than with the estimate re-seed it.
RUN_CYCLES = 3
# The spread (cm^2, cm^2, deg^2) assumed for a gait whose library gives none (sd about 0.3 cm
# and 2 deg a cycle), and added to a singular one.
UNKNOWN_COV = np.diag([0.1, 0.1, 4.0])


@dataclass
class _NIW:
    mu: np.ndarray
    kappa: float
    nu: float
    psi: np.ndarray
    n: int = 0          # cycles learned from
    rejected: int = 0   # cycles dropped as a localizer glitch
    cov0: np.ndarray | None = None    # the prior's (library's) covariance: noise_scale's unit
    reseeded: int = 0
    prior_w: float = 0.0    # the prior's remaining weight in psi, in cycles (cov0 * prior_w)

    def predictive_cov(self, prior_scale: float = 1.0) -> np.ndarray:
        """The posterior predictive covariance; ``prior_scale``: as if the prior's covariance
        had been the library's times that (the prior's share of psi scaled, the rest as
        learned)."""
        psi = self.psi
        if prior_scale != 1.0 and self.cov0 is not None:
            psi = psi + (prior_scale - 1.0) * self.prior_w * self.cov0
        return psi * (self.kappa + 1.0) / (self.kappa * (self.nu - D + 1.0))

    def mean_cov(self) -> np.ndarray:
        """The posterior spread of the mean itself (the scale of its Student-t marginal)."""
        return self.psi / (self.kappa * (self.nu - D + 1.0))


def _mean_d2(p: _NIW, mean) -> float:
    """How far ``mean`` lies from the estimate's, in the estimate's doubt about its own mean:
    a squared Mahalanobis distance."""
    e = np.asarray(mean, dtype=float) - p.mu
    return float(e @ np.linalg.solve(p.mean_cov(), e))


def _wider(cov, base) -> bool:
    """Whether ``cov`` spreads wider than ``base`` (None: unknown) along some direction."""
    if base is None:
        return True
    return float(np.linalg.eigvalsh(np.asarray(cov) - np.asarray(base, dtype=float))[-1]) > 0.0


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
        self.held: list[tuple[str, np.ndarray]] = []   # twists past the gate, in a row, not judged yet
        # (gait, from_state) -> the estimate of that gait's first cycle entered from another
        # state (a switch, Gait.cycle_from), made on its first such cycle
        self.entry_post: dict[tuple[str, int], _NIW] = {}
        # (gait, j) -> the estimate of the j-th transition of that gait's own cycle
        # (Gait.transitions), for gaits whose library gives them, made on its first measurement
        self.transition_post: dict[tuple[str, int], _NIW] = {}
        self._prior_cycles = float(prior_cycles)
        self._unknown = None if default_cov is None else np.asarray(default_cov, dtype=float)
        # the robot's noise against the library's, pooled over every cycle learned (noise_scale)
        self._scale_sum, self._scale_n = 0.0, 0.0
        for g in library.gaits:
            self.post[g.name] = self._prior((g.dx_cm, g.dy_cm, g.dtheta_deg), g.covariance)

    def _prior(self, mean, cov) -> _NIW:
        """The NIW prior of a library motion (mean over cm, cm, deg; covariance or None)."""
        unknown = UNKNOWN_COV if self._unknown is None else self._unknown
        cov = unknown if cov is None else np.asarray(cov, dtype=float)
        if not np.linalg.eigvalsh(cov).min() > 0.0:
            # A library may hold a singular covariance (gaitlib: a few cycles' estimate, or a
            # noiseless model's zero): as a prior it would make every predictive spread
            # singular (plan-and-send ended "Singular matrix" at the first cycle learned). Its
            # null directions are taken as unknown.
            cov = cov + unknown
        nu = self._prior_cycles + D + 1.0
        cov = np.asarray(cov, float)
        return _NIW(np.array(mean, float), self._prior_cycles, nu, cov * (nu - D - 1.0), cov0=cov,
                    prior_w=nu - D - 1.0)

    def update_entry(self, gait: str, from_state: int, twist) -> None:
        """Learn from one measured first cycle of ``gait`` entered from ``from_state`` (a switch:
        its first transition is not the gait's own, so it moves otherwise). Its prior is the
        library's entry motion, or the gait's own cycle where the library has none. No gate:
        these cycles are few, and dropping the tails of few censors them most."""
        key = (gait, int(from_state))
        if key not in self.entry_post:
            g = self.base[gait]
            motion, cov = g.cycle_from(from_state, learned=True)
            self.entry_post[key] = self._prior((motion[0], motion[1], math.degrees(motion[2])), cov)
        self._learn(self.entry_post[key], np.asarray(twist, dtype=float))

    def update_transition(self, gait: str, j: int, twist) -> None:
        """Learn from one measured transition of ``gait``'s own cycle, into its ``j``-th state
        (Gait.transitions; nothing for a gait without them). Its prior is the library's. No
        gate, as for the switch cycles: a glitch of the localizer widens a transition's spread,
        which prices touches inside a cycle higher, not lower."""
        g = self.base[gait]
        if not g.transitions:
            return
        key = (gait, int(j))
        if key not in self.transition_post:
            t = g.transitions[j]
            self.transition_post[key] = self._prior((t.dx_cm, t.dy_cm, t.dtheta_deg), t.covariance)
        # not pooled: a transition is measured between two poses taken mid-cycle, so the
        # localizer's noise is a larger share of it than of a cycle (the sim library's
        # transitions have sd 0.01-0.3 cm), and pooled it took the noise scale, and with it
        # every spread steering plans with, up many-fold
        self._learn(self.transition_post[key], np.asarray(twist, dtype=float), pooled=False)

    def update(self, gait: str, twist, follows: bool = True) -> bool:
        """Learn from one measured cycle of ``gait`` (dx_cm, dy_cm, dtheta_deg); ``follows``:
        it began at the pose fix the last cycle given ended at. True when it was learned now,
        False when it is held (or dropped with a glitch).

        A twist past the gate is held, not learned at once. A bad pose fix e corrupts the two
        twists that share it, t1 (+) e and e^-1 (+) t2, and their composition is exactly the
        true t1 (+) t2. So held twists in a row (at most RUN_CYCLES), with the normal one after
        them, are dropped when their composition is likely under the composed estimates (a
        glitch), and learned otherwise. Why: dropping every twist past the gate censored the
        estimate's own tails. On the exp2 truth (T1's heading sd 12 deg a cycle) an estimate
        re-seeded from three strongly negative turns went on to drop the positive ones (9 of
        its 18 cycles, world1 seed 103), and settled at -9.6 deg against the truth's +3.0."""
        x = np.asarray(twist, dtype=float)
        if not follows:
            self._resolve(None)
        e = x - self.post[gait].mu
        if float(e @ np.linalg.solve(self._gate_cov(self.post[gait]), e)) > GATE_D2:
            self.held.append((gait, x))
            return len(self.held) == RUN_CYCLES and self._resolve(None) == "learned"
        if self.held and self._resolve((gait, x)) == "dropped with it":
            return False
        self._learn(self.post[gait], x)
        return True

    def _resolve(self, after) -> str:
        """Judge the held twists, with ``after`` (gait, twist), the normal one that ended them,
        if any: "dropped" as a glitch ("dropped with it": ``after`` too), or "learned"."""
        run, self.held = self.held, []
        if not run:
            return "learned"
        if self._likely(run):
            self._drop(run)
            return "dropped"
        if after is not None and self._likely(run + [after]):
            self._drop(run + [after])
            return "dropped with it"
        if len(run) == RUN_CYCLES and len({g for g, _ in run}) == 1:
            if self._reseed(self.post[run[0][0]], [x for _, x in run]):
                return "learned"
        for g, x in run:
            self._learn(self.post[g], x)
        return "learned"

    def _gate_cov(self, p: _NIW) -> np.ndarray:
        """The spread a measured twist is judged by at the gate: the estimate's predictive
        covariance, times the pooled noise scale where the robot has shown itself noisier than
        its library (``noise_scale`` above 1). Why: a gait run a few times is still believed
        its library's spread, and on a robot that is noisier in every gait its ordinary cycles
        fell past the gate and were dropped as glitches with the next gait's cycle: on the exp2
        truth (noise scale 22) 9 of R's 19 cycles, and R stayed the sim library's estimate
        (mismatch_exp2 seed 109, first run, which ended "no progress")."""
        return p.predictive_cov() * max(1.0, self.noise_scale())

    def _likely(self, run) -> bool:
        """Whether the composition of consecutive twists [(gait, twist)] is within the gate of
        the composition of those gaits' estimates (SE(2), first-order spread)."""
        pose, mean, cov = np.zeros(3), np.zeros(3), np.zeros((3, 3))
        for g, x in run:
            pose = se2.compose(pose, to_rad(x))
            p = self.post[g]
            mean, cov = compose_cov(mean, cov, to_rad(p.mu), to_rad_cov(self._gate_cov(p)))
        e = pose - mean
        e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
        return float(e @ np.linalg.solve(cov, e)) <= GATE_D2

    def _drop(self, run) -> None:
        for g, _ in run:
            self.post[g].rejected += 1

    def _learn(self, p: _NIW, x, pooled: bool = True) -> None:
        """One conjugate update, after forgetting (the module's docstring); the cycle counts
        towards the pooled noise scale too (``pooled``)."""
        e = x - p.mu
        lam = self.forgetting
        if pooled and p.cov0 is not None:
            d2 = float(e @ np.linalg.solve(p.cov0 * (1.0 + 1.0 / p.kappa), e))
            self._scale_sum = lam * self._scale_sum + d2 / D
            self._scale_n = lam * self._scale_n + 1.0
        p.kappa *= lam
        p.nu = D + 1.0 + lam * (p.nu - D - 1.0)
        p.psi = p.psi * lam
        p.prior_w *= lam
        k1 = p.kappa + 1.0
        p.psi = p.psi + (p.kappa / k1) * np.outer(e, e)
        p.mu = (p.kappa * p.mu + x) / k1
        p.kappa, p.nu, p.n = k1, p.nu + 1.0, p.n + 1

    @staticmethod
    def _reseed(p: _NIW, xs) -> bool:
        """Held cycles of one gait in a row that agree: the estimate (the library, at first) is
        wrong, not the localizer. Start again from them: their mean, counted as that many
        cycles, and the estimate's spread widened by theirs. False when they scatter."""
        xs = np.asarray(xs, dtype=float)
        cov = p.predictive_cov()
        m = xs.mean(axis=0)
        inv = np.linalg.inv(cov)
        spread = max(float((x - m) @ inv @ (x - m)) for x in xs)
        if not spread < float((m - p.mu) @ inv @ (m - p.mu)):
            return False
        k = float(len(xs))
        new_cov = cov + np.cov(xs.T, ddof=1)
        # the prior's share of the predictive (cov) carried into the new psi (approximately)
        p.prior_w *= k * (p.kappa + 1.0) / (p.kappa * (p.nu - D + 1.0))
        p.mu, p.kappa, p.nu = m, k, k + D + 1.0
        p.psi = new_cov * (p.nu - D - 1.0)
        p.n += len(xs)
        p.reseeded += 1
        return True

    def noise_scale(self) -> float:
        """The variance ratio of the robot's cycles to the library's covariances, pooled over
        every gait and switch cycle learned (each cycle's squared Mahalanobis distance from
        its estimate's mean under the library's covariance, over 3; the library counts as
        ``prior_cycles`` cycles at 1, and the same forgetting). Why: the robot's noise is
        mostly its own and its substrate's, not a gait's, and a gait run a few times is
        known only by its library's spread: on the exp2 truth a minute into the run, T2 (no
        cycle learned yet) was still believed the sim library's sd, about a third of the
        truth's, while the robot was steered beside the left border, which it touched a few
        cycles on (mismatch_exp2 seed 101, 63-69 s)."""
        return (self._prior_cycles + self._scale_sum) / (self._prior_cycles + self._scale_n)

    def mean(self, gait: str) -> np.ndarray:
        return self.post[gait].mu.copy()

    def cov(self, gait: str) -> np.ndarray:
        return self.post[gait].predictive_cov()

    def differs(self, gait: str) -> float:
        """How far the base library's mean motion of ``gait`` lies from the estimate, in the
        estimate's own doubt about its mean: a squared Mahalanobis distance (chi-square, 3 dof,
        when the base is right)."""
        g = self.base[gait]
        return _mean_d2(self.post[gait], (g.dx_cm, g.dy_cm, g.dtheta_deg))

    def library(self, evidence_d2: float | None = None, learned_spread: bool = False,
                learned_apart: bool = False) -> GaitLibrary:
        """The library with the estimated motions and covariances (same gaits, states, hash).

        ``evidence_d2``: only gaits whose base mean the estimate rules out (``differs`` above
        it) take the estimate; the others keep the base's motion and covariance. A library
        measured over hundreds of cycles is then not replaced by the mean of the last few
        dozen, which carries their noise, when those cycles agree with it.
        ``learned_spread`` (the steering's library): those others still take the spread the
        robot has shown about the base's mean, when it is wider than the base's: the learned
        covariance plus the estimate's distance from that mean, d d^T (the error of keeping the
        base's mean as the estimate sees it); and the switch cycles learned (``update_entry``;
        a library's own ``learned_entries``, a run before's) replace the library's entry motions
        by the same rule. Why: steering switches gaits often, and the exp2 truth's R entered
        from state 0 moved 3 cm off the sim library's entry motion, cycle after cycle, into the
        border (world1 seed 104, second run).
        ``learned_spread`` and ``learned_apart`` without ``evidence_d2`` is what ``--learn-out``
        writes for the next run: every motion's estimate, each spread with its prior's share at
        the pooled noise scale and a motion not run yet at its library spread times that scale,
        so a motion seen a few times is not written as narrow as the library it was learned
        from; the switch cycles learned kept apart as ``learned_entries`` (the steering's in the
        next run too) and the library's entry motions as they were (the plans'). Why: with the
        plain posterior and the library's entry motions, mismatch_exp2's second runs (seeds
        100-119) took 1.42 times their prediction, with these 1.15; with the learned switch
        cycles written as entry motions, which the plans then took, the reference library's
        second runs (mismatch_ref) lost their gain on the first (docs/closed-loop.md,
        thirteenth session)."""
        gaits = []
        scale = max(1.0, self.noise_scale()) if learned_spread else 1.0
        for g in self.base.gaits:
            took = self._take(self.post[g.name], (g.dx_cm, g.dy_cm, g.dtheta_deg), g.covariance,
                              evidence_d2, learned_spread, scale)
            if took is not None:
                mean, cov = took
                g = replace(g, covariance=cov) if mean is None else replace(
                    g, dx_cm=round(float(mean[0]), 4), dy_cm=round(float(mean[1]), 4),
                    dtheta_deg=round(float(mean[2]), 3), covariance=cov)
            entries = self._entries(g, evidence_d2, scale) if learned_spread else {}
            if learned_apart:
                if entries:
                    g = replace(g, learned_entries={**g.learned_entries, **entries})
            elif learned_spread and (entries or g.learned_entries):
                g = replace(g, entries={**g.entries, **g.learned_entries, **entries})
            if learned_spread and g.transitions:
                g = replace(g, transitions=self._transitions(g))
            gaits.append(g)     # the base's own object where nothing was taken
        learned = {n: p.n for n, p in self.post.items() if p.n}
        note = (f" Learned online (terresoro.plan.gait_estimate, forgetting {self.forgetting}):"
                f" cycles per gait {learned}.") if learned else ""
        return replace(self.base, gaits=tuple(gaits), provenance=self.base.provenance + note)

    def _transitions(self, g) -> tuple:
        """Gait ``g``'s transitions as learned: each one's estimate where it has been measured,
        the library's where not; their spreads as they are, not at the pooled noise scale as
        the cycles' (``library``'s ``learned_spread``). Why: a transition is measured from a
        gait's first cycle on, and at the scale of the exp2 robot's first cycles (20-35 against
        the sim library) the library's transitions spread 5-6 times wider, their touches priced
        near every wall: mismatch_exp2 seed 113's first run hovered near the start and ended
        "no progress" at 107.6 cm; with the spreads as they are it walked on."""
        out = []
        for j, t in enumerate(g.transitions):
            p = self.transition_post.get((g.name, j))
            if p is None:
                out.append(t)
                continue
            mean, cov = p.mu, np.round(p.predictive_cov(), 6)
            out.append(Transition(t.to_state, round(float(mean[0]), 4), round(float(mean[1]), 4),
                                  round(float(mean[2]), 3), cov))
        return tuple(out)

    def _entries(self, g, evidence_d2, scale: float = 1.0) -> dict:
        """The learned switch cycles of gait ``g`` as EntryMotions (``library``'s rule)."""
        out = {}
        for (name, state), p in self.entry_post.items():
            if name != g.name or not p.n:
                continue
            motion, cov = g.cycle_from(state, learned=True)
            base = np.array([motion[0], motion[1], math.degrees(motion[2])])
            took = self._take(p, base, cov, evidence_d2, True, scale)
            if took is None:
                continue
            mean, cov = took
            mean = base if mean is None else mean
            out[state] = EntryMotion(state, round(float(mean[0]), 4), round(float(mean[1]), 4),
                                     round(float(mean[2]), 3), cov, cycles=p.n)
        return out

    @staticmethod
    def _take(p: _NIW, base_mean, base_cov, evidence_d2, learned_spread, scale: float = 1.0):
        """What ``library`` takes of one motion's estimate, as (mean, covariance): the
        estimate's mean and spread where it rules the base's mean out at ``evidence_d2``
        (always, when that is None); with ``learned_spread``, (None, the spread shown about the
        base's mean) when wider than the base's, and for a motion with no cycle learned yet
        (None, the base's spread times ``scale``, the pooled noise scale) when that is above
        1; None: the base as it is. With ``learned_spread`` the spreads learned are the
        predictive's with the prior's share taken at the library's spread times ``scale``
        (above 1): an estimate of a few cycles is mostly its prior, and the library's spread
        is the robot's only as the pooled scale says. Why: with the value's kernels made
        faithful to the gaits (steer_value._consistent), first runs of mismatch_exp2 touched
        on 7 of the first 15 seeds; seed 100's touched the left border at 218 s on an R
        cycle entered from T3, R learned from 6 cycles and believed sd 0.71 and 0.55 cm
        against the truth's 1.03 and 1.04."""
        if p.n == 0:
            if learned_spread and scale > 1.0 and base_cov is not None:
                return None, np.round(np.asarray(base_cov) * scale, 6)
            return None
        e = np.asarray(base_mean, dtype=float) - p.mu
        prior_scale = max(1.0, scale) if learned_spread else 1.0
        if evidence_d2 is None or _mean_d2(p, base_mean) > evidence_d2:
            return p.mu, np.round(p.predictive_cov(prior_scale), 6)
        if learned_spread:
            shown = p.predictive_cov(prior_scale) + np.outer(e, e)
            if _wider(shown, base_cov):
                return None, np.round(shown, 6)
        return None

    def snapshot(self, gait: str) -> dict:
        """The estimate of one gait, for the run log."""
        p = self.post[gait]
        return {"gait": gait, "mean": [round(float(v), 4) for v in p.mu],
                "cov": np.round(p.predictive_cov(), 5).tolist(), "cycles": p.n,
                "rejected": p.rejected, "reseeded": p.reseeded}
