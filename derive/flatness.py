"""Differential flatness of the robot with flat outputs ``F = (x, y)``.

Dissertation eqs 35-40 for the kinematic model extended with ``v`` as a state (eq 37),
and the same construction carried one derivative further for the torque model of
eqs 22-24 (which the dissertation does not do). All maps take the forward branch
``v = |F'| > 0``; at ``v = 0`` the heading is not a function of ``F'`` (the diffeomorphism
is singular there, as eq 38's determinant ``v`` shows).
"""

from __future__ import annotations

from functools import cache

import sympy as sp

from derive import projection as pj
from derive.symbols import (
    F,
    d_dt,
    flat_jet_derivatives,
    omega,
    omega_dot,
    tau_l,
    tau_r,
    theta,
    u_bar,
    v,
    v_dot,
    x,
    y,
)

#: extended kinematic state and input (eq 37)
kin_state = sp.Matrix([x, y, theta, v])
kin_input = sp.Matrix([u_bar, omega])
#: decoupled new inputs delta = F'' (eqs 51-52) and their rates
delta = sp.Matrix(sp.symbols("delta_1 delta_2", real=True))
delta_dot = sp.Matrix(sp.symbols("delta_1_dot delta_2_dot", real=True))
#: regularisation speed of the decoupling inverse
eps = sp.Symbol("epsilon", positive=True)
#: dynamic extension of the torque model: a = v_dot as a state, its rate as a new input
a, a_dot = sp.symbols("a a_dot", real=True)
#: desired flat jerk F''' (new input of the torque-level linearisation)
mu = sp.Matrix(sp.symbols("mu_1 mu_2", real=True))

FLAT_JET = flat_jet_derivatives(F)


def flat_rows(n: int) -> sp.Matrix:
    """The flat jet ``F, F', ...`` as an ``n x 2`` matrix (row k = k-th derivative)."""
    return sp.Matrix([list(F[k]) for k in range(n)])


@cache
def kinematic_dynamics() -> sp.Matrix:
    """Extended kinematic model ``[x, y, theta, v]' = [v cos, v sin, omega, u_bar]`` (eq 37)."""
    return sp.Matrix([*pj.null_space()[:2, 0] * v, omega, u_bar])


def _kin_jet() -> dict:
    """Time derivatives of the extended kinematic state (eq 37)."""
    return dict(zip(kin_state, kinematic_dynamics(), strict=True))


@cache
def flat_velocity() -> sp.Matrix:
    """``F' = v [cos theta, sin theta]`` (eq 36)."""
    return d_dt(sp.Matrix([x, y]), _kin_jet())


@cache
def decoupling_matrix() -> sp.Matrix:
    """``J`` with ``F'' = J [u_bar, omega]`` (eq 38), singular exactly when ``v = 0``."""
    F_ddot = d_dt(flat_velocity(), _kin_jet())
    return F_ddot.jacobian(kin_input).applyfunc(sp.simplify)


def _regularise_inverse_speed(expr: sp.Expr) -> sp.Expr:
    """Replace every ``v^-n`` by ``(v / (v^2 + epsilon^2))^n`` (bounded at rest)."""

    def is_inverse_speed(e: sp.Expr) -> bool:
        return e.is_Pow and e.base == v and e.exp.is_negative

    return expr.replace(is_inverse_speed, lambda p: (v / (v**2 + eps**2)) ** (-p.exp))


@cache
def torque_decouple() -> sp.Matrix:
    """Third-order linearisation of the torque model with the dynamic extension ``a = v_dot``.

    Not in the dissertation (which designs on the kinematic model). With state
    ``[x, y, theta, v, omega]`` and ``a``: ``F'' = J [a, omega]`` and
    ``F''' = J [a_dot, omega_dot] + (terms in a, omega)``; solving ``F''' = mu`` gives
    ``[a_dot, omega_dot]`` (``1/v`` regularised as in :func:`decouple_inverse`). The torques
    then follow from eq 19 with ``v_dot = a``.
    """
    jet = {**_kin_jet(), v: a, a: a_dot, omega: omega_dot}
    F_ddot = decoupling_matrix() * sp.Matrix([a, omega])
    F_dddot = d_dt(F_ddot, jet)
    unknowns = sp.Matrix([a_dot, omega_dot])
    Jm = F_dddot.jacobian(unknowns)
    rest = (F_dddot - Jm * unknowns).applyfunc(sp.expand)
    sol = Jm.inv().applyfunc(sp.simplify) * (mu - rest)
    return sol.applyfunc(lambda e: sp.simplify(_regularise_inverse_speed(sp.expand(e))))


def _heading_speed_from_flat() -> dict:
    """``theta = atan2(F2', F1')``, ``v = |F'|``: eq 36 solved on the forward branch (eq 39)."""
    F1d, F2d = F[1]
    return {theta: sp.atan2(F2d, F1d), v: sp.sqrt(F1d**2 + F2d**2)}


