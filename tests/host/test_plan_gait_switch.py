"""A gait's first cycle after a switch: measured, carried by the library, predicted by plans.

A gait cycle entered from another state than the gait's own last one starts with another edge
(R after a translation, which ends released in state 0, starts 0 -> 15 instead of 13 -> 15).
The judge is the simulator's truth model (the measured primitives' mean edge motions, chained
exactly): what the robot does on average, independent of the library and the planner.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from terresoro import se2
from terresoro.gaitlib import GaitLibraryError, load_library, parse_library
from terresoro.gaits.characterize import ModelRunner, characterize_entries, characterize_library
from terresoro.plan import Planner, load_world
from terresoro.primitives import EdgeModel
from terresoro.sim.motion import TruthModel

REPO = Path(__file__).resolve().parents[2]
SIM = load_library(REPO / "gaits" / "sim.json")
TRUTH = TruthModel().model           # data/primitives/terresoro-ns.csv, the simulator's default


def truth_cycle(states, from_state):
    """Mean motion of one cycle of ``states`` entered from ``from_state`` (x, y cm, theta rad)."""
    return TRUTH.chain([from_state] + list(states), closed=False)


def close(a, b, cm=0.15, deg=1.0):
    return (math.hypot(a[0] - b[0], a[1] - b[1]) < cm
            and abs(math.degrees(se2.wrap_angle(a[2] - b[2]))) < deg)


def test_entry_motions_round_trip_and_bad_fields_are_named():
    doc = SIM.to_json()
    again = parse_library(json.loads(json.dumps(doc)))
    assert {g.name: sorted(g.entries) for g in again.gaits} == {g.name: sorted(g.entries) for g in SIM.gaits}
    assert again["R"].cycle_from(0) == SIM["R"].cycle_from(0)[:1] + (again["R"].cycle_from(0)[1],)
    bad = json.loads(json.dumps(doc))
    bad["gaits"][0]["entry_motions"][0]["from_state"] = 16
    with pytest.raises(GaitLibraryError, match=r"gaits\[0\]\.entry_motions\[0\]\.from_state"):
        parse_library(bad, "lib.json")
    bad["gaits"][0]["entry_motions"][0] = {"from_state": 0, "dx_cm": 1.0, "dy_cm": 0.0}
    with pytest.raises(GaitLibraryError, match=r"entry_motions\[0\]\.dtheta_deg"):
        parse_library(bad, "lib.json")


def test_learned_entry_motions_round_trip_and_are_taken_only_when_asked():
    # A run's learned switch cycles (--learn-out) sit beside the measured ones: cycle_from gives
    # the measured one (the plans'), cycle_from(learned=True) the learned one (the steering's).
    doc = SIM.to_json()
    measured = doc["gaits"][0]["entry_motions"][0]
    doc["gaits"][0]["learned_entry_motions"] = [dict(measured, dx_cm=measured["dx_cm"] + 2.0, cycles=7)]
    lib = parse_library(json.loads(json.dumps(parse_library(doc).to_json())))
    r, state = lib["R"], measured["from_state"]
    assert lib["R"].learned_entries[state].cycles == 7
    assert r.cycle_from(state)[0][0] == pytest.approx(measured["dx_cm"])
    assert r.cycle_from(state, learned=True)[0][0] == pytest.approx(measured["dx_cm"] + 2.0)
    assert r.cycle_from(r.states[-1], learned=True)[0] == r.motion      # its own cycle still
    doc["gaits"][0]["learned_entry_motions"][0]["from_state"] = -1
    with pytest.raises(GaitLibraryError, match=r"gaits\[0\]\.learned_entry_motions\[0\]\.from_state"):
        parse_library(doc, "lib.json")


def test_cycle_from_own_last_state_or_unknown_is_the_gait_cycle():
    r = SIM["R"]
    assert r.cycle_from(r.states[-1])[0] == r.motion
    assert r.cycle_from(None)[0] == r.motion
    assert r.cycle_from(7)[0] == r.motion          # not characterized from there
    assert r.cycle_from(0)[0] != r.motion


def test_characterize_entries_measures_each_gait_from_the_other_gaits_last_state():
    exact = EdgeModel(TRUTH.mean, np.zeros_like(TRUTH.cov), TRUTH.count)
    ref = load_library()
    measured = characterize_entries(ref, ModelRunner(exact, np.random.default_rng(0)), cycles=3)
    # R ends in 13, the translations in 0: R is entered from 0, each T from 13, nothing else
    assert {g: sorted(by) for g, by in measured.items()} == {"R": [0], "T1": [13], "T2": [13], "T3": [13], "T4": [13]}
    assert len(measured["R"][0]) == 4 * 3 - 4 and len(measured["T1"][13]) == 3
    for g in ref.gaits:
        for frm, m in measured[g.name].items():
            np.testing.assert_allclose(m, np.tile(truth_cycle(g.states, frm), (len(m), 1)), atol=1e-9)
    lib, _ = characterize_library(ref, ModelRunner(exact, np.random.default_rng(0)), cycles=3,
                                  provenance="model", switches=True)
    assert "entry_motions" in lib.provenance and sorted(lib["T2"].entries) == [13]


def test_sim_library_knows_the_simulated_robots_switches():
    # gaits/sim.json against the truth it was measured on (120 alternations: the mean's error
    # is ~0.03 cm, 0.25 deg); without entries R from rest is 9.9 deg off
    for g in SIM.gaits:
        for frm in {h.states[-1] for h in SIM.gaits} - {g.states[-1]}:
            got, _ = g.cycle_from(frm)
            assert close(got, truth_cycle(g.states, frm)), (g.name, frm, got)
        assert close(g.motion, truth_cycle(g.states, g.states[-1]))


@pytest.mark.parametrize("start_state", [0, 13])
def test_a_plans_predicted_cycles_follow_the_switches(start_state):
    # every planned cycle's motion is the truth's mean for that cycle, entered from the state
    # before it: the first from start_state (0 at rest, 13 after a running R cycle)
    p = Planner(load_world(REPO / "worlds" / "world2.yaml"), SIM, collision_check="chance",
                objective="time")
    plan = p.plan(start_state=start_state)
    assert plan.start_state == start_state
    assert {st.gait for st in plan.steps} >= {"R", "T1"}        # it switches
    prev, pose, k = start_state, np.array([*plan.start[:2], math.radians(plan.start[2])]), 0
    for st in plan.steps:
        g = SIM[st.gait]
        for c in range(st.cycles):
            want = se2.compose(pose, truth_cycle(g.states, prev if c == 0 else g.states[-1]))
            got = plan.poses[k]
            got = np.array([got.x_cm, got.y_cm, math.radians(got.theta_deg)])
            # per cycle against the truth (the library's own error), then go on from the plan's
            assert close(se2.between(pose, got), se2.between(pose, want)), (k, st.gait, c)
            pose, k = got, k + 1
        prev = g.states[-1]


def test_the_search_predicts_the_pair_the_plan_unrolls():
    # the lattice's successor of the root (entered from the start's state) ends where the
    # plan's predicted poses say the first rotate-translate pair ends
    p = Planner(load_world(REPO / "worlds" / "open.yaml"), SIM, collision_check="chance")
    for state in (0, 13):
        lat = p._lattice_from(state)
        for k, i, m in [(0, 0, 2), (2, 1, 0), (5, 3, 4)]:
            steps = ([(lat.rot.name, k)] if k else []) + [(lat.trans[i].name, m + 1)]
            deltas, _ = p.cycle_motions(steps, state)
            end = np.zeros(3)
            for d in deltas:
                end = se2.compose(end, d)
            np.testing.assert_allclose(lat.end[k, i, m], end, atol=1e-9)
        want = truth_cycle(lat.rot.states, state)
        assert close(lat.end[1, 0, 0], se2.compose(want, truth_cycle(lat.trans[0].states, lat.rot.states[-1])))
