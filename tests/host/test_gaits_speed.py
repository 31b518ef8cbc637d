"""The default synthesis (fastest per second) against an exhaustive enumeration written here.

The judge is independent of gaits/speed.py and plan/gait_covariance.py: its own SE(2) composition
(complex numbers), its own per-cycle covariance (numerical Jacobian of the composed chain with
respect to each edge's motion), checked against a Monte Carlo over the measured trials. It
enumerates every simple cycle of up to MAX_ENUM states and applies the same objective and
constraints; the synthesizer must reach the same best speed.
"""
import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from terresoro.gaitlib import GaitLibrary, load_library
from terresoro.gaits.library import fastest_objectives, gait_from_states
from terresoro.gaits.speed import SpeedObjective, synthesize_fastest
from terresoro.gaits.synthesis import SynthesisError
from terresoro.primitives import PrimitivesTable, learn, read_primitives

DATA = Path(__file__).resolve().parents[2] / "data" / "primitives"
DATASETS = sorted(DATA.glob("*.csv"))
TAU_S = 0.450            # firmware/core/config.h TSR_TRANSITION_MS, read below
MAX_ENUM = 6


def test_the_host_transition_time_is_the_firmwares():
    import re
    from terresoro.primitives import TRANSITION_MS
    config = (Path(__file__).resolve().parents[2] / "firmware" / "core" / "config.h").read_text()
    fw = int(re.search(r"#define\s+TSR_TRANSITION_MS\s+(\d+)", config).group(1))
    assert TRANSITION_MS == fw == round(TAU_S * 1000)


# ---- the judge -----------------------------------------------------------------------------

def edge_of(f, t):
    return 15 * f + (t if t < f else t - 1)


def canonical_cycles(n):
    """Every simple cycle of n states once, written ending at its lowest state."""
    out = []
    for m in range(16):
        for p in itertools.permutations(range(m + 1, 16), n - 1):
            out.append(p + (m,))
    return np.array(out, dtype=int).reshape(-1, n)


def compose_cycles(mean, C):
    """Exact per-cycle motion (dx, dy, dtheta) of each row of C, with complex numbers."""
    n = C.shape[1]
    pos = np.zeros(len(C), dtype=complex)
    th = np.zeros(len(C))
    for i in range(n):
        e = np.array([edge_of(f, t) for f, t in zip(C[:, i], C[:, (i + 1) % n])]) if len(C) < 50 else \
            15 * C[:, i] + np.where(C[:, (i + 1) % n] < C[:, i], C[:, (i + 1) % n], C[:, (i + 1) % n] - 1)
        pos = pos + np.exp(1j * th) * (mean[e, 0] + 1j * mean[e, 1])
        th = th + mean[e, 2]
    return np.column_stack([pos.real, pos.imag, th])


def chain_of(motions):
    pos, th = 0j, 0.0
    for dx, dy, dth in motions:
        pos += np.exp(1j * th) * complex(dx, dy)
        th += dth
    return np.array([pos.real, pos.imag, th])


def cycle_cov(model, states):
    """First-order per-cycle covariance over (dx_cm, dy_cm, dtheta_deg): numerical Jacobians."""
    edges = [edge_of(states[i], states[(i + 1) % len(states)]) for i in range(len(states))]
    base = model.mean[edges].copy()
    cov = np.zeros((3, 3))
    h = 1e-6
    for k, e in enumerate(edges):
        J = np.zeros((3, 3))
        for j in range(3):
            up, dn = base.copy(), base.copy()
            up[k, j] += h
            dn[k, j] -= h
            J[:, j] = (chain_of(up) - chain_of(dn)) / (2 * h)
        cov += J @ model.cov[e] @ J.T
    D = np.diag([1.0, 1.0, 180.0 / math.pi])
    return D @ cov @ D


def judge_best(model, obj: SpeedObjective, max_len=MAX_ENUM):
    """(speed, states) of the best cycle of 2..max_len states meeting obj exactly, or None."""
    cands = []
    for n in range(max(2, obj.min_length), min(max_len, obj.max_length) + 1):
        C = canonical_cycles(n)
        m = compose_cycles(model.mean, C)
        T = n * TAU_S
        if obj.kind == "translation":
            speed = np.hypot(m[:, 0], m[:, 1]) / T
            head = np.degrees(np.arctan2(m[:, 1], m[:, 0]))
            off = (head - obj.heading_deg + 180) % 360 - 180
            ok = (np.degrees(np.abs(m[:, 2])) / T <= obj.max_drift_deg_s + 1e-9) & (np.abs(off) <= obj.sector_half_deg + 1e-9)
        else:
            speed = (1 if obj.ccw else -1) * np.degrees(m[:, 2]) / T
            ok = np.hypot(m[:, 0], m[:, 1]) / T <= obj.max_translation_cm_s + 1e-9
        for i in np.flatnonzero(ok):
            cands.append((speed[i], C[i].tolist()))
    cands.sort(key=lambda c: -c[0])
    for speed, states in cands:
        if obj.max_spread is None:
            return speed, states
        cov = cycle_cov(model, states)
        spread = cov[0, 0] + cov[1, 1] if obj.kind == "translation" else cov[2, 2]
        if spread <= obj.max_spread * (1 + 1e-9):
            return speed, states
    return None


