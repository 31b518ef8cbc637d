"""The online gait estimate (NIW with forgetting) against the simulator's truth model.

The judge is the simulator's own truth (sim.motion.TruthModel: per-transition draws from the
measured primitives, chained by exact SE(2) composition): the estimator, seeded with the
reference library (R turns 9.5 deg a cycle there, 2.6 on the simulated robot), must come to
the truth's mean cycle within N cycles.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from terresoro import se2
from terresoro.gaitlib import load_library
from terresoro.plan.gait_estimate import GaitEstimator
from terresoro.primitives import cycle_edges, edge_index
from terresoro.sim.motion import TruthModel

REPO = Path(__file__).resolve().parents[2]
REF = load_library()
SIM = load_library(REPO / "gaits" / "sim.json")
EXP2 = REPO / "data" / "primitives" / "terresoro-exp2.csv"
N_CYCLES = 60


def measured_cycles(truth, states, n, rng, noise_cm=0.15, noise_deg=0.5):
    """n cycles' twists as the loop measures them: truth draws chained, localizer noise on
    both ends (the noise of one pose fix, independent per end)."""
    out = []
    for _ in range(n):
        pose = np.zeros(3)
        for a, b in zip(states, list(states[1:]) + [states[0]]):
            pose = se2.compose(pose, truth.draw(a, b))
        end = pose + rng.normal(0, [noise_cm, noise_cm, math.radians(noise_deg)])
        start = rng.normal(0, [noise_cm, noise_cm, math.radians(noise_deg)])
        tw = se2.between(start, end)
        out.append((tw[0], tw[1], math.degrees(tw[2])))
    return np.array(out)


@pytest.mark.parametrize("gait", ["R", "T1", "T3"])
def test_estimate_converges_to_the_simulators_true_twist(gait):
    truth = TruthModel(seed=11)
    g = REF[gait]
    true = truth.mean_cycle(g.states)                      # (dx_cm, dy_cm, dtheta_rad)
    true = np.array([true[0], true[1], math.degrees(true[2])])
    est = GaitEstimator(REF)
    prior_err = np.abs(est.mean(gait) - true)
    twists = measured_cycles(truth, g.states, N_CYCLES, np.random.default_rng(5))
    for tw in twists:
        est.update(gait, tw)
    err = np.abs(est.mean(gait) - true)
    # within 0.25 cm and 1.5 deg of the truth after N cycles (about 3 standard errors of a
    # memory of 1 / (1 - 0.98) = 50 cycles)
    assert err[0] < 0.25 and err[1] < 0.25 and err[2] < 1.5, (err, prior_err)
    # the spread, too: the per-cycle std of what was measured, within 40 %
    emp = np.std(twists[-40:], axis=0, ddof=1)
    assert np.allclose(np.sqrt(np.diag(est.cov(gait))), emp, rtol=0.4)
    if gait == "R":
        assert prior_err[2] > 5.0      # the prior was far off: this is learning, not the prior


def test_learned_library_keeps_the_gaits_and_the_hash(tmp_path):
    est = GaitEstimator(REF)
    truth = TruthModel(seed=2)
    for tw in measured_cycles(truth, REF["R"].states, 30, np.random.default_rng(1)):
        est.update("R", tw)
    lib = est.library()
    assert lib.hash == REF.hash and lib.names() == REF.names()
    assert lib["R"].dtheta_deg < 6.0 and lib["T1"] == REF["T1"]
    lib.save(tmp_path / "learned.json")
    again = load_library(tmp_path / "learned.json")
    assert again.hash == REF.hash and again["R"].dtheta_deg == pytest.approx(lib["R"].dtheta_deg)


def test_forgetting_follows_a_change_of_substrate():
    est = GaitEstimator(REF, forgetting=0.95)
    rng = np.random.default_rng(3)
    for _ in range(80):
        est.update("T1", rng.normal([0.5, 0.0, 2.0], [0.2, 0.2, 1.4]))
    for _ in range(80):
        est.update("T1", rng.normal([0.9, -0.3, -0.5], [0.2, 0.2, 1.4]))
    assert np.allclose(est.mean("T1"), [0.9, -0.3, -0.5], atol=[0.1, 0.1, 0.6])


def test_a_twist_far_off_is_held_not_learned_at_once():
    est = GaitEstimator(REF)
    before = est.mean("T2")
    assert not est.update("T2", (25.0, -30.0, 90.0))
    assert np.allclose(est.mean("T2"), before)
    assert cycle_edges(REF["T2"].states)      # (the gait is a real cycle of the model)


def test_a_wrong_prior_is_overcome_not_gated_for_ever():
    # The library says T3 turns 2.3 deg per cycle; this robot's turns 8.8 deg (the exp2 data's
    # kind of mismatch): every cycle is past the 5-sigma gate of the prior. Three in a row that
    # agree re-seed the estimate, which then converges (judge: the generating twist).
    rng = np.random.default_rng(3)
    true, sd = np.array([-0.17, -1.06, 8.8]), np.array([0.15, 0.15, 1.5])
    est = GaitEstimator(REF)
    for _ in range(60):
        est.update("T3", rng.normal(true, sd))
    snap = est.snapshot("T3")
    assert snap["reseeded"] >= 1 and snap["cycles"] > 40
    assert np.allclose(est.mean("T3"), true, atol=[0.15, 0.15, 1.0])


@pytest.mark.parametrize("gait", ["T1", "T2", "T3"])
def test_estimate_converges_on_a_truth_much_noisier_than_its_prior(gait):
    # The exp2 truth against gaits/sim.json: the turn's sd is 8-12 deg a cycle there, 1.4 in
    # the library, so most early cycles are past the gate. Dropping them censored the
    # estimate's tails (world1 seed 103: T1 settled at -9.6 deg a cycle, the truth's +3.0):
    # over 100 walks of 20 cycles, 12-13 of T1's and T2's ended more than 3.5 standard errors
    # from the truth. Judge: the simulator's own mean cycle and the spread of its draws.
    truth = TruthModel(EXP2, seed=3)
    g = SIM[gait]
    true = truth.mean_cycle(g.states)
    true = np.array([true[0], true[1], math.degrees(true[2])])
    pool = measured_cycles(truth, g.states, 2000, np.random.default_rng(5))
    se = pool.std(axis=0) / math.sqrt(20)
    off = 0
    for walk in range(100):
        est = GaitEstimator(SIM)
        for tw in pool[np.random.default_rng(walk).choice(len(pool), 20, replace=False)]:
            est.update(gait, tw)
        off += np.any(np.abs(est.mean(gait) - true) > 3.5 * se)
    assert off <= 3, off


@pytest.mark.parametrize("bad_fixes", [(12,), (12, 13)], ids=["one", "two-in-a-row"])
def test_a_bad_pose_fix_is_dropped_with_the_twists_it_corrupts(bad_fixes):
    # A bad pose fix e at the end of cycle k makes the twists t_k (+) e and e^-1 (+) t_k+1
    # (exact SE(2)); both are dropped (two bad fixes in a row: the three twists they touch),
    # and the estimate is that of the same walk without those cycles (judge: a second
    # estimator fed the clean walk with them left out).
    truth = TruthModel(seed=4)
    g = SIM["T2"]
    poses = [np.zeros(3)]
    for _ in range(30):
        pose = poses[-1]
        for a, b in zip(g.states, list(g.states[1:]) + [g.states[0]]):
            pose = se2.compose(pose, truth.draw(a, b))
        poses.append(pose)
    bad = list(poses)
    offsets = [np.array([6.0, -4.0, math.radians(35.0)]), np.array([-5.0, 7.0, math.radians(-20.0)])]
    for k, e in zip(bad_fixes, offsets):
        bad[k] = se2.compose(poses[k], e)
    touched = sorted({k - 1 for k in bad_fixes} | set(bad_fixes))   # twist k ends at pose k + 1

    def twists(ps):
        return [(t[0], t[1], math.degrees(t[2])) for t in (se2.between(a, b) for a, b in zip(ps, ps[1:]))]

    glitched, clean = GaitEstimator(SIM), GaitEstimator(SIM)
    learned = [glitched.update("T2", tw) for tw in twists(bad)]
    assert not any(learned[k] for k in touched)
    assert glitched.snapshot("T2")["rejected"] == len(touched)
    for k, tw in enumerate(twists(poses)):
        if k not in touched:
            clean.update("T2", tw, follows=k != touched[-1] + 1)
    assert clean.snapshot("T2")["rejected"] == 0
    assert np.allclose(glitched.mean("T2"), clean.mean("T2"))
    assert np.allclose(glitched.cov("T2"), clean.cov("T2"))


def test_a_library_with_singular_covariances_is_learned_from():
    # gaitlib accepts a singular covariance (a few cycles' estimate, a noiseless model's zero);
    # as the prior it made every predictive spread singular, and plan-and-send ended "Singular
    # matrix" at the first cycle it learned. Judge: the simulator's truth, as above.
    from dataclasses import replace
    lib = replace(SIM, gaits=tuple(replace(g, covariance=np.zeros((3, 3))) for g in SIM.gaits))
    truth = TruthModel(seed=11)
    true = truth.mean_cycle(SIM["T1"].states)
    true = np.array([true[0], true[1], math.degrees(true[2])])
    est = GaitEstimator(lib)
    for tw in measured_cycles(truth, SIM["T1"].states, N_CYCLES, np.random.default_rng(5)):
        est.update("T1", tw)
    err = np.abs(est.mean("T1") - true)
    assert err[0] < 0.25 and err[1] < 0.25 and err[2] < 1.5, err
    assert np.linalg.eigvalsh(est.cov("T1")).min() > 0


def test_a_kept_mean_takes_the_spread_the_robot_showed_about_it():
    # Twists 0.6 cm off the library's T1 mean in x, spread 0.5 cm: however many, a high enough
    # evidence level keeps the library's mean; the spread about that kept mean is what steering must
    # respect. Judge: the twists' own second moment about the library's mean.
    rng = np.random.default_rng(7)
    base = SIM["T1"]
    mu = np.array([base.dx_cm + 0.6, base.dy_cm, base.dtheta_deg])
    cov = np.diag([0.25, 0.25, 4.0])
    est = GaitEstimator(SIM)
    twists = rng.multivariate_normal(mu, cov, size=40)
    for x in twists:
        est.update("T1", x)
    kept = est.library(evidence_d2=1e9)["T1"]
    assert np.allclose(kept.covariance, base.covariance)            # the library's, untouched
    shown = est.library(evidence_d2=1e9, learned_spread=True)["T1"]
    assert (shown.dx_cm, shown.dy_cm, shown.dtheta_deg) == (base.dx_cm, base.dy_cm, base.dtheta_deg)
    e = twists - np.array([base.dx_cm, base.dy_cm, base.dtheta_deg])
    moment = e.T @ e / len(e)
    # along x (the mismatch) the spread shown is that moment's, to within the prior's weight
    assert shown.covariance[0, 0] == pytest.approx(moment[0, 0], rel=0.2)
    assert shown.covariance[0, 0] > 2 * base.covariance[0, 0]


def _r_from_rest_learned(cycles=30):
    """An estimator that has learned R entered from state 0 (after a translation) from
    ``cycles`` cycles of a truth 3 cm and 4 deg off the sim library's entry motion; with the
    library's entry motion (cm, cm, rad) and the truth (cm, cm, deg)."""
    rng = np.random.default_rng(3)
    base, _ = SIM["R"].cycle_from(0)
    truth = np.array([base[0], base[1] + 3.0, math.degrees(base[2]) + 4.0])
    est = GaitEstimator(SIM)
    for x in rng.multivariate_normal(truth, np.diag([0.3, 0.3, 9.0]), size=cycles):
        est.update_entry("R", 0, x)
    return est, base, truth


