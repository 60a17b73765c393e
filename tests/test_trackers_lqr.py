"""LQR on the error dynamics (6): the Jacobians against finite differences of eq (6), the compiled
CARE solver against scipy's, the linear closed loop's eigenvalues, and the nonlinear error
dynamics converging under the tracker on a line and a circle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_continuous_are

from nftsm.control.trackers.lqr import (
    LqrSettings,
    error_jacobians,
    linearisation_speed,
    lower_lqr,
    lqr_command,
    lqr_command_diagonal,
    lqr_gain,
    lqr_weights,
    matrix_sign,
    remembered_gain,
    solve_care,
)
from nftsm.dynamics.robot import pose_error_rate

REFERENCES = [(0.5, 0.0), (0.5, 1.25), (2.0, 5.0), (-0.7, 0.3), (0.0, 1.0), (1.0, -2.0), (0.05, 0.0)]
WEIGHTS = [
    (np.diag([1.0, 1.0, 1.0]), np.diag([1.0, 1.0])),
    (np.diag([10.0, 40.0, 2.0]), np.diag([0.5, 0.1])),
    (np.array([[2.0, 0.3, 0.1], [0.3, 1.0, -0.2], [0.1, -0.2, 0.5]]), np.array([[0.4, 0.05], [0.05, 0.2]])),
]


@pytest.mark.parametrize(("v_r", "w_r"), REFERENCES)
def test_the_jacobians_are_those_of_eq_6_at_the_reference(v_r, w_r):
    """Central differences of eq (6) (nftsm.dynamics.robot.pose_error_rate) in the error and
    in the input u = (v - v_r, w - w_r), at e = 0, u = 0."""
    a, b = error_jacobians(v_r, w_r)

    def rate(e, u):
        return np.array(pose_error_rate(e[0], e[1], e[2], v_r + u[0], w_r + u[1], v_r, w_r))

    h = 1e-6
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        column = (rate(step, np.zeros(2)) - rate(-step, np.zeros(2))) / (2 * h)
        assert column == pytest.approx(a[:, j], abs=1e-8)
    for j in range(2):
        step = np.zeros(2)
        step[j] = h
        column = (rate(np.zeros(3), step) - rate(np.zeros(3), -step)) / (2 * h)
        assert column == pytest.approx(b[:, j], abs=1e-8)
    assert np.allclose(rate(np.zeros(3), np.zeros(2)), 0.0)  # the reference is an equilibrium of the error


@pytest.mark.slow
@pytest.mark.parametrize(("v_r", "w_r"), REFERENCES)
@pytest.mark.parametrize("weights", range(len(WEIGHTS)))
def test_the_gain_is_scipys_to_1e_9(v_r, w_r, weights):
    q, r = WEIGHTS[weights]
    a, b = error_jacobians(v_r, w_r)
    expected = np.linalg.solve(r, b.T) @ solve_continuous_are(a, b, q, r)
    k = lqr_gain(v_r, w_r, q, r, 0.01)  # |v_r| >= 0.01 here, or w_r != 0 (v_r = 0 is regularised to 0.01)
    if abs(v_r) < 0.01:
        a, b = error_jacobians(0.01, w_r)
        expected = np.linalg.solve(r, b.T) @ solve_continuous_are(a, b, q, r)
    assert np.linalg.norm(k - expected) <= 1e-9 * np.linalg.norm(expected)
    p = solve_care(a, b, q, r)
    residual = a.T @ p + p @ a - p @ b @ np.linalg.solve(r, b.T) @ p + q
    assert np.abs(residual).max() <= 1e-10 * max(1.0, np.abs(p).max())


@pytest.mark.parametrize(("v_r", "w_r"), REFERENCES)
def test_the_linear_closed_loop_is_stable(v_r, w_r):
    q, r = WEIGHTS[1]
    a, b = error_jacobians(linearisation_speed(v_r, 0.05), w_r)
    eigenvalues = np.linalg.eigvals(a - b @ lqr_gain(v_r, w_r, q, r, 0.05))
    assert eigenvalues.real.max() < 0.0


def test_near_standstill_the_gain_is_that_of_the_regularisation_speed_with_its_sign():
    q, r = WEIGHTS[0]
    assert np.array_equal(lqr_gain(0.0, 0.0, q, r, 0.05), lqr_gain(0.05, 0.0, q, r, 0.05))
    assert np.array_equal(lqr_gain(-0.01, 0.2, q, r, 0.05), lqr_gain(-0.05, 0.2, q, r, 0.05))
    assert np.array_equal(lqr_gain(0.3, 0.2, q, r, 0.05), lqr_gain(0.3, 0.2, q, r, 0.0))
    # without it, at standstill y_e cannot be moved: no stabilising solution, and the solver says so with NaN
    assert np.isnan(lqr_gain(0.0, 0.0, q, r, 0.0)).all()


def test_the_sign_function_of_a_diagonalisable_matrix():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(6, 6))
    eigenvalues = np.array([-3.0, -1.0, -0.2, 0.5, 2.0, 7.0])
    z = v @ np.diag(eigenvalues) @ np.linalg.inv(v)
    w, iterations = matrix_sign(z)
    assert np.allclose(w, v @ np.diag(np.sign(eigenvalues)) @ np.linalg.inv(v), atol=1e-9)
    assert iterations < 20
    w, _ = matrix_sign(np.array([[0.0, 1.0], [-1.0, 0.0]]))  # eigenvalues +-i: no sign
    assert np.isnan(w).all()


def simulate_error(v_r, w_r, error, q, r, duration=20.0, dt=0.01):
    """Eq (6) under the LQR command, RK4: the error dynamics of a constant-speed reference are autonomous."""
    e = np.array(error, dtype=float)

    def rate(e):
        v, w = lqr_command(e[0], e[1], e[2], v_r, w_r, q, r, 0.05)
        return np.array(pose_error_rate(e[0], e[1], e[2], v, w, v_r, w_r))

    norms = []
    for _ in range(int(round(duration / dt))):
        k1 = rate(e)
        k2 = rate(e + 0.5 * dt * k1)
        k3 = rate(e + 0.5 * dt * k2)
        k4 = rate(e + dt * k3)
        e = e + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        norms.append(np.linalg.norm(e))
    return e, np.array(norms)


@pytest.mark.slow
@pytest.mark.parametrize(("v_r", "w_r", "name"), [(0.5, 0.0, "line"), (0.5, 1.25, "circle of 0.4 m")])
def test_the_nonlinear_error_dynamics_converge_under_the_tracker(v_r, w_r, name):
    q, r = lqr_weights([1.0, 4.0, 1.0], [1.0, 1.0])[:2]
    final, norms = simulate_error(v_r, w_r, (0.1, -0.1, 0.2), q, r)
    assert np.linalg.norm(final) < 1e-6, name
    assert norms[-1] < 1e-3 * norms[0]


@pytest.mark.slow
def test_the_command_is_the_reference_minus_the_gain_times_the_error():
    q, r = WEIGHTS[2]
    e = np.array([0.1, -0.05, 0.2])
    k = lqr_gain(0.5, 1.25, q, r, 0.05)
    assert lqr_command(*e, 0.5, 1.25, q, r, 0.05) == pytest.approx(tuple(np.array([0.5, 1.25]) - k @ e), rel=1e-14)
    assert lqr_command(0.0, 0.0, 0.0, 0.5, 1.25, q, r, 0.05) == (0.5, 1.25)
    q, r = WEIGHTS[1]
    assert lqr_command_diagonal(*e, 0.5, 1.25, 10.0, 40.0, 2.0, 0.5, 0.1, 0.05) == lqr_command(*e, 0.5, 1.25, q, r, 0.05)


def test_a_lateral_error_to_the_left_turns_the_robot_left():
    """y_e > 0: the reference is to the robot's left, so w > w_r (the sign convention, checked
    against the geometry rather than the algebra)."""
    q, r = WEIGHTS[0]
    v, w = lqr_command(0.0, 0.1, 0.0, 0.5, 0.0, q, r, 0.05)
    assert w > 0.0
    v, w = lqr_command(0.1, 0.0, 0.0, 0.5, 0.0, q, r, 0.05)  # the reference ahead: speed up
    assert v > 0.5 and w == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(("q", "r", "v_min", "message"), [
    ([1.0, 1.0], [1.0, 1.0], 0.05, r"q must be 3 diagonal entries or a \(3, 3\) matrix; got shape \(2,\)"),
    ([1.0, 0.0, 1.0], [1.0, 1.0], 0.05, "q must be positive definite"),
    ([1.0, 1.0, 1.0], [[1.0, 0.5], [0.0, 1.0]], 0.05, "r must be symmetric"),
    ([1.0, 1.0, math.nan], [1.0, 1.0], 0.05, "q must be finite"),
    ([1.0, 1.0, 1.0], [1.0, 1.0], 0.0, "v_min must be a positive speed"),
])
def test_bad_weights_are_refused_by_name(q, r, v_min, message):
    with pytest.raises(ValueError, match=message):
        lqr_weights(q, r, v_min)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from(REFERENCES[:5]), min_size=1, max_size=30))
def test_a_remembered_gain_is_the_computed_gain_bit_for_bit(keys):
    """Any sequence of reference speeds, repeats and evictions included: the block's memory gives
    what lqr_gain computes, and only a key it has not remembered is computed."""
    weights = LqrSettings(q_x=10.0, q_y=40.0, q_theta=2.0, r_v=0.5, r_w=0.1)
    block = np.asarray(lower_lqr(weights, None))
    q, r = np.diag([10.0, 40.0, 2.0]), np.diag([0.5, 0.1])
    for v_r, w_r in keys:
        held = {(block[i], block[i + 1]) for i in range(7, block.size, 8)}
        before = block.copy()
        start = remembered_gain(v_r, w_r, block)
        assert np.array_equal(block[start:start + 6], lqr_gain(v_r, w_r, q, r, 0.05).reshape(-1))
        assert np.array_equal(block[:6], before[:6])  # the settings are never written
        if (v_r, w_r) in held:
            assert np.array_equal(block, before, equal_nan=True)
