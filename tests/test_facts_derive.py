"""derive's model and flatness modules against hand-derived expressions (issue 18, mutation shards of
derive/lagrangian.py, derive/projection.py, derive/flatness.py).

Every expected expression is written here from the mechanics, not printed by the code:
the velocity of a body point ``a`` ahead and ``l`` to the left of the axle midpoint; the
kinetic energy and inertia matrix of eq 13 (König); the traction forces and the
no-side-slip constraint of eqs 1-2; the unicycle null space of eq 9; eq 39 heading and
speed. The uncached helpers are called directly (the cached results of a test process are
shared by the mutants forked from it).
"""

from __future__ import annotations

import sympy as sp

from derive import flatness as fl
from derive import lagrangian as lg
from derive import projection as pj
from derive.symbols import F, I, b, d, m, omega, r, tau_l, tau_r, theta, theta_dot, u_bar, v, x, x_dot, y, y_dot

c, s = sp.cos(theta), sp.sin(theta)


def _zero(expr) -> bool:
    return sp.simplify(sp.expand(expr)) == 0 if not isinstance(expr, sp.MatrixBase) else all(
        sp.simplify(sp.expand(e)) == 0 for e in expr)


def test_point_velocity_of_a_body_point():
    a, l = sp.symbols("a l", real=True)
    expected = sp.Matrix([x_dot - a * theta_dot * s - l * theta_dot * c, y_dot + a * theta_dot * c - l * theta_dot * s])
    assert _zero(lg.point_velocity(a, l) - expected)
    assert lg.point_velocity(0, 0) == sp.Matrix([x_dot, y_dot])


def test_kinetic_energy_and_mass_matrix_of_eq13():
    T = (m * (x_dot**2 + y_dot**2 + 2 * d * theta_dot * (-x_dot * s + y_dot * c) + d**2 * theta_dot**2)
         + I * theta_dot**2) / 2
    assert _zero(lg.kinetic_energy.__wrapped__() - T)
    M = sp.Matrix([[m, 0, -m * d * s], [0, m, m * d * c], [-m * d * s, m * d * c, I + m * d**2]])
    assert _zero(lg.mass_matrix() - M)


def test_velocity_terms_and_coriolis_matrix():
    h = sp.Matrix([-m * d * theta_dot**2 * c, -m * d * theta_dot**2 * s, 0])
    assert _zero(lg.coriolis_vector() - h)
    V = sp.Matrix([[0, 0, -m * d * theta_dot * c], [0, 0, -m * d * theta_dot * s], [0, 0, 0]])
    assert _zero(lg.coriolis_matrix() - V)


def test_traction_forces_and_the_constraint():
    Q = sp.Matrix([(tau_r + tau_l) * c, (tau_r + tau_l) * s, b * (tau_r - tau_l)]) / r
    assert _zero(lg.generalized_forces() - Q)
    assert _zero(lg.input_matrix() - sp.Matrix([[c, c], [s, s], [b, -b]]) / r)
    assert _zero(lg.lateral_velocity.__wrapped__() - (-x_dot * s + y_dot * c))
    assert _zero(lg.constraint_matrix.__wrapped__() - sp.Matrix([[s, -c, 0]]))


def test_null_space_and_admissible_velocities():
    S = sp.Matrix([[c, 0], [s, 0], [0, 1]])
    assert _zero(pj.null_space() - S)
    # on the manifold x_dot = v cos, y_dot = v sin, theta_dot = omega
    expr = sp.Matrix([x_dot + 2 * y_dot, theta_dot * x_dot])
    assert _zero(pj.on_manifold(expr) - sp.Matrix([v * c + 2 * v * s, omega * v * c]))
    assert pj.on_manifold(x + y) == x + y  # no velocity: unchanged


def test_reduced_model_of_eqs_19_to_24():
    mb = sp.Matrix([[m, 0], [0, I + m * d**2]])
    assert _zero(pj.reduced_mass_matrix() - mb)
    assert _zero(pj.reduced_velocity_terms() - sp.Matrix([-m * d * omega**2, m * d * v * omega]))
    assert _zero(pj.reduced_input_matrix() - sp.Matrix([[1, 1], [b, -b]]) / r)
    assert _zero(pj.wheel_speeds.__wrapped__() - sp.Matrix([v + b * omega, v - b * omega]) / r)


def test_flat_rows_and_the_kinematic_jet():
    rows = fl.flat_rows(3)
    assert rows.shape == (3, 2) and list(rows.row(0)) == list(F[0]) and list(rows.row(2)) == list(F[2])
    jet = fl._kin_jet()
    assert set(jet) == {x, y, theta, v}
    assert _zero(sp.Matrix([jet[x] - v * c, jet[y] - v * s, jet[theta] - omega, jet[v] - u_bar]))


def test_regularised_inverse_speed_replaces_only_negative_powers_of_v():
    eps = fl.eps
    g = v / (v**2 + eps**2)
    assert sp.simplify(fl._regularise_inverse_speed(3 / v) - 3 * g) == 0
    assert sp.simplify(fl._regularise_inverse_speed(x / v**2 + v) - (x * g**2 + v)) == 0
    assert fl._regularise_inverse_speed(v**2 + 1 / x) == v**2 + 1 / x  # positive powers and other symbols stay


def test_heading_and_speed_from_the_flat_velocity():
    hs = fl._heading_speed_from_flat()
    F1d, F2d = F[1]
    assert hs[theta] == sp.atan2(F2d, F1d) and hs[v] == sp.sqrt(F1d**2 + F2d**2)
    at = {F1d: 0, F2d: 2}
    assert hs[theta].subs(at) == sp.pi / 2 and hs[v].subs(at) == 2