def test_switch_cycles_are_learned_for_steering():
    # R entered from state 0 (after a translation) moves 3 cm off the library's entry motion:
    # 30 such cycles replace that entry in the steering's library, not in the plans'.
    r = SIM["R"]
    est, base, truth = _r_from_rest_learned()
    steering = est.library(evidence_d2=11.34, learned_spread=True)["R"]
    mean, cov = steering.cycle_from(0)
    assert mean[0] == pytest.approx(truth[0], abs=0.35) and mean[1] == pytest.approx(truth[1], abs=0.35)
    assert math.degrees(mean[2]) == pytest.approx(truth[2], abs=2.0)
    assert steering.motion == r.motion                    # R's own cycle: nothing learned
    planning = est.library(evidence_d2=11.34)["R"]
    assert planning is r                                  # the plans' library: the base's R


def test_switch_cycles_learned_are_written_apart_and_steer_the_next_run_not_its_plans():
    # --learn-out writes the switch cycles learned as learned_entries, the measured entry
    # motions as they were; a run from that library gives them to steering (over the measured
    # ones, and as the prior of its own learning) but plans with the measured ones.
    est, base, truth = _r_from_rest_learned()
    out = est.library(learned_spread=True, learned_apart=True)       # as --learn-out
    assert out["R"].entries == SIM["R"].entries
    assert out["R"].learned_entries[0].cycles == 30
    nxt = GaitEstimator(out)
    steering = nxt.library(evidence_d2=11.34, learned_spread=True)["R"].cycle_from(0)[0]
    assert steering[1] == pytest.approx(truth[1], abs=0.35)
    assert nxt.library(evidence_d2=11.34)["R"].cycle_from(0)[0] == base     # the plans'
    nxt.update_entry("R", 0, truth)                    # its prior: the learned switch cycle
    assert nxt.entry_post[("R", 0)].mu[1] == pytest.approx(truth[1], abs=0.35)


