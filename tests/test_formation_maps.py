"""Formation geometry: measurement inverts the reference; heading and flat forms agree."""

from __future__ import annotations

import numpy as np

from flatsim import model

from conftest import random_flat, random_states


def flat_heading_jet(jet: np.ndarray) -> np.ndarray:
    """theta, theta', theta'', theta''' of a flat jet (n, 5, 2) by finite-free algebra:
    theta' = (F1' F2'' - F2' F1'') / |F'|^2 and its derivatives via complex logs."""
    z = [jet[:, k, 0] + 1j * jet[:, k, 1] for k in range(5)]
    # theta = Im log z1; derivatives of log z1: w1 = z2/z1, w2 = z3/z1 - w1^2, ...
    w1 = z[2] / z[1]
    w2 = z[3] / z[1] - w1**2
    w3 = z[4] / z[1] - 3 * w1 * z[3] / z[1] + 2 * w1**3
    return np.stack([np.angle(z[1]), w1.imag, w2.imag, w3.imag], axis=-1)


def test_reference_from_heading_equals_flat_form(rng):
    jet = random_flat(rng, 100, 5)
    l_phi = np.column_stack([rng.uniform(0.2, 2, 100), rng.uniform(-1, 1, 100)])
    by_flat = model.formation_reference_flat(jet, l_phi)
    by_heading = model.formation_reference(jet[:, :4], flat_heading_jet(jet), l_phi)
    np.testing.assert_allclose(by_heading, by_flat, rtol=1e-9, atol=1e-9)


def test_measure_inverts_reference(rng):
    n = 200
    leader = random_states(rng, n)[:, :3]
    l_phi = np.column_stack([rng.uniform(0.1, 3, n), rng.uniform(-3.1, 3.1, n)])
    jet = np.zeros((n, 3, 2))
    jet[:, 0] = leader[:, :2]
    heading = np.column_stack([leader[:, 2], np.zeros((n, 2))])
    ref = model.formation_reference(jet, heading, l_phi)[:, 0]
    np.testing.assert_allclose(model.formation_measure(leader, ref), l_phi, atol=1e-12)


def test_table5_follower2_is_placed_by_its_l_phi():
    """Table 5: follower 2 starts at (-1.03, -0.22) for l = 1.054, phi = 0.2109, leader at rest at 0."""
    got = model.formation_measure([0.0, 0.0, 0.0], [-1.03, -0.22])
    np.testing.assert_allclose(got, [1.054, 0.2109], atol=2e-3)


def test_torque_decouple_realises_requested_jerk(rng):
    """Differentiating F'' = J(theta, v) [a, omega] with the returned rates gives mu."""
    x = random_states(rng, 50)
    a = rng.uniform(-1, 1, 50)
    mu = rng.uniform(-1, 1, (50, 2))
    a_dot, w_dot = model.torque_decouple(x, a, mu, 0.0).T
    th, v, w = x[:, 2], x[:, 3], x[:, 4]
    c, s = np.cos(th), np.sin(th)
    # F'' = a [c, s] + v w [-s, c];  d/dt with theta' = w, v' = a, a' = a_dot, w' = w_dot
    jerk1 = a_dot * c - a * s * w - (a * w + v * w_dot) * s - v * w**2 * c
    jerk2 = a_dot * s + a * c * w + (a * w + v * w_dot) * c - v * w**2 * s
    np.testing.assert_allclose(np.column_stack([jerk1, jerk2]), mu, rtol=1e-10, atol=1e-12)
