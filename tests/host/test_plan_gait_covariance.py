"""Per-cycle covariance propagated from the primitives, against Monte Carlo on the same model."""
import math

import numpy as np
import pytest

from terresoro import se2
from terresoro.gaitlib import load_library
from terresoro.plan.gait_covariance import DEFAULT_PRIMITIVES, cycle_covariance
from terresoro.primitives import cycle_edges, learn, read_many


@pytest.fixture(scope="module")
def model():
    return learn(read_many([DEFAULT_PRIMITIVES]))


@pytest.mark.parametrize("name", ["R", "T1", "T4"])
def test_first_order_matches_monte_carlo(model, name):
    states = load_library()[name].states
    mean, cov = cycle_covariance(states, model)
    rng = np.random.default_rng(7)
    n = 20000
    pose = np.zeros((n, 3))
    for e in cycle_edges(states):
        pose = se2.compose(pose, model.sample(np.full(n, e), rng))
    assert np.allclose(pose.mean(axis=0)[:2], mean[:2], atol=0.02)
    mc = np.cov(pose * [1, 1, 180 / math.pi], rowvar=False)
    assert np.linalg.norm(mc - cov) / np.linalg.norm(mc) < 0.08


def test_reference_library_carries_the_propagated_covariances(model):
    lib = load_library()
    for g in lib.gaits:
        assert g.covariance is not None
        _, cov = cycle_covariance(g.states, model)
        assert np.allclose(g.covariance, cov, atol=2e-6)
        assert np.all(np.linalg.eigvalsh(g.covariance) > 0)
    assert "Covariances: first-order propagation" in lib.provenance