def test_a_gait_not_run_yet_takes_the_noise_the_robot_shows_in_the_others():
    # A robot three times noisier (in sd) than the library in every gait, run in R only: the
    # pooled noise scale comes to about 9, and the steering's library gives T1, never run,
    # its library spread times that; the plans' library keeps T1's. Judge: the truth's own
    # variance ratio, 9.
    rng = np.random.default_rng(11)
    r, t1 = SIM["R"], SIM["T1"]
    est = GaitEstimator(SIM)
    truth = np.array([r.dx_cm, r.dy_cm, r.dtheta_deg])
    for x in rng.multivariate_normal(truth, 9.0 * np.asarray(r.covariance), size=60):
        est.update("R", x)
    assert est.noise_scale() == pytest.approx(9.0, rel=0.3)
    steering = est.library(evidence_d2=11.34, learned_spread=True)["T1"]
    ratio = np.diag(steering.covariance) / np.diag(t1.covariance)
    assert np.all(ratio == pytest.approx(est.noise_scale(), rel=1e-3))
    assert est.library(evidence_d2=11.34)["T1"] is t1


def test_a_gait_run_often_keeps_its_own_spread_whatever_the_others_show():
    # A library right about R's spread and a ninth of T1's: the pooled noise scale comes out
    # between, but R, run 60 times, keeps the spread it showed (its prior's share is mostly
    # forgotten), not that spread times the scale. Judge: R's true covariance.
    rng = np.random.default_rng(5)
    r, t1 = SIM["R"], SIM["T1"]
    est = GaitEstimator(SIM)
    for name, g, k in (("R", r, 1.0), ("T1", t1, 9.0)):
        truth = np.array([g.dx_cm, g.dy_cm, g.dtheta_deg])
        for x in rng.multivariate_normal(truth, k * np.asarray(g.covariance), size=60):
            est.update(name, x)
    assert est.noise_scale() > 2.0
    steering = est.library(evidence_d2=11.34, learned_spread=True)
    ratio_r = np.diag(steering["R"].covariance) / np.diag(r.covariance)
    assert np.all(ratio_r < 1.6)
    ratio_t1 = np.diag(steering["T1"].covariance) / np.diag(t1.covariance)
    assert np.all(ratio_t1 > 5.0)


