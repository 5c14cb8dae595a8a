"""Flatness identities, numerically: round trips and exact reproduction by integration."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from flatsim import RobotParams, model
from flatsim.integrate import rk4_stages

from conftest import random_flat, random_params, random_states


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def test_state_to_flat_to_state_is_identity(rng):
    params = random_params(rng, 200)
    x = random_states(rng, 200)
    x[:, 2] = rng.uniform(-10, 10, 200)  # headings beyond (-pi, pi]
    tau = rng.uniform(-1, 1, (200, 2))
    flat = model.state_to_flat(x, tau, params)
    jerk = rng.uniform(-1, 1, (200, 1, 2))  # F''' does not enter the state
    back, _ = model.flat_to_state(np.concatenate([flat, jerk], axis=1), params)
    np.testing.assert_allclose(back[:, [0, 1, 3, 4]], x[:, [0, 1, 3, 4]], rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(wrap(back[:, 2] - x[:, 2]), 0, atol=1e-12)


def test_flat_to_state_to_flat_is_identity(rng):
    params = random_params(rng, 200)
    flat = random_flat(rng, 200, 4)
    x, tau = model.flat_to_state(flat, params)
    np.testing.assert_allclose(model.state_to_flat(x, tau, params), flat[:, :3], rtol=1e-11, atol=1e-12)


def test_kinematic_round_trip(rng):
    flat = random_flat(rng, 200, 3)
    x, u = model.kin_flat_to_state(flat)
    np.testing.assert_allclose(model.kin_state_to_flat(x, u), flat, rtol=1e-11, atol=1e-12)


def test_decouple_realises_requested_acceleration(rng):
    x = random_states(rng, 100)[:, :4]
    delta = rng.uniform(-1, 1, (100, 2))
    u = model.kin_decouple(x, delta, 0.0)
    np.testing.assert_allclose(model.kin_state_to_flat(x, u)[:, 2], delta, rtol=1e-11, atol=1e-13)
    # regularised: bounded at rest, and u_bar still drives along the heading
    x[:, 3] = 0.0
    u0 = model.kin_decouple(x, delta, 0.05)
    assert np.all(np.isfinite(u0)) and np.all(u0[:, 1] == 0)
    np.testing.assert_allclose(u0[:, 0], delta[:, 0] * np.cos(x[:, 2]) + delta[:, 1] * np.sin(x[:, 2]))


def polynomial_flat(coeffs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Rows F..F'''' at times t for polynomial coefficients ``(2, deg+1)`` (highest first)."""
    rows = []
    for k in range(5):
        rows.append(np.stack([np.polyval(np.polyder(c, k) if k else c, t) for c in coeffs], -1))
    return np.stack(rows, axis=-2)


@settings(max_examples=20, deadline=None)  # each example integrates 1500 RK4 steps
@given(seed=st.integers(0, 2**32 - 1))
def test_integrating_flat_torques_reproduces_flat_trajectory(seed):
    """Open-loop torques from flat_to_state drive the torque model exactly along F(t)."""
    rng = np.random.default_rng(seed)
    p = RobotParams(*random_params(rng, 1)[0])
    # quartic with a dominant constant velocity, so that |F'| >= 0.43 on [0, 3]
    heading = rng.uniform(-np.pi, np.pi)
    coeffs = np.zeros((2, 5))
    coeffs[:, :3] = rng.uniform(-1, 1, (2, 3)) * [0.003, 0.01, 0.03]
    coeffs[:, 3] = 1.2 * np.array([np.cos(heading), np.sin(heading)])
    coeffs[:, 4] = rng.uniform(-1, 1, 2)
    T, n = 3.0, 1501
    h = T / (n - 1)
    fine = np.linspace(0, T, 2 * n - 1)  # RK4 stages sit on whole and half steps
    jets = polynomial_flat(coeffs, fine)
    assert np.min(np.linalg.norm(jets[:, 1], axis=-1)) > 0.3
    states, torques = model.flat_to_state(jets, p)
    x = states[0]
    worst = 0.0
    for k in range(n - 1):
        x, _ = rk4_stages(lambda z, tau: model.dynamics(z, tau, p), x, h, *torques[2 * k : 2 * k + 3])
        worst = max(worst, float(np.max(np.abs(x[:2] - jets[2 * k + 2, 0]))))
    assert worst < 1e-6
