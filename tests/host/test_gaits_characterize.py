"""Characterization over a runner: per-cycle motions, their mean and covariance, provenance."""
from pathlib import Path

import numpy as np
import pytest

from terresoro import se2
from terresoro.gaitlib import load_library, parse_library
from terresoro.gaits.characterize import ModelRunner, characterize_gait, characterize_library, cycle_motions
from terresoro.primitives import EdgeModel, edge_index, learn, read_primitives

DATA = Path(__file__).resolve().parents[2] / "data" / "primitives"


@pytest.fixture(scope="module")
def ns():
    return learn(read_primitives(DATA / "terresoro-ns.csv"))


def test_noise_free_model_gives_the_exact_chain_every_cycle(ns):
    exact = EdgeModel(ns.mean, np.zeros_like(ns.cov), ns.count)
    states = [15, 6, 4, 10, 13]
    motions = characterize_gait(states, ModelRunner(exact, np.random.default_rng(0)), cycles=7)
    assert motions.shape == (7, 3)
    np.testing.assert_allclose(motions, np.tile(ns.chain(states), (7, 1)), atol=1e-12)


def test_cycle_motions_are_body_frame_and_check_the_pose_count():
    states = [1, 2]
    step = np.array([1.0, 0.0, np.pi / 2])
    poses = [np.array([5.0, 5.0, 1.0])]
    for _ in range(6):
        poses.append(se2.compose(poses[-1], step))
    m = cycle_motions(states, np.array(poses), cycles=3)
    np.testing.assert_allclose(m, np.tile(se2.compose(step, step), (3, 1)), atol=1e-12)
    with pytest.raises(ValueError, match="runner returned 6 poses for 7 states"):
        cycle_motions(states, np.array(poses[:6]), cycles=3)
    with pytest.raises(ValueError, match="at least 2 cycles"):
        characterize_gait(states, lambda s, on_step=None: None, cycles=1)


def test_characterized_library_has_measured_motion_covariance_and_says_what_was_run(ns):
    ref = load_library()
    calls = []

    def progress(label, total):
        calls.append((label, total))
        return lambda done, total=None: None
    runner = ModelRunner(ns, np.random.default_rng(5))
    out, raw = characterize_library(ref, runner, cycles=200, provenance=runner.describes, progress=progress)
    lib = parse_library(out.to_json())
    assert lib.hash == ref.hash                      # same gaits, so the firmware table still matches
    assert "CHARACTERIZED" in lib.provenance and "not a robot" in lib.provenance
    assert [c[0].split()[0] for c in calls] == ref.names() and calls[0][1] == 5 * 200
    for g in lib.gaits:
        m = raw[g.name]
        assert m.shape == (200, 3)
        np.testing.assert_allclose(g.motion, m.mean(axis=0), atol=1e-3)
        sd = np.sqrt(np.diag(g.covariance))
        assert np.all(sd > 0)
        # the mean of noisy cycles stays near the composition of the mean edge motions
        pred = ns.chain(g.states)
        assert np.all(np.abs(m.mean(axis=0)[:2] - pred[:2]) < 5 * sd[:2] / np.sqrt(200) + 0.05)
        assert g.extra["characterization"]["cycles"] == 200


def test_transitions_are_each_edge_of_the_cycle_in_the_order_the_cycle_runs_them(ns):
    # noise-free: each transition is its edge's mean; the first enters states[0] from states[-1]
    exact = EdgeModel(ns.mean, np.zeros_like(ns.cov), ns.count)
    lib = load_library()
    out, _ = characterize_library(lib, ModelRunner(exact, np.random.default_rng(0)), cycles=4,
                                  provenance="exact")
    for g in parse_library(out.to_json()).gaits:
        st = list(g.states)
        assert [t.to_state for t in g.transitions] == st
        for t, frm, to in zip(g.transitions, [st[-1]] + st[:-1], st):
            e = ns.mean[edge_index(frm, to)]
            np.testing.assert_allclose(t.motion, e, atol=1e-3)
            np.testing.assert_allclose(t.covariance, 0.0, atol=1e-6)
        # and they chain to the cycle's motion (entered at states[0], as cycle_motions measures it)
        pose = np.zeros(3)
        for t in g.transitions[1:] + g.transitions[:1]:
            pose = se2.compose(pose, np.array(t.motion))
        np.testing.assert_allclose(pose, g.motion, atol=2e-3)