def test_a_robot_noisier_than_its_library_is_learned_not_held_as_glitches():
    # A robot 14 times noisier (in variance) than the library in every gait, T1 run first and
    # then R and T2 taking turns, as steering runs them: once T1 has shown the noise, R's and
    # T2's cycles are ordinary cycles, none a glitch, and each is learned. Against the
    # library's spread they fell past the gate and were dropped with the next gait's cycle
    # (mismatch_exp2 seed 109: 9 of R's 19). Judge: the draws' own truth, no glitch among
    # them. (T1's first few cycles, while the scale is still near 1, may be held: 0-4 of 30
    # over generator seeds 0-39; R and T2 lost none on any of them.)
    rng = np.random.default_rng(4)
    est = GaitEstimator(SIM)

    def draw(name):
        g = SIM[name]
        return rng.multivariate_normal([g.dx_cm, g.dy_cm, g.dtheta_deg], 14.0 * np.asarray(g.covariance))

    for _ in range(30):
        est.update("T1", draw("T1"))
    for _ in range(20):
        for name in ("R", "T2"):
            est.update(name, draw(name))
    assert [est.snapshot(n)["rejected"] for n in ("R", "T2")] == [0, 0]
    assert est.snapshot("R")["cycles"] == 20


def test_a_gait_learned_a_few_times_is_believed_as_noisy_as_the_robot_shows_in_steering():
    # A robot 14 times noisier (in variance) than the library in every gait; T1 run 60 times,
    # then R 5 times: R's estimate is still half its prior, and the steering's library takes
    # that half at the library's spread times the pooled noise scale, not at the library's.
    # Judge: R's true covariance (14 times the library's), over 30 walks: the median ratio of
    # the steering's trace to the truth's is near 1 (0.88 here; at the library's prior 0.50).
    ratios = []
    for walk in range(30):
        rng = np.random.default_rng(walk)
        est = GaitEstimator(SIM)
        for name, cycles in (("T1", 60), ("R", 5)):
            g = SIM[name]
            for x in rng.multivariate_normal([g.dx_cm, g.dy_cm, g.dtheta_deg],
                                             14.0 * np.asarray(g.covariance), size=cycles):
                est.update(name, x)
        steering = est.library(evidence_d2=11.34, learned_spread=True)["R"]
        ratios.append(np.trace(steering.covariance) / np.trace(14.0 * np.asarray(SIM["R"].covariance)))
    assert 0.75 < float(np.median(ratios)) < 1.3


