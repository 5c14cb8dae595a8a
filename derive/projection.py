"""Null-space projection of the constrained Lagrangian model to the reduced model.

Dissertation eqs 9-11 and 14-24. The admissible velocities are ``q_dot = S(q) v_bar`` with
quasi-velocities ``v_bar = [v, omega]`` (forward speed of the axle midpoint and yaw rate);
multiplying eq 12 by ``S^T`` removes the constraint force, and ``q_ddot = S v_bar_dot +
S_dot v_bar`` gives the reduced dynamics ``M_bar v_bar_dot + V_bar = E_bar tau`` (eq 18).
Every step is the generic :mod:`derive.models.lagrange` run on the differential drive's
spec (:mod:`derive.models.diffdrive`); this module keeps the dissertation's names.
"""

from __future__ import annotations

from functools import cache

import sympy as sp

from derive import lagrangian as lg
from derive.models import lagrange
from derive.symbols import omega, omega_dot, tau_l, tau_r, theta, v, v_dot, x, y

v_bar = sp.Matrix([v, omega])
v_bar_dot = sp.Matrix([v_dot, omega_dot])
#: reduced state of eq 22 and its input
state = sp.Matrix([x, y, theta, v, omega])
torque = sp.Matrix([tau_r, tau_l])


def _spec():
    from derive.models.diffdrive import SPEC

    return SPEC


def null_space() -> sp.Matrix:
    """``S(q)`` of eq 9: ``q_dot = S v_bar`` for every velocity that satisfies eq 1.

    Solves the constraint ``A q_dot = 0`` (eq 1) with ``v = heading . p_dot`` and
    ``omega = theta_dot`` for ``q_dot`` and takes the Jacobian in ``v_bar``
    (:func:`derive.models.pipeline.null_space`, cached in :func:`derive.models.lagrange.null_space`).
    """
    return lagrange.null_space(_spec())


def on_manifold(expr):
    """Substitute the admissible velocities ``q_dot = S v_bar`` (eq 16) into ``expr``."""
    return lagrange.on_manifold(_spec(), expr)


def reduced_mass_matrix() -> sp.Matrix:
    """``M_bar = S^T M S`` (eqs 14-15, 19)."""
    return lagrange.reduced_mass_matrix(_spec())


def reduced_velocity_terms() -> sp.Matrix:
    """``V_bar = S^T (M S_dot + V S) v_bar`` (eq 18, left column of eq 19).

    Eq 18 prints ``S^T (M S_dot + V S v_bar)``; the product with ``v_bar`` applies to both
    terms (it comes from ``M S_dot v_bar + V S v_bar``).
    """
    return lagrange.reduced_velocity_terms(_spec())


def reduced_input_matrix() -> sp.Matrix:
    """``E_bar = S^T E`` (eqs 14-15, right side of eq 19)."""
    return lagrange.reduced_input_matrix(_spec())


@cache
def constraint_check() -> sp.Matrix:
    """``A(q) S(q)``, which must vanish identically (eq 10)."""
    return (lg.constraint_matrix() * null_space()).applyfunc(sp.simplify)


def quasi_velocity_rates() -> sp.Matrix:
    """``v_bar_dot = M_bar^{-1} (E_bar tau - V_bar)`` (eq 20, last two rows of eq 23)."""
    return lagrange.quasi_velocity_rates(_spec())


def reduced_dynamics() -> sp.Matrix:
    """State derivative ``f(x, u)`` of the reduced model, ``x = [x, y, theta, v, omega]``,
    ``u = [tau_r, tau_l]`` (eqs 20-24)."""
    return lagrange.reduced_dynamics(_spec())


def torque_from_rates() -> sp.Matrix:
    """Inverse dynamics ``tau = E_bar^{-1} (M_bar v_bar_dot + V_bar)`` (eq 19 solved for tau)."""
    return lagrange.torque_from_rates(_spec())


def constraint_multiplier() -> sp.Expr:
    """Constraint force ``lambda`` of eq 12 on the admissible motion, given state and torque.

    :func:`derive.models.lagrange.constraint_multipliers` (``lambda`` given the motion) with
    ``v_bar_dot`` of eq 20. It is the lateral force the
    wheels must carry to prevent side slip (compare with a friction limit).
    """
    spec = _spec()
    rates = dict(zip(lagrange.quasi_rates(spec), lagrange.quasi_velocity_rates(spec), strict=True))
    return sp.simplify(lagrange.constraint_multipliers(spec)[0].subs(rates, simultaneous=True))


@cache
def wheel_speeds() -> sp.Matrix:
    """Wheel spin rates ``[theta_r_dot, theta_l_dot]`` (eq 11).

    Rolling without slip: each wheel's rim speed ``r theta_w_dot`` equals the forward speed
    of its contact point, ``heading . v_w`` on the admissible motion.
    """
    rates = []
    for side in (-lg.b, lg.b):
        rates.append((lg.heading.T * lg.point_velocity(0, side))[0] / lg.r)
    return on_manifold(sp.Matrix(rates)).applyfunc(sp.simplify)
