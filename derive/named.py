"""Compact forms of the emitted maps: results written in named intermediate quantities.

A paper writes a long result in terms of quantities it defines first (the heading, the
speed, the yaw rate, ...). Each function here returns such a form: an ordered ``where``
list ``[(symbol, definition), ...]`` (each definition in the inputs and the earlier
symbols) and the outputs in the inputs and those symbols. The generated code computes the
same quantities under the same names, and ``EQUATIONS.md`` prints them as the "where" list
under each formula, so a reviewer can follow a formula into the code.

Every compact form is built by the derivation (time derivatives along a jet of the named
symbols, eq 19 in the rates, ...), not typed; ``tests/test_symbolic_vs_numeric.py`` holds
each, expanded, against the full expressions of :mod:`derive.flatness` and
:mod:`derive.formation`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from derive import flatness as fl
from derive import formation as fm
from derive import projection as pj
from derive.symbols import (
    F,
    alpha,
    beta,
    d_dt,
    dx_ji,
    dy_ji,
    h_1,
    h_2,
    kappa,
    kappa_ddot,
    kappa_dot,
    l_ref,
    n_1,
    n_2,
    nu_eps,
    nu_eps_dot,
    omega,
    omega_dot,
    phi_ref,
    sigma,
    sigma_ddot,
    sigma_dot,
    theta,
    u_1,
    u_2,
    u_bar,
    v,
    v_dot,
    w_1,
    w_2,
    x,
    y,
)


@dataclass(frozen=True)
class Named:
    """One named intermediate quantity: its symbol, definition and meaning (with units)."""

    symbol: sp.Symbol
    expr: sp.Expr
    meaning: str


Where = tuple[Named, ...]
h = sp.Matrix([h_1, h_2])
n = sp.Matrix([n_1, n_2])


def _dot(a: sp.Matrix, b: sp.Matrix) -> sp.Expr:
    return a[0] * b[0] + a[1] * b[1]


def _frame(angle: sp.Expr, meaning: str = "heading") -> Where:
    """``h = [cos, sin]`` of ``angle`` and the left normal ``n = [-h_2, h_1]``."""
    return (Named(h_1, sp.cos(angle), f"{meaning} vector (x)"), Named(h_2, sp.sin(angle), f"{meaning} vector (y)"),
            Named(n_1, -h_2, "left normal (x)"), Named(n_2, h_1, "left normal (y)"))


def _flat_frame(rows: list[tuple[sp.Symbol, sp.Symbol]]) -> Where:
    """Speed, heading and frame of a flat jet on the forward branch (eq 39)."""
    d1 = sp.Matrix(rows[1])
    return (Named(v, sp.sqrt(d1[0] ** 2 + d1[1] ** 2), "forward speed |F'|, m/s (eq 39)"),
            Named(theta, sp.atan2(d1[1], d1[0]), "heading, rad (eq 39)"),
            Named(h_1, d1[0] / v, "heading vector F'/|F'| (x)"), Named(h_2, d1[1] / v, "heading vector (y)"),
            Named(n_1, -h_2, "left normal (x)"), Named(n_2, h_1, "left normal (y)"))


_NU = Named(nu_eps, v / (v**2 + fl.eps**2), "regularised inverse speed v/(v^2 + epsilon^2), s/m (-> 1/v)")


def _orthonormal(expr: sp.Expr) -> sp.Expr:
    """``expr`` simplified with ``n = [-h_2, h_1]`` and ``h_1^2 + h_2^2 = 1``."""
    expr = sp.expand(sp.expand(expr).subs({n_1: -h_2, n_2: h_1}))
    return sp.expand(expr.subs(h_2**2, 1 - h_1**2))


def _frame_jet() -> dict[sp.Symbol, sp.Expr]:
    """Time derivatives of the frame symbols when the heading turns at ``omega``."""
    return {h_1: omega * n_1, h_2: omega * n_2, n_1: -omega * h_1, n_2: -omega * h_2}


@cache
def flat_to_state() -> tuple[Where, sp.Matrix, sp.Matrix]:
    """State and torques from ``F..F'''`` (eq 39 extended, eq 19): speed, heading, rates, then eq 19."""
    F2 = sp.Matrix(F[2])
    where = (*_flat_frame(F), Named(v_dot, _dot(h, F2), "forward acceleration h . F'' = u_bar, m/s^2 (eq 39)"),
             Named(omega, _dot(n, F2) / v, "yaw rate n . F'' / v, rad/s (eq 39)"))
    # omega' = d/dt (n . F'' / v) along the flat jet (h' = omega n, n' = -omega h, v' = v_dot), then
    # F'' = v_dot h + v omega n (the definitions above) and h, n orthonormal
    jet = {**_frame_jet(), **fl.FLAT_JET, v: v_dot}
    rate = d_dt(_dot(n, F2) / v, jet, constants=())
    frame_f2 = v_dot * h + v * omega * n
    rate = _orthonormal(rate.subs({F[2][0]: frame_f2[0], F[2][1]: frame_f2[1]}))
    where += (Named(omega_dot, sp.collect(sp.factor(rate), [omega]), "yaw acceleration d/dt omega, rad/s^2"),)
    state = sp.Matrix([F[0][0], F[0][1], theta, v, omega])
    return where, state, pj.torque_from_rates()


@cache
def kin_flat_to_state() -> tuple[Where, sp.Matrix, sp.Matrix]:
    """Extended kinematic state and input from ``F, F', F''`` (eq 39)."""
    F2 = sp.Matrix(F[2])
    where = _flat_frame(F)
    return where, sp.Matrix([F[0][0], F[0][1], theta, v]), sp.Matrix([_dot(h, F2), _dot(n, F2) / v])


def _state_rows(rate: sp.Expr) -> sp.Matrix:
    """``F, F', F''`` from the pose, speed, yaw rate and forward acceleration ``rate`` (eqs 36, 38)."""
    return sp.Matrix([[x, y],
                      [v * h_1, v * h_2], [rate * h_1 + v * omega * n_1, rate * h_2 + v * omega * n_2]])


@cache
def kin_state_to_flat() -> tuple[Where, sp.Matrix]:
    """``F, F', F''`` from the extended kinematic state and input (eq 40 corrected)."""
    return _frame(theta), _state_rows(u_bar)


@cache
def state_to_flat() -> tuple[Where, sp.Matrix]:
    """``F, F', F''`` from the torque-model state and torques, ``v'`` from the reduced model (eq 23 derived)."""
    where = (*_frame(theta), Named(v_dot, pj.quasi_velocity_rates()[0], "forward acceleration, m/s^2 (eq 20)"))
    return where, _state_rows(v_dot)


def _decouple_compact(target: sp.Matrix) -> sp.Matrix:
    return sp.Matrix([_dot(h, target), nu_eps * _dot(n, target)])


@cache
def kin_decouple() -> tuple[Where, sp.Matrix]:
    """``[u_bar, omega] = [h . delta, nu_eps n . delta]``: eq 38 inverted, ``1/v`` regularised."""
    return (*_frame(theta), _NU), _decouple_compact(fl.delta)


@cache
def kin_decouple_rate() -> tuple[Where, sp.Matrix]:
    """d/dt of :func:`kin_decouple` along eq 37 driven by its own output (``theta' = omega``, ``v' = u_bar``)."""
    out = _decouple_compact(fl.delta)
    nu_rate = sp.factor(sp.diff(_NU.expr, v)) * u_bar
    where = (*_frame(theta), _NU, Named(u_bar, out[0], "forward acceleration command (kin_decouple), m/s^2"),
             Named(omega, out[1], "yaw rate command (kin_decouple), rad/s"),
             Named(nu_eps_dot, nu_rate, "rate of nu_eps along v' = u_bar, 1/m"))
    jet = {**_frame_jet(), nu_eps: nu_eps_dot, fl.delta[0]: fl.delta_dot[0], fl.delta[1]: fl.delta_dot[1]}
    return where, d_dt(out, jet, constants=()).applyfunc(lambda e: sp.collect(sp.expand(e), [nu_eps, nu_eps_dot]))


@cache
def torque_decouple() -> tuple[Where, sp.Matrix]:
    """``[a', omega']`` realising ``F''' = mu`` with ``F'' = a h + v omega n`` (third-order linearisation).

    ``F''' = (a' - v omega^2) h + (2 a omega + v omega') n``: projected on the orthonormal
    ``h, n`` and solved, ``1/v`` regularised as in :func:`kin_decouple`.
    """
    F2 = fl.a * h + v * omega * n
    jet = {**_frame_jet(), v: fl.a, fl.a: fl.a_dot, omega: omega_dot}
    F3 = d_dt(F2, jet, constants=()).applyfunc(sp.expand)
    rest = F3.subs({fl.a_dot: 0, omega_dot: 0})
    along, across = _orthonormal(_dot(h, rest)), _orthonormal(_dot(n, rest))
    return (*_frame(theta), _NU), sp.Matrix([_dot(h, fl.mu) - along, nu_eps * (_dot(n, fl.mu) - across)])


def _reference_rows(lead: list[tuple[sp.Symbol, sp.Symbol]], heading: sp.Matrix) -> sp.Matrix:
    """``F_ref .. F_ref'''`` (4 x 2): ``L - l u`` and its derivatives, ``u' = theta_j' w``, ``w' = -theta_j' u``."""
    u = sp.Matrix([u_1, u_2])
    jet = {u_1: heading[1] * w_1, u_2: heading[1] * w_2, w_1: -heading[1] * u_1, w_2: -heading[1] * u_2,
           heading[1]: heading[2], heading[2]: heading[3]}
    jet.update({lead[k][i]: lead[k + 1][i] for k in range(3) for i in range(2)})
    rows = [sp.Matrix(lead[0]) - l_ref * u]
    for _ in range(3):
        rows.append(d_dt(rows[-1], jet, constants=(l_ref, phi_ref)).applyfunc(sp.expand))
    return sp.Matrix.vstack(*[r.T for r in rows]).applyfunc(lambda e: sp.collect(e, [u_1, u_2, w_1, w_2]))


@cache
def formation_reference() -> tuple[Where, sp.Matrix]:
    """Follower reference from the leader's flat jet and heading jet (eqs 28-30 with ``theta_j``)."""
    where = (Named(alpha, phi_ref + fm.theta_j[0], "direction from the leader to the reference, rad"),
             Named(u_1, sp.cos(alpha), "unit vector u (x)"), Named(u_2, sp.sin(alpha), "unit vector u (y)"),
             Named(w_1, -u_2, "its left normal w (x)"), Named(w_2, u_1, "its left normal w (y)"))
    return where, _reference_rows(fm.L, fm.theta_j)


