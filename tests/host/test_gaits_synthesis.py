"""Gait synthesis (eq. (2)-(3)): simple cycles, constraints, optimality, lazy cuts, clear errors."""
import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from terresoro.gaitlib import load_library, parse_library
from terresoro.gaits.library import (DEFAULT_ROTATION, DEFAULT_TRANSLATION, compare_with_reference,
                                     objective_for_shift, synthesize_library)
from terresoro.gaits.synthesis import (Objective, SynthesisError, evaluate, limb_shift_between, permute_gait,
                                       shift_limbs, split_cycles, synthesize, synthesize_family)
from terresoro.primitives import N_EDGES, cycle_edges, learn, read_primitives

DATA = Path(__file__).resolve().parents[2] / "data" / "primitives"


@pytest.fixture(scope="module")
def ns():
    return learn(read_primitives(DATA / "terresoro-ns.csv"))


def assert_simple_cycle_meeting(model, obj, states):
    assert len(set(states)) == len(states) >= 2
    z = np.zeros(N_EDGES)
    z[cycle_edges(states)] = 1
    assert len(split_cycles(z)) == 1
    lin = model.mean[cycle_edges(states)].sum(axis=0)
    if obj.kind == "translation":
        assert abs(math.degrees(lin[2])) <= obj.eps + 1e-6
    else:
        assert np.all(np.abs(lin[:2]) <= obj.eps + 1e-6)
    assert obj.min_length <= len(states) <= obj.max_length


def all_simple_cycles(max_len):
    """Every simple cycle of the complete digraph on 16 states up to max_len, once each."""
    for n in range(2, max_len + 1):
        for combo in itertools.permutations(range(16), n):
            if combo[0] == min(combo):          # one rotation per cycle
                yield list(combo)


@pytest.mark.parametrize("obj", [
    Objective("translation", alpha=1, beta=1, gamma=0.05, eps=1.0, direction_deg=0, max_length=3),
    Objective("translation", alpha=1, beta=2, gamma=0.0, eps=0.5, direction_deg=135, max_length=3),
    Objective("rotation", alpha=1, beta=1, gamma=0.01, eps=0.5, ccw=True, max_length=3),
    Objective("rotation", alpha=1, beta=1, gamma=0.0, eps=0.3, ccw=False, max_length=3),
], ids=["T0", "T135", "Rccw", "Rcw"])
def test_synthesis_is_the_optimal_feasible_cycle_by_brute_force(ns, obj):
    res = synthesize(ns, obj)
    assert_simple_cycle_meeting(ns, obj, res.states)
    best = min((ev.cost for ev in (evaluate(ns, obj, c) for c in all_simple_cycles(3)) if ev.feasible))
    assert res.evaluation.cost == pytest.approx(best, abs=1e-7)


def test_multi_cycle_solutions_are_cut_lazily_until_one_cycle_is_left(ns):
    # With no length penalty the relaxed best is several disjoint cycles along +y.
    obj = Objective("translation", alpha=1, beta=1, gamma=0.0, eps=5.0, direction_deg=90)
    res = synthesize(ns, obj)
    assert res.cuts > 0 and res.solves >= 2
    assert all(len(cycles) > 1 for cycles in res.rejected)
    assert_simple_cycle_meeting(ns, obj, res.states)
    # the cut-off solutions were better (lower cost) than the single cycle, else no cut was needed
    from terresoro.gaits.synthesis import cost_vector
    c = cost_vector(ns, obj)
    for cycles in res.rejected:
        assert sum(c[cycle_edges(cy)].sum() for cy in cycles) <= res.evaluation.cost + 1e-9


def test_linear_cost_and_exact_motion_are_both_reported(ns):
    res = synthesize(ns, DEFAULT_ROTATION)
    ev = res.evaluation
    np.testing.assert_allclose(ev.exact_motion, ns.chain(ev.states))
    np.testing.assert_allclose(ev.linear_motion, ns.linear_sum(ev.states))
    # small-rotation approximation: same total rotation, translation differs once the cycle turns
    assert ev.exact_motion[2] == pytest.approx(ev.linear_motion[2])
    assert not np.allclose(ev.exact_motion[:2], ev.linear_motion[:2], atol=1e-3)