def test_a_cycles_transitions_are_learned_apart_from_the_noise_scale_into_the_steerings_library():
    # exp2's truth from the sim library's transitions (the NS robot's): each transition's
    # estimate comes to the exp2 edge's mean (the truth model's own, not the estimator's),
    # the pooled noise scale is the cycles' alone, and only the steering's library takes them
    truth = TruthModel(EXP2, seed=3)
    rng = np.random.default_rng(3)
    est = GaitEstimator(SIM)
    g = SIM["T3"]
    before = [(a, b) for a, b in zip((g.states[-1],) + g.states[:-1], g.states)]
    for _ in range(80):
        for j, (a, b) in enumerate(before):
            step = truth.draw(a, b) + rng.normal(0, [0.1, 0.1, math.radians(0.5)])
            est.update_transition("T3", j, (step[0], step[1], math.degrees(step[2])))
    assert est.noise_scale() == 1.0                 # nothing pooled: no cycle learned
    got = est.library(learned_spread=True)["T3"].transitions
    for t, (a, b) in zip(got, before):
        want = truth.model.mean[edge_index(a, b)]
        assert abs(t.dx_cm - want[0]) < 0.15 and abs(t.dy_cm - want[1]) < 0.15, (t, want)
        assert abs(math.radians(t.dtheta_deg) - want[2]) < math.radians(1.5)
    assert est.library()["T3"].transitions == g.transitions            # the plans' library
    assert est.library(learned_spread=True)["R"].transitions == SIM["R"].transitions   # none learned
    plain = GaitEstimator(REF)                      # a library without transitions learns none
    plain.update_transition("T3", 0, (0.1, 0.0, 1.0))
    assert not plain.transition_post
