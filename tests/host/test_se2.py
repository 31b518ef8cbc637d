"""SE(2) helpers against worked cases (including clockwise motions) and algebraic laws."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from terresoro import se2

D = math.radians


def test_compose_worked_cases():
    # facing +y, step 1 forward and 2 to the left (body frame) -> 1 up, 2 to the left in the world
    assert np.allclose(se2.compose([5.0, 5.0, D(90)], [1.0, 2.0, 0.0]), [3.0, 6.0, D(90)])
    # counter-clockwise quarter turns: forward 1 then turn +90 deg, twice
    q = se2.compose([0, 0, 0], [1.0, 0.0, D(90)])
    assert np.allclose(q, [1.0, 0.0, D(90)])
    assert np.allclose(se2.compose(q, [1.0, 0.0, D(90)]), [1.0, 1.0, D(180) - 2 * math.pi])


def test_compose_clockwise_gait():
    # a clockwise gait: forward 1, turn -90 deg; twice -> (1, -1) facing -x (= -180 deg, wrapped)
    q = se2.compose([0, 0, 0], [1.0, 0.0, D(-90)])
    assert np.allclose(q, [1.0, 0.0, D(-90)])
    q = se2.compose(q, [1.0, 0.0, D(-90)])
    assert np.allclose(q[:2], [1.0, -1.0])
    assert math.isclose(abs(q[2]), math.pi)
    # four cycles close the square
    assert np.allclose(se2.power([1.0, 0.0, D(-90)], 4), [0, 0, 0], atol=1e-12)


def test_power_clockwise_matches_hand_sum():
    # dtheta = -30 deg, 3 cycles of (1, 0): positions 0 -> (1,0) -> (1+cos30, -sin30) -> +(cos60, -sin60)
    x = 1 + math.cos(D(30)) + math.cos(D(60))
    y = -math.sin(D(30)) - math.sin(D(60))
    assert np.allclose(se2.power([1.0, 0.0, D(-30)], 3), [x, y, D(-90)])


def test_inverse_and_between():
    a = np.array([2.0, -1.0, D(37)])
    b = np.array([-4.0, 3.0, D(-120)])
    assert np.allclose(se2.compose(a, se2.inverse(a)), 0, atol=1e-12)
    assert np.allclose(se2.compose(a, se2.between(a, b)), b)


def test_wrap_angle_range():
    th = se2.wrap_angle(np.array([math.pi, -math.pi, 3 * math.pi, 0.1]))
    assert np.all(th >= -math.pi) and np.all(th < math.pi)
    assert np.allclose(th, [-math.pi, -math.pi, -math.pi, 0.1])


def test_compose_broadcasts():
    poses = np.array([[0, 0, 0], [1, 1, D(90)]], dtype=float)
    out = se2.compose(poses, np.array([1.0, 0.0, 0.0]))
    assert np.allclose(out, [[1, 0, 0], [1, 2, D(90)]])


motion = st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-0.5, 0.5))


@settings(max_examples=60, deadline=None)
@given(motion, st.integers(0, 60))
def test_power_equals_repeated_compose(delta, n):
    q = np.zeros(3)
    for _ in range(n):
        q = se2.compose(q, delta)
    p = se2.power(delta, n)
    assert np.allclose(p[:2], q[:2], atol=1e-9)
    assert math.isclose(math.cos(p[2] - q[2]), 1.0, abs_tol=1e-12)


@pytest.mark.parametrize("n", [0, 1, 7])
def test_power_of_pure_translation(n):
    assert np.allclose(se2.power([0.5, -0.25, 0.0], n), [0.5 * n, -0.25 * n, 0.0])


def test_power_with_tiny_turn_does_not_cancel():
    # (1 - e^{int}) / (1 - e^{it}) loses all digits at t = 1e-9; the closed form must not
    assert np.allclose(se2.power([0.0, 1.0, 1e-9], 3), [-3e-9, 3.0, 3e-9], atol=1e-12)
    assert np.allclose(se2.power([0.5, 0.0, 0.0], 4), [2.0, 0.0, 0.0])


def test_powers_lists_every_cycle():
    delta = [0.538, -0.015, math.radians(-2.37)]
    got = se2.powers(delta, 25)
    assert got.shape == (25, 3)
    for n in (1, 2, 13, 25):
        assert np.allclose(got[n - 1], se2.power(delta, n))