@pytest.mark.parametrize("obj, match", [
    (Objective("translation", eps=0.0, max_length=2), "infeasible"),
    (Objective("rotation", eps=0.0, max_length=2), "infeasible"),
])
def test_infeasible_request_gets_a_clear_error(ns, obj, match):
    with pytest.raises(SynthesisError, match=match) as info:
        synthesize(ns, obj)
    assert "--eps" in str(info.value) and "length 2..2" in str(info.value)


@pytest.mark.parametrize("kwargs, field", [
    ({"kind": "walk"}, "kind"), ({"kind": "rotation", "alpha": 0}, "alpha"),
    ({"kind": "rotation", "eps": -1}, "eps"), ({"kind": "rotation", "min_length": 1}, "min_length"),
    ({"kind": "rotation", "beta": float("nan")}, "beta"),
])
def test_bad_objectives_name_the_field(kwargs, field):
    with pytest.raises(SynthesisError, match=field):
        Objective(**kwargs)


def test_reference_translation_gaits_are_cyclic_limb_shifts_of_t1():
    ref = load_library()
    t1 = ref["T1"].states
    assert [limb_shift_between(t1, ref[n].states) for n in ("T1", "T2", "T3", "T4")] == [0, 1, 2, 3]
    assert shift_limbs(0b0010) == 0b0001 and shift_limbs(0b0001) == 0b1000   # limb i -> limb i+1
    assert limb_shift_between(t1, ref["R"].states) is None


def test_joint_family_keeps_every_shift_within_the_rotation_bound(ns):
    obj = DEFAULT_TRANSLATION
    fam = synthesize_family(ns, obj)
    for k in range(4):
        ok = objective_for_shift(obj, k)
        assert_simple_cycle_meeting(ns, ok, permute_gait(fam.states, k))
    # T1 alone is at least as good for T1, but its shifts may break the bound (the robot is asymmetric)
    alone = synthesize(ns, obj)
    assert alone.evaluation.cost <= evaluate(ns, obj, fam.states).cost + 1e-9


def test_synthesized_library_validates_and_beats_the_reference_on_measured_primitives(ns):
    out = synthesize_library(ns, source="terresoro-ns.csv")
    lib = parse_library(out.library.to_json())           # round trip through the validator
    assert lib.names() == ["R", "T1", "T2", "T3", "T4"]
    assert lib.hash == out.library.hash
    assert "PREDICTED" in lib.provenance
    for g in lib.gaits:
        assert g.period_s == pytest.approx(0.45 * len(g.states))
        np.testing.assert_allclose(g.motion, ns.chain(g.states), atol=1e-3)
    rows = compare_with_reference(ns, lib, load_library())
    assert [r.gait for r in rows] == ["R", "T1", "T2", "T3", "T4"]
    assert all(r.reference_feasible for r in rows)      # same constraints admit the authors' gaits
    assert all(r.at_least_as_good for r in rows)
    # the paper's way (T1 alone, then shifted) is at least as good for T1 by construction
    shifted = synthesize_library(ns, permutations="shift").library
    t1 = [r for r in compare_with_reference(ns, shifted, load_library()) if r.gait == "T1"][0]
    assert t1.synthesized_cost <= t1.reference_cost


@pytest.mark.parametrize("base", [replace(DEFAULT_TRANSLATION, max_length=3), replace(DEFAULT_ROTATION, max_length=3)],
                         ids=["T", "R"])
def test_best_rate_is_the_best_gain_per_transition_by_brute_force(ns, base):
    from terresoro.gaits.synthesis import synthesize_best_rate
    res = synthesize_best_rate(ns, base)
    assert_simple_cycle_meeting(ns, base, res.states)
    gain0 = replace(base, gamma=0.0)

    def per_transition(states):
        return -evaluate(ns, gain0, states).cost / len(states)
    best = max(per_transition(c) for c in all_simple_cycles(3) if evaluate(ns, base, c).feasible)
    assert per_transition(res.states) == pytest.approx(best, abs=1e-7)
    assert res.objective.gamma == pytest.approx(best, abs=1e-7)   # the length penalty is the best rate
