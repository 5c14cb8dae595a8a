"""Null-space projection of the constrained Lagrangian model to the reduced model.

Dissertation eqs 9-11 and 14-24. The admissible velocities are ``q_dot = S(q) v_bar`` with
quasi-velocities ``v_bar = [v, omega]`` (forward speed of the axle midpoint and yaw rate);
multiplying eq 12 by ``S^T`` removes the constraint force, and ``q_ddot = S v_bar_dot +
S_dot v_bar`` gives the reduced dynamics ``M_bar v_bar_dot + V_bar = E_bar tau`` (eq 18).
"""

from __future__ import annotations

from functools import cache

import sympy as sp

from derive import lagrangian as lg
from derive.symbols import d_dt, omega, omega_dot, tau_l, tau_r, theta, theta_dot, v, v_dot, x, y

v_bar = sp.Matrix([v, omega])
v_bar_dot = sp.Matrix([v_dot, omega_dot])
#: reduced state of eq 22 and its input
state = sp.Matrix([x, y, theta, v, omega])
torque = sp.Matrix([tau_r, tau_l])


@cache
def null_space() -> sp.Matrix:
    """``S(q)`` of eq 9: ``q_dot = S v_bar`` for every velocity that satisfies eq 1.

    Solves ``heading . p_dot = v``, ``v_y = 0``, ``theta_dot = omega`` for ``q_dot`` and
    takes the Jacobian in ``v_bar``.
    """
    forward = (lg.heading.T * lg.point_velocity(0, 0))[0]
    eqs = [forward - v, lg.lateral_velocity(), lg.q_dot[2] - omega]
    sol = sp.solve(eqs, list(lg.q_dot), dict=True)[0]
    q_dot = sp.Matrix([sp.simplify(sol[s]) for s in lg.q_dot])
    return q_dot.jacobian(v_bar)


def on_manifold(expr):
    """Substitute the admissible velocities ``q_dot = S v_bar`` (eq 16) into ``expr``."""
    q_dot = null_space() * v_bar
    return expr.subs(dict(zip(lg.q_dot, q_dot, strict=True)))


@cache
def reduced_mass_matrix() -> sp.Matrix:
    """``M_bar = S^T M S`` (eqs 14-15, 19)."""
    S = null_space()
    return (S.T * lg.mass_matrix() * S).applyfunc(sp.simplify)


@cache
def reduced_velocity_terms() -> sp.Matrix:
    """``V_bar = S^T (M S_dot + V S) v_bar`` (eq 18, left column of eq 19).

    Eq 18 prints ``S^T (M S_dot + V S v_bar)``; the product with ``v_bar`` applies to both
    terms (it comes from ``M S_dot v_bar + V S v_bar``).
    """
    S = null_space()
    S_dot = on_manifold(d_dt(S, {theta: theta_dot}))
    V = on_manifold(lg.coriolis_matrix())
    return (S.T * (lg.mass_matrix() * S_dot + V * S) * v_bar).applyfunc(sp.simplify)


@cache
def reduced_input_matrix() -> sp.Matrix:
    """``E_bar = S^T E`` (eqs 14-15, right side of eq 19)."""
    return (null_space().T * lg.input_matrix()).applyfunc(sp.simplify)


@cache
def constraint_check() -> sp.Matrix:
    """``A(q) S(q)``, which must vanish identically (eq 10)."""
    return (lg.constraint_matrix() * null_space()).applyfunc(sp.simplify)


@cache
def quasi_velocity_rates() -> sp.Matrix:
    """``v_bar_dot = M_bar^{-1} (E_bar tau - V_bar)`` (eq 20, last two rows of eq 23)."""
    Mb = reduced_mass_matrix()
    rhs = reduced_input_matrix() * torque - reduced_velocity_terms()
    return (Mb.inv() * rhs).applyfunc(sp.simplify)


@cache
def reduced_dynamics() -> sp.Matrix:
    """State derivative ``f(x, u)`` of the reduced model, ``x = [x, y, theta, v, omega]``,
    ``u = [tau_r, tau_l]`` (eqs 20-24)."""
    return sp.Matrix.vstack(null_space() * v_bar, quasi_velocity_rates())


@cache
def torque_from_rates() -> sp.Matrix:
    """Inverse dynamics ``tau = E_bar^{-1} (M_bar v_bar_dot + V_bar)`` (eq 19 solved for tau)."""
    Eb = reduced_input_matrix()
    rhs = reduced_mass_matrix() * v_bar_dot + reduced_velocity_terms()
    return (Eb.inv() * rhs).applyfunc(sp.simplify)


@cache
def constraint_multiplier() -> sp.Expr:
    """Constraint force ``lambda`` of eq 12 on the admissible motion, given state and torque.

    Solves eq 12 together with the differentiated constraint ``A q_ddot + A_dot q_dot = 0``
    for ``q_ddot`` and ``lambda``, then substitutes ``q_dot = S v_bar``. It is the lateral
    force the wheels must carry to prevent side slip (compare with a friction limit).
    """
    A = lg.constraint_matrix()
    M, V, E = lg.mass_matrix(), lg.coriolis_matrix(), lg.input_matrix()
    A_dot = d_dt(A, {theta: lg.q_dot[2]})
    # [[M, A^T], [A, 0]] [q_ddot; lambda] = [E tau - V q_dot; -A_dot q_dot]
    kkt = sp.Matrix.vstack(sp.Matrix.hstack(M, A.T), sp.Matrix.hstack(A, sp.zeros(1, 1)))
    rhs = sp.Matrix.vstack(E * lg.tau - V * lg.q_dot, -A_dot * lg.q_dot)
    solution = on_manifold(kkt).LUsolve(on_manifold(rhs))
    return sp.simplify(solution[3])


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
