"""Euler circuits, and turning a pose track into primitives that learn back to the truth."""
from pathlib import Path

import numpy as np
import pytest

from terresoro import se2
from terresoro.gaits.characterize import ModelRunner
from terresoro.gaits.euler import (check_circuit, cut_times_from_starts, euler_circuit, poses_at,
                                   primitives_from_poses, primitives_from_track)
from terresoro.primitives import N_EDGES, PrimitivesTable, learn, path_edges, read_primitives

DATA = Path(__file__).resolve().parents[2] / "data" / "primitives"


@pytest.mark.parametrize("seed", range(6))
def test_circuit_visits_every_edge_exactly_once(seed):
    c = euler_circuit(seed=seed)
    assert len(c) == 241 and c[0] == c[-1]
    edges = path_edges(c)
    assert sorted(edges) == list(range(N_EDGES))
    check_circuit(c)


def test_circuits_are_randomised_by_seed_and_start_is_honoured():
    a, b = euler_circuit(seed=1), euler_circuit(seed=2)
    assert a != b
    assert euler_circuit(seed=1) == a                # reproducible
    assert euler_circuit(seed=5, start=9)[0] == 9
    starts = {euler_circuit(seed=s)[0] for s in range(20)}
    assert len(starts) > 5                           # the start state is random too


def test_check_circuit_rejects_a_repeated_edge():
    c = euler_circuit(seed=0)
    bad = c[:3] + c[1:3] + c[5:]                      # walks one edge twice and skips another
    with pytest.raises(ValueError):
        check_circuit(bad)


def _track_from_rest_poses(rest, dt_transition=0.45, rate_hz=30.0, t0=12.0):
    """A 30 Hz track, linear in x, y and unwrapped theta between rest poses, that also holds a
    sample at each rest time (so cutting there is exact; between samples it would interpolate)."""
    n = len(rest)
    t_rest = t0 + dt_transition * np.arange(n)
    t = np.union1d(np.arange(t_rest[0] - 0.2, t_rest[-1] + 0.2, 1.0 / rate_hz), t_rest)
    th = np.unwrap(rest[:, 2])
    track = np.stack([np.interp(t, t_rest, rest[:, 0]), np.interp(t, t_rest, rest[:, 1]),
                      se2.wrap_angle(np.interp(t, t_rest, th))], axis=-1)
    return t_rest, t, track


def test_cutting_a_track_recovers_the_body_frame_motions_exactly():
    rng = np.random.default_rng(3)
    states = euler_circuit(seed=3)
    truth = rng.normal([0.3, -0.1, 0.05], [0.3, 0.3, 0.4], size=(240, 3))   # big rotations: crosses +-pi
    rest = [np.array([50.0, 40.0, 3.0])]
    for d in truth:
        rest.append(se2.compose(rest[-1], d))
    rest = np.array(rest)
    t_rest, t, track = _track_from_rest_poses(rest)
    # The firmware reports when each transition starts; the robot is at rest in state k then.
    cuts = cut_times_from_starts(t_rest[:-1], 0.45)
    np.testing.assert_allclose(cuts, t_rest)
    table = primitives_from_track(states, cuts, t, track, trial=4)
    assert (table.trial == 4).all() and table.edge.tolist() == path_edges(states)
    np.testing.assert_allclose(table.motion[:, :2], truth[:, :2], atol=1e-9)
    np.testing.assert_allclose(se2.wrap_angle(table.motion[:, 2] - truth[:, 2]), 0, atol=1e-9)


def test_track_errors_are_clear():
    t = np.array([0.0, 1.0, 2.0])
    poses = np.zeros((3, 3))
    with pytest.raises(ValueError, match="outside the pose track"):
        poses_at(t, poses, [0.5, 2.5])
    with pytest.raises(ValueError, match="strictly increasing"):
        poses_at([0.0, 0.0, 1.0], poses, [0.5])
    with pytest.raises(ValueError, match="one cut time per state"):
        primitives_from_track([0, 1, 2], [0.0, 1.0], t, poses)


def test_learned_primitives_from_simulated_tours_match_the_truth():
    """Truth: the EdgeModel learned from the measured data. 20 simulated tours, learned back.

    Tolerances: every mean within 5 standard errors (sigma/sqrt(20)), the standard errors'
    RMS z-score within 15 % of 1, and each learned variance within the 99.99 % chi-square range
    aggregated as: median ratio learned/true variance within 0.8..1.2.
    """
    truth = learn(read_primitives(DATA / "terresoro-ns.csv"))
    runner = ModelRunner(truth, np.random.default_rng(11))
    trials = 20
    tables = []
    for k in range(trials):
        c = euler_circuit(seed=100 + k)
        tables.append(primitives_from_poses(c, runner(c), trial=k + 1))
    learned = learn(PrimitivesTable.concat(tables))
    assert (learned.count == trials).all()
    var = np.stack([truth.cov[:, i, i] for i in range(3)], axis=1)
    z = (learned.mean - truth.mean) / np.sqrt(var / trials)
    assert np.abs(z).max() < 5.0
    assert 0.85 < np.sqrt((z ** 2).mean()) < 1.15
    lvar = np.stack([learned.cov[:, i, i] for i in range(3)], axis=1)
    assert 0.8 < np.median(lvar / var) < 1.2