def resampled(table: PrimitivesTable, seed: int) -> PrimitivesTable:
    """The trials of each edge drawn again with replacement (a set the project has not seen)."""
    rng = np.random.default_rng(seed)
    idx = np.concatenate([rng.choice(np.flatnonzero(table.edge == e), np.sum(table.edge == e)) for e in range(240)])
    return PrimitivesTable(table.trial[idx], table.edge[idx], table.motion[idx], source=f"resampled {seed}")


def random_table(seed: int) -> PrimitivesTable:
    """A random robot: per-edge means and noise of the measured robots' size, 5 trials."""
    rng = np.random.default_rng(seed)
    mean = np.column_stack([rng.normal(0, 0.35, 240), rng.normal(0, 0.35, 240), rng.normal(0, math.radians(2.5), 240)])
    sd = np.abs(rng.normal(0, 1, (240, 1))) * np.array([0.15, 0.15, math.radians(1.5)]) + 0.02
    trial, edge, motion = [], [], []
    for t in range(1, 6):
        trial += [t] * 240
        edge += list(range(240))
        motion.append(mean + sd * rng.standard_normal((240, 3)))
    return PrimitivesTable(np.array(trial), np.array(edge), np.vstack(motion), source=f"random {seed}")


@pytest.fixture(scope="module")
def reference():
    return load_library()


# Each (data set, gait) is synthesized once and shared by the tests below. HiGHS gets all the
# time it needs (no per-solve limit): the answer must not depend on how loaded the machine is.
_SYNTHESIZED = {}


def fastest(label, model, name, obj):
    key = (label, name, obj)
    if key not in _SYNTHESIZED:
        _SYNTHESIZED[key] = synthesize_fastest(model, obj, time_limit_s=1e6, per_solve_s=1e6)
    return _SYNTHESIZED[key]


_MODELS = {}


def cached_model(label, make):
    if label not in _MODELS:
        _MODELS[label] = make()
    return _MODELS[label]


def models():
    out = [(p.name, lambda p=p: learn(read_primitives(p))) for p in DATASETS]
    out += [("resampled-ns-1", lambda: learn(resampled(read_primitives(DATA / "terresoro-ns.csv"), 1)))]
    out += [("random-3", lambda: learn(random_table(3)))]
    return out


# ---- the judge is right ------------------------------------------------------------------

def test_judge_covariance_matches_a_monte_carlo_over_the_measured_trials():
    table = read_primitives(DATA / "terresoro-ns.csv")
    model = learn(table)
    rng = np.random.default_rng(0)
    for states in ([2, 14, 0], [15, 6, 4, 10, 13], [8, 13, 7]):
        edges = [edge_of(states[i], states[(i + 1) % len(states)]) for i in range(len(states))]
        trials = [table.motion[table.edge == e] for e in edges]
        draws = np.array([chain_of([t[rng.integers(len(t))] for t in trials]) for _ in range(20000)])
        draws[:, 2] = np.degrees(draws[:, 2])
        k = len(trials[0])
        mc = np.cov(draws, rowvar=False) * k / (k - 1)      # trials drawn uniformly: ddof=0 -> ddof=1
        fo = cycle_cov(model, states)
        assert fo[0, 0] + fo[1, 1] == pytest.approx(mc[0, 0] + mc[1, 1], rel=0.12)
        assert fo[2, 2] == pytest.approx(mc[2, 2], rel=0.08)


# ---- the synthesizer finds the judge's best --------------------------------------------

@pytest.mark.parametrize("label, make", models(), ids=[m[0] for m in models()])
def test_synthesizer_finds_the_best_cycle_of_up_to_6_states(label, make, reference):
    model = cached_model(label, make)
    objs = fastest_objectives(model, reference, max_length=MAX_ENUM)
    for name, obj in objs.items():
        judged = judge_best(model, obj)
        if judged is None:
            with pytest.raises(SynthesisError, match="infeasible"):
                fastest(label, model, name, obj)
            continue
        res = fastest(label, model, name, obj)
        assert res.evaluation.feasible, (label, name, res.evaluation.violations)
        assert res.evaluation.speed == pytest.approx(judged[0], rel=1e-9), (label, name, res.states, judged)
        assert res.band_exhausted and res.gap == 0.0