@cache
def formation_reference_flat() -> tuple[Where, sp.Matrix]:
    """Follower reference from ``L .. L''''`` alone (eqs 60-61): the leader's heading jet from its flat jet."""
    L = fm.L
    d1, d2, d3, d4 = (sp.Matrix(L[k]) for k in (1, 2, 3, 4))

    def cross(a: sp.Matrix, b: sp.Matrix) -> sp.Expr:
        return a[0] * b[1] - a[1] * b[0]

    sig = {sigma: _dot(d1, d1), sigma_dot: 2 * _dot(d1, d2), sigma_ddot: 2 * (_dot(d2, d2) + _dot(d1, d3))}
    kap = {kappa: cross(d1, d2), kappa_dot: cross(d1, d3), kappa_ddot: cross(d1, d4) + cross(d2, d3)}
    th = [fm.theta_j[0], kappa / sigma]  # theta_j' = (L' x L'') / |L'|^2 (eq 39 on the leader)
    jet = {sigma: sigma_dot, sigma_dot: sigma_ddot, kappa: kappa_dot, kappa_dot: kappa_ddot}
    for _ in range(2):
        th.append(sp.together(sp.expand(d_dt(th[-1], jet, constants=()))))
    cp, sp_ = sp.cos(phi_ref), sp.sin(phi_ref)
    sig_meaning = ("squared leader speed |L'|^2, m^2/s^2", "its rate, m^2/s^3", "its second rate, m^2/s^4")
    kap_meaning = ("L' x L'', m^2/s^3", "its rate, m^2/s^4", "its second rate, m^2/s^5")
    where = (*(Named(s_, e_, m_) for (s_, e_), m_ in zip(sig.items(), sig_meaning, strict=True)),
             *(Named(s_, e_, m_) for (s_, e_), m_ in zip(kap.items(), kap_meaning, strict=True)),
             Named(h_1, L[1][0] / sp.sqrt(sigma), "leader heading vector L'/|L'| (x)"),
             Named(h_2, L[1][1] / sp.sqrt(sigma), "leader heading vector (y)"),
             Named(fm.theta_j[1], th[1], "leader yaw rate, rad/s (eq 39)"),
             Named(fm.theta_j[2], th[2], "its rate, rad/s^2"), Named(fm.theta_j[3], th[3], "its second rate, rad/s^3"),
             Named(u_1, cp * h_1 - sp_ * h_2, "unit vector from the leader to the reference, rotated by phi (x)"),
             Named(u_2, sp_ * h_1 + cp * h_2, "(y)"),
             Named(w_1, -u_2, "its left normal w (x)"), Named(w_2, u_1, "its left normal w (y)"))
    return where, _reference_rows(L, fm.theta_j)


@cache
def formation_measure() -> tuple[Where, sp.Matrix]:
    """Separation and bearing of follower ``i`` to leader ``j`` (eq 27, convention inverting eq 28)."""
    where = (Named(dx_ji, fm.x_j - fm.x_i, "leader minus follower position (x), m"),
             Named(dy_ji, fm.y_j - fm.y_i, "(y), m"),
             Named(beta, sp.atan2(dy_ji, dx_ji) - fm.theta_j[0], "bearing before wrapping, rad"))
    return where, sp.Matrix([sp.sqrt(dx_ji**2 + dy_ji**2), sp.atan2(sp.sin(beta), sp.cos(beta))])


def expand(where: Where, expr: sp.Expr | sp.MatrixBase):
    """``expr`` with every named quantity replaced by its definition (in the inputs only)."""
    for item in reversed(where):
        expr = expr.xreplace({item.symbol: item.expr})
    return expr
