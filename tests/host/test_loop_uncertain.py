"""The uncertainty loop (``--loop uncertainty``) end to end on the simulator, and the
no-progress failure of both loops.

Short tasks at 0.4 camera scale, like test_loop_sim.py; seeds fixed (the lockstep clock makes
a seed fix the run).
"""
import json
from dataclasses import replace

import numpy as np
import pytest

from terresoro import gaitlib
from terresoro.loop import session
from terresoro.primitives import N_EDGES, EdgeModel

from spread_judges import exp2_library

SCALE = 0.4


def run(tmp_path, world="world1", **kw):
    opts = session.Options(world=f"worlds/{world}.yaml", sim=True, seed=kw.pop("seed", 3),
                           out=str(tmp_path / world), camera_scale=SCALE, progress=False,
                           report=False, **kw)
    return session.run(opts), tmp_path / world


def records(out, kind):
    return [r for r in map(json.loads, (out / "log.jsonl").read_text().splitlines())
            if r["type"] == kind]


def test_reaches_a_goal_learns_and_writes_the_library(tmp_path):
    learned = tmp_path / "learned.json"
    summary, out = run(tmp_path, "world1", goal=(30.0, 90.0), loop="uncertainty",
                       learn_out=str(learned))
    assert summary["reached"], summary["failure"]
    assert summary["collisions"] == 0
    assert summary["loop"] == "uncertainty"
    assert summary["steers"] == 0          # the sim robot's spread fits World 1's corridor: plans
    cycles = records(out, "cycle")
    # the log carries the loop's numbers: Mahalanobis distance, the rest's collision risk,
    # the predicted covariance, and the learned estimate
    assert any("mahalanobis_d2" in c and "pred_cov" in c for c in cycles)
    assert any("collision_prob_rest" in c for c in cycles)
    assert any(c.get("learned", {}).get("cycles", 0) > 0 for c in cycles)
    plans = records(out, "plan")
    assert plans[0]["pose_cov"] and len(plans[0]["pose_cov"]) == plans[0]["n_cycles"]
    # replans while walking replace the plan after the running cycle: no stop for them
    stops = [e for e in records(out, "event") if e["kind"] == "STOPPED"]
    assert all(p["mode"] == "after_cycle" for p in plans[1:] if p["reason"] not in
               ("plan_ended", "reacquired", "firmware_reset"))
    assert not [e for e in stops if e["reason"] not in ("REPLACED", "HOST")]
    base = gaitlib.load_library(session.SIM_LIBRARY)
    lib = gaitlib.load_library(learned)
    assert lib.hash == base.hash and lib.names() == base.names()
    assert [g.motion for g in lib.gaits] != [g.motion for g in base.gaits]     # something was learned
    # a gait the run never ran is written at its library spread times the noise the robot
    # showed in the others (the summary's pooled noise_scale), not as narrow as its library
    never = [n for n, e in summary["learned"].items() if e["cycles"] == 0]
    assert never and summary["noise_scale"] > 1.02, (never, summary["noise_scale"])
    for n in never:
        ratio = np.diag(lib[n].covariance) / np.diag(base[n].covariance)
        assert ratio == pytest.approx(summary["noise_scale"], rel=0.005), n
    # the switch cycles learned (this run learns R's from rest) are written apart, for the
    # next run's steering; the plans' entry motions are the library's, as measured
    def entry_motions(library):
        return [g.get("entry_motions") for g in library.to_json()["gaits"]]
    assert entry_motions(lib) == entry_motions(base)
    learned_r = lib["R"].learned_entries[0]
    assert learned_r.cycles > 0 and learned_r.dx_cm != base["R"].entries[0].dx_cm