@cache
def kinematic_flat_to_state() -> tuple[sp.Matrix, sp.Matrix]:
    """State ``[x, y, theta, v]`` and input ``[u_bar, omega]`` from ``F, F', F''`` (eq 39).

    ``[u_bar, omega] = J^{-1} F''`` with ``J`` of eq 38 evaluated at the flat heading and
    speed.
    """
    hs = _heading_speed_from_flat()
    state = sp.Matrix([F[0][0], F[0][1], hs[theta], hs[v]])
    J = decoupling_matrix().subs(hs)
    inputs = (J.inv() * sp.Matrix(F[2])).applyfunc(sp.simplify)
    return state, inputs


@cache
def kinematic_state_to_flat() -> sp.Matrix:
    """``F, F', F''`` from the extended state and input (eq 40, corrected sign): 3 x 2."""
    F_dot = flat_velocity()
    F_ddot = decoupling_matrix() * kin_input
    return sp.Matrix.vstack(sp.Matrix([[x, y]]), F_dot.T, F_ddot.T).applyfunc(sp.expand)


@cache
def decouple_inverse() -> sp.Matrix:
    """Regularised inverse of eq 38: inputs ``[u_bar, omega]`` that realise ``F'' = delta``.

    ``J^{-1} = diag(1, 1/v) R(theta)^T``; the one singular factor ``1/v`` is replaced by
    ``v / (v^2 + epsilon^2)``, exact as ``epsilon -> 0`` and bounded at ``v = 0`` (the
    plan starts at rest, where eq 38 is singular). ``u_bar`` is not regularised, so a robot
    at rest still accelerates along its heading.
    """
    J_inv = decoupling_matrix().inv().applyfunc(sp.simplify)
    return (J_inv.applyfunc(_regularise_inverse_speed) * delta).applyfunc(sp.simplify)


@cache
def decouple_inverse_rate() -> sp.Matrix:
    """Time derivative of :func:`decouple_inverse` along eq 37 driven by its own output.

    Given ``delta`` and ``delta_dot`` this is ``[u_bar_dot, omega_dot]``: what a leader
    broadcasts so that followers can build eq 30's ``theta_ddot`` exactly.
    """
    inputs = decouple_inverse()
    jet = {
        x: v * sp.cos(theta),
        y: v * sp.sin(theta),
        theta: inputs[1],
        v: inputs[0],
        delta[0]: delta_dot[0],
        delta[1]: delta_dot[1],
    }
    return d_dt(inputs, jet, constants=(eps,)).applyfunc(sp.simplify)


@cache
def flat_to_state() -> tuple[sp.Matrix, sp.Matrix]:
    """State ``[x, y, theta, v, omega]`` and torques ``[tau_r, tau_l]`` from ``F..F'''``.

    The torque-model extension of eq 39: ``theta, v, omega`` as there, ``v_dot = u_bar``,
    ``omega_dot`` by differentiating ``omega(F', F'')`` once more, and the torques from the
    inverse reduced dynamics (eq 19 solved for ``tau``).
    """
    kin_state_flat, kin_input_flat = kinematic_flat_to_state()
    om = kin_input_flat[1]
    om_dot = sp.simplify(d_dt(om, FLAT_JET))
    state = sp.Matrix([*kin_state_flat, om])
    rates = {v: state[3], omega: om, v_dot: kin_input_flat[0], omega_dot: om_dot}
    tau = pj.torque_from_rates().subs(rates).applyfunc(sp.simplify)
    return state, tau


@cache
def state_to_flat() -> sp.Matrix:
    """``F, F', F''`` (3 x 2) from the torque-model state and the wheel torques.

    Eq 40 with ``u_bar = v_dot`` taken from the reduced dynamics (eq 23, derived).
    """
    rows = kinematic_state_to_flat()
    v_rate = pj.quasi_velocity_rates()[0]
    return rows.subs(u_bar, v_rate).applyfunc(sp.expand)


@cache
def identity_residuals() -> dict[str, sp.Matrix]:
    """Residuals of eq 34 ``d/dt alpha(F) - f(alpha, beta)`` and of the round trip.

    Each must simplify to zero for ``F' != 0``; computed by the derivation and reported in
    the generated equations.
    """
    out: dict[str, sp.Matrix] = {}
    ks, ki = kinematic_flat_to_state()
    sub_k = dict(zip([*kin_state, *kin_input], [*ks, *ki], strict=True))
    out["kinematic eq 34"] = d_dt(ks, FLAT_JET) - kinematic_dynamics().subs(sub_k)
    out["kinematic round trip F -> (x, u) -> F"] = kinematic_state_to_flat().subs(sub_k) - flat_rows(3)
    s, tau = flat_to_state()
    sub_d = dict(zip([*pj.state, tau_r, tau_l], [*s, *tau], strict=True))
    out["torque model eq 34"] = d_dt(s, FLAT_JET) - pj.reduced_dynamics().subs(sub_d)
    out["torque model round trip F -> (x, tau) -> F"] = state_to_flat().subs(sub_d) - flat_rows(3)
    return {k: v_.applyfunc(sp.simplify) for k, v_ in out.items()}