def test_without_a_spread_bound_the_synthesizer_still_finds_the_best(reference):
    model = learn(read_primitives(DATA / "terresoro-ns.csv"))
    for obj in (SpeedObjective("translation", heading_deg=45, max_drift_deg_s=5, max_length=4),
                SpeedObjective("rotation", ccw=False, max_translation_cm_s=0.3, max_length=4)):
        judged = judge_best(model, obj, max_len=4)
        res = synthesize_fastest(model, obj, time_limit_s=1e6, per_solve_s=1e6)
        assert res.evaluation.speed == pytest.approx(judged[0], rel=1e-9)


# ---- acceptance: >= 1.5x the authors' gaits, spread no larger -----------------------------

def reference_speed(model, g, k=None):
    m = chain_of([model.mean[edge_of(g.states[i], g.states[(i + 1) % len(g.states)])] for i in range(len(g.states))])
    T = len(g.states) * TAU_S
    if g.kind == "rotation":
        return math.degrees(m[2]) / T
    a = math.radians(90 * k)
    return (m[0] * math.cos(a) + m[1] * math.sin(a)) / T


@pytest.mark.parametrize("label, make", models()[:-1] + [
    ("resampled-exp2-2", lambda: learn(resampled(read_primitives(DATA / "terresoro-exp2.csv"), 2))),
    ("resampled-ns-4", lambda: learn(resampled(read_primitives(DATA / "terresoro-ns.csv"), 4)))],
    ids=lambda v: v if isinstance(v, str) else "")
def test_default_gaits_are_at_least_1_5x_the_reference_with_no_more_spread(label, make, reference):
    model = cached_model(label, make)
    # Cycles of up to 6 states suffice here; the default (16) can only be as fast or faster.
    objs = fastest_objectives(model, reference, max_length=MAX_ENUM)
    lib = GaitLibrary("t", 450, tuple(gait_from_states(n, o.kind, fastest(label, model, n, o).states, model)
                                      for n, o in objs.items()))
    ref_t = max(reference_speed(model, reference[f"T{k + 1}"], k) for k in range(4))
    ref_r = reference_speed(model, reference["R"])
    ours_t = max(np.hypot(g.dx_cm, g.dy_cm) / g.period_s for g in lib.by_kind("translation"))
    ours_r = lib["R"].dtheta_deg / lib["R"].period_s
    assert ours_t >= 1.5 * ref_t, (label, ours_t, ref_t)
    assert ours_r >= 1.5 * ref_r, (label, ours_r, ref_r)
    for g in lib.gaits:        # per-cycle spread no larger than the reference gait's of the same name
        ours, theirs = cycle_cov(model, list(g.states)), cycle_cov(model, list(reference[g.name].states))
        if g.kind == "translation":
            assert ours[0, 0] + ours[1, 1] <= theirs[0, 0] + theirs[1, 1] * (1 + 1e-6), (label, g.name)
        else:
            assert ours[2, 2] <= theirs[2, 2] * (1 + 1e-6), (label, g.name)
    assert len({tuple(g.states) for g in lib.gaits}) == 5


def test_bad_speed_objectives_name_the_field():
    for kwargs, field in (({"kind": "walk"}, "kind"), ({"kind": "rotation", "max_spread": -1}, "max_spread"),
                          ({"kind": "translation", "max_drift_deg_s": float("nan")}, "max_drift_deg_s"),
                          ({"kind": "translation", "sector_half_deg": 0}, "sector_half_deg"),
                          ({"kind": "rotation", "max_length": 17}, "max_length")):
        with pytest.raises(SynthesisError, match=field):
            SpeedObjective(**kwargs)


def test_long_cycles_report_their_gap_when_highs_stops_at_its_limit():
    # A branch-and-bound node limit (deterministic, unlike a time limit) stands in for the
    # per-solve time limit of a long search: lengths HiGHS does not finish are reported with a gap.
    model = learn(read_primitives(DATA / "terresoro-ns.csv"))
    obj = SpeedObjective("translation", heading_deg=0, max_length=10)
    res = synthesize_fastest(model, obj, time_limit_s=1e6, per_solve_s=1e6, node_limit=1)
    assert res.unproven_lengths and res.gap > 0 and not res.band_exhausted
    proven = synthesize_fastest(model, replace(obj, max_length=3), time_limit_s=1e6, per_solve_s=1e6)
    assert proven.gap == 0.0 and proven.band_exhausted and not proven.unproven_lengths