def test_a_plan_after_the_running_cycle_starts_in_that_gaits_last_state(tmp_path):
    # Its first cycle is entered from there (a switch moves otherwise: test_plan_gait_switch.py);
    # one from rest in state 0. A replan every cycle puts replans into rotations and
    # translations alike.
    # (learning off: what is checked is where a plan starts, not what it learned)
    summary, out = run(tmp_path, "world1", goal=(12.0, 85.0), loop="uncertainty", replan_every=1,
                       learn=False)
    assert summary["reached"], summary["failure"]
    base = gaitlib.load_library(session.SIM_LIBRARY)
    cycles, plans = records(out, "cycle"), records(out, "plan")
    assert plans[0]["start_state"] == 0
    running = {p["plan_no"]: next((c["gait"] for c in cycles if c["t"] > p["t"]), None)
               for p in plans if p["mode"] == "after_cycle"}          # the cycle it waited for
    running = {k: g for k, g in running.items() if g is not None}    # (not the run's last)
    assert {"R", "T1"} <= set(running.values())
    for p in plans:
        if p["plan_no"] in running:
            assert p["start_state"] == base[running[p["plan_no"]]].states[-1], (p["plan_no"], running)


def test_learn_out_over_the_input_library_is_refused(tmp_path):
    with pytest.raises(session.SessionError, match="learn-out"):
        run(tmp_path, loop="uncertainty", learn_out=str(session.SIM_LIBRARY))


@pytest.mark.parametrize("options, refused", [
    ({"margin_cm": 2.0}, "--margin-cm is the classic loop's"),            # the default loop's run
    ({"loop": "classic", "epsilon": 0.05}, "--epsilon is the uncertainty loop's"),
    ({"loop": "classic", "learn": False}, "--no-learn: the classic loop does not learn"),
    ({"loop": "classic", "steering": "always"}, "--steer is the uncertainty loop's"),
    ({"steering": "sometimes"}, "--steer must be one of auto, always, never"),
])
def test_an_option_of_the_other_loop_is_refused_before_the_run(tmp_path, options, refused):
    with pytest.raises(session.SessionError, match=refused):
        run(tmp_path, **options)
    assert not (tmp_path / "world1").exists()


def test_plan_and_send_runs_the_uncertainty_loop_unless_told_classic():
    from terresoro.cli import build_parser
    parse = build_parser().parse_args
    base = ["plan-and-send", "--world", "worlds/world1.yaml", "--sim"]
    assert session.Options(world="w").loop == parse(base).loop == "uncertainty"
    assert parse(base + ["--loop", "classic"]).loop == "classic"


@pytest.mark.parametrize("loop, steering, window", [
    ("classic", None, 40),
    ("uncertainty", "never", 40),
    # plans that make no progress hand over to steering, which fails in its own window
    ("uncertainty", "auto", 150),
])
def test_no_progress_fails_on_a_robot_that_cannot_move(tmp_path, loop, steering, window):
    # every transition of the truth model moves the robot by nothing
    still = EdgeModel(np.zeros((N_EDGES, 3)), np.zeros((N_EDGES, 3, 3)), np.full(N_EDGES, 5),
                      source="all-zero motion")
    kw = {} if steering is None else {"steering": steering}
    summary, out = run(tmp_path, "world1", loop=loop, primitives_model=still, **kw)
    assert not summary["reached"]
    assert summary["failure"].startswith("no progress: the cost-to-go"), summary["failure"]
    assert window <= summary["gait_cycles"] <= window + 20
    stalled = records(out, "plans_stalled")
    if steering == "auto":
        # handed over once, at the plans' window; steering was tried before the run failed
        assert [r["cycles"] for r in stalled] == [40] and summary["steers"] > 0
    else:
        assert not stalled


def test_a_mismatched_library_is_replanned_on_evidence(tmp_path):
    # The loop plans with the reference library while the simulated robot walks by the sim's
    # motion model: its heading drifts 10 to 20 deg off the reference's within a dozen T1 cycles,
    # far outside the plan's predicted spread. The loop must notice from the measured poses
    # and replan ("mahalanobis") before the rest of the plan turns risky.
    from scipy.stats import chi2
    summary, out = run(tmp_path, "world1", goal=(30.0, 90.0), loop="uncertainty",
                       gaits="gaits/reference.json")
    assert summary["reached"], summary["failure"]
    assert summary["collisions"] == 0
    assert summary["replan_reasons"].get("mahalanobis", 0) >= 1, summary["replan_reasons"]
    # The trigger was warranted by the truth: at the cycle that triggered the first evidence
    # replan, the simulator's true pose is outside the 0.999 chi-square (3 dof) ellipsoid of
    # the predicted spread the loop logged.
    recs = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    first = next(i for i, r in enumerate(recs) if r["type"] == "plan" and r["reason"] == "mahalanobis")
    cyc = next(r for r in reversed(recs[:first]) if r["type"] == "cycle")
    exp, tru = np.array(cyc["expected"]), np.array(cyc["truth"])
    e = np.array([tru[0] - exp[0], tru[1] - exp[1],
                  np.radians((tru[2] - exp[2] + 180.0) % 360.0 - 180.0)])
    d2_truth = float(e @ np.linalg.solve(np.array(cyc["pred_cov"]), e))
    assert d2_truth > chi2.ppf(0.999, 3), (d2_truth, cyc)


def test_an_evidence_replan_no_better_than_the_rest_keeps_the_running_plan(tmp_path, monkeypatch):
    # A Mahalanobis threshold of 0 asks "is there a better plan?" after every cycle. Most
    # answers are no (the new plan from the same predicted pose is no safer and not a cycle
    # faster than what remains of the running one), and then the robot walks on with the plan
    # it has. Judged by the firmware: the plans that ran are the plan ids its events carry.
    from terresoro.loop.uncertain import UncertaintyLoop
    monkeypatch.setattr(UncertaintyLoop, "MAHALANOBIS_D2", 0.0)
    summary, out = run(tmp_path, "world1", goal=(30.0, 90.0), loop="uncertainty", learn=False)
    assert summary["reached"], summary["failure"]
    assert summary["collisions"] == 0
    asked = [c for c in records(out, "cycle") if c.get("mahalanobis_d2", 0.0) > 0.0]
    ran = {e["plan_id"] for e in records(out, "event") if e["kind"] == "CYCLE_DONE"}
    assert len(asked) >= 20
    assert len(ran) <= len(asked) / 3, (len(ran), len(asked))
    assert summary["replans_declined"] >= len(asked) / 2
    declined = records(out, "replan_declined")
    assert declined and all(d["why"] in ("not safer", "not faster") for d in declined)


def test_a_plan_longer_than_the_firmwares_queue_is_streamed(tmp_path, monkeypatch):
    # With a queue of 3 steps every plan of more is sent in parts: the rest is appended to the
    # same plan as its steps complete. Judged by the firmware: its events report steps of one
    # plan id beyond the third, and every plan it reports done (PLAN_DONE) ran all its steps.
    from terresoro.loop.uncertain import UncertaintyLoop
    monkeypatch.setattr(UncertaintyLoop, "_queue_steps", lambda self: 3)
    summary, out = run(tmp_path, "world1", goal=(60.0, 80.0), loop="uncertainty", learn=False)
    assert summary["reached"], summary["failure"]
    assert records(out, "plan_streamed") and records(out, "plan_appended")
    steps = [e["step"] for e in records(out, "event") if e["kind"] == "STEP_DONE"]
    assert max(steps) >= 3, steps
    plans = {p["plan_id"]: p for p in records(out, "plan")}
    events = records(out, "event")
    for done in [e for e in events if e["kind"] == "PLAN_DONE"]:
        ran = [e["step"] for e in events if e["kind"] == "STEP_DONE" and e["plan_id"] == done["plan_id"]]
        assert max(ran) + 1 == len(plans[done["plan_id"]]["steps"]), (done, ran)


def test_a_robot_too_noisy_for_plans_steers_cycle_by_cycle_to_the_goal(tmp_path):
    # The exp2 truth with its own library (gaits characterized from the exp2 primitives): its
    # spread after a plan's blind stretch is wider than World 1's passage allows, so the loop
    # steers from the start, choosing each cycle's gait at the end of the one before.
    lib = tmp_path / "exp2.json"
    lib.write_text(json.dumps(exp2_library().to_json()))
    summary, out = run(tmp_path, "world1", seed=101, gaits=str(lib),
                       primitives=["data/primitives/terresoro-exp2.csv"])
    assert summary["reached"], summary["failure"]
    # no collision count here: one run of a robot this noisy touches or not by luck (this
    # seed: none with the banded field, 9 contacts with the risk-weighted one); how often
    # steering touches is test_plan_steer_value's, over 25 routes
    assert summary["steers"] > 0 and summary["replans"] == 0
    steering = records(out, "steering")
    assert steering and steering[0]["on"] and steering[0]["t"] == 0.0
    # choices are made at consecutive cycle ends (a command that has just begun is replaced
    # after its first cycle; waiting for it to begin put two cycles between any two)
    sent_at = sorted(p["t"] for p in records(out, "plan") if p["reason"] == "steer")
    period = min(g["period_s"] for g in json.loads(lib.read_text())["gaits"])
    assert min(np.diff(sent_at)) < 1.5 * period
    # by value (the default): solved when steering begins, and again only when a gait moved,
    # far fewer times than it chooses
    solves = records(out, "steer_value")
    assert solves and solves[0]["t"] == 0.0 and solves[0]["improvements"] > 0
    assert len(solves) < summary["steers"] / 5


def test_steering_by_the_field_steers_to_the_goal_without_a_value(tmp_path):
    # The same robot, --steer-by field (the choice by the risk-weighted cost-to-go and the
    # turning charge, steering's baseline): it steers to the goal and solves no value.
    lib = tmp_path / "exp2.json"
    lib.write_text(json.dumps(exp2_library().to_json()))
    summary, out = run(tmp_path, "world1", seed=101, gaits=str(lib), steer_by="field",
                       primitives=["data/primitives/terresoro-exp2.csv"])
    assert summary["reached"], summary["failure"]
    assert summary["steers"] > 0 and summary["replans"] == 0
    assert not records(out, "steer_value")


def test_steerings_value_is_solved_again_only_when_a_gait_moved():
    # the rule that bounds how often the loop solves its value (uncertain._gaits_moved):
    # judged against moves made by hand, in units of the gait's own spread
    from dataclasses import replace

    from terresoro.loop.uncertain import _gaits_moved
    lib = exp2_library()
    r = lib["R"]
    sd_x = float(np.sqrt(r.covariance[0][0]))

    def with_r(**kw):
        return replace(lib, gaits=tuple(replace(g, **kw) if g.name == "R" else g for g in lib.gaits))
    assert not _gaits_moved(lib, lib, 1.0, 1.5)
    assert not _gaits_moved(lib, with_r(dx_cm=r.dx_cm + 0.5 * sd_x), 1.0, 1.5)
    assert _gaits_moved(lib, with_r(dx_cm=r.dx_cm + 1.5 * sd_x), 1.0, 1.5)
    assert not _gaits_moved(lib, with_r(covariance=np.asarray(r.covariance) * 1.2), 1.0, 1.5)
    assert _gaits_moved(lib, with_r(covariance=np.asarray(r.covariance) * 2.0), 1.0, 1.5)
    assert _gaits_moved(lib, with_r(covariance=np.asarray(r.covariance) / 2.0), 1.0, 1.5)


def test_the_transitions_of_a_cycle_are_learned_from_the_poses_measured_between_them(tmp_path):
    # The exp2 truth, its own cycles, but the transitions the sim library measured on the NS
    # robot (gaits/sim.json): each transition is learned from the poses the loop measures where
    # it begins and where the next begins. Judge: the exp2 primitives' own edge means.
    sim = gaitlib.load_library(session.SIM_LIBRARY)
    exp2 = exp2_library()
    lib = replace(exp2, gaits=tuple(replace(g, transitions=sim[g.name].transitions) for g in exp2.gaits))
    path, learned = tmp_path / "exp2-ns-transitions.json", tmp_path / "learned.json"
    path.write_text(json.dumps(lib.to_json()))
    summary, _ = run(tmp_path, "world1", seed=5, goal=(30.0, 90.0), loop="uncertainty",
                     gaits=str(path), primitives=["data/primitives/terresoro-exp2.csv"],
                     learn_out=str(learned))
    truth = exp2_library()
    out = gaitlib.load_library(learned)
    judged = 0
    for key, n in summary["transitions_learned"].items():
        name, j = key.split("/")
        if n < 20:
            continue
        got, want, prior = (np.array(x[name].transitions[int(j)].motion[:2]) for x in (out, truth, lib))
        assert np.linalg.norm(got - want) < 0.35, (key, n, got, want)
        assert np.linalg.norm(got - want) < np.linalg.norm(prior - want) - 0.1 or \
            np.linalg.norm(prior - want) < 0.3, (key, got, want, prior)
        judged += 1
    assert judged >= 4, summary["transitions_learned"]
