"""Leader-follower reference geometry (dissertation eqs 27-30 and 60-61).

A follower ``i`` keeps distance ``l`` and bearing ``phi`` to its leader ``j``. The bearing
is measured from the leader's heading to the line of sight from the follower to the
leader, so the follower's reference point is ``p_ref = p_j - l [cos(phi + theta_j),
sin(phi + theta_j)]``.

Convention (see ``generated/ERRATA.md``): eq 28 prints the follower's own heading
``theta_i`` inside the reference, and eq 27 measures ``phi`` as
``pi - atan2(y_i - y_j, x_i - x_j) - theta_j``. Measuring eq 28's point with eq 27 does
not return the ``phi`` put in (it returns ``-(phi + theta_i + theta_j)`` modulo ``2 pi``,
the mirror image ``-phi`` when both headings are zero), so this toolkit uses the leader's
heading ``theta_j`` in the reference and measures
``phi = atan2(y_j - y_i, x_j - x_i) - theta_j`` (wrapped to ``(-pi, pi]``), for which
measurement and reference are exact inverses.
"""

from __future__ import annotations

from functools import cache

import sympy as sp

from derive.symbols import d_dt, flat_jet_derivatives, flat_symbols, l_ref, phi_ref

#: leader flat-output jet L, L', ... (the leader's F)
L = flat_symbols("L")
L_JET = flat_jet_derivatives(L)
#: leader heading and its first three derivatives
theta_j = sp.Matrix(sp.symbols("theta_j theta_j_dot theta_j_ddot theta_j_dddot", real=True))
#: follower position for the measurement
x_i, y_i = sp.symbols("x_i y_i", real=True)
x_j, y_j = sp.symbols("x_j y_j", real=True)


@cache
def reference_from_heading() -> sp.Matrix:
    """Follower reference ``F_ref .. F_ref'''`` (4 x 2) from the leader's ``L .. L'''`` and
    heading jet ``theta_j .. theta_j'''`` (eqs 28-30 with ``theta_j``, one derivative further).

    Row ``k`` depends on inputs of order ``<= k`` only. Valid at rest: it never divides by
    the leader's speed.
    """
    jet = {L[k][i]: L[k + 1][i] for k in range(3) for i in range(2)}
    jet.update({theta_j[0]: theta_j[1], theta_j[1]: theta_j[2], theta_j[2]: theta_j[3]})
    a = phi_ref + theta_j[0]
    p = sp.Matrix([L[0][0] - l_ref * sp.cos(a), L[0][1] - l_ref * sp.sin(a)])
    rows = [p]
    for _ in range(3):
        rows.append(d_dt(rows[-1], jet, constants=(l_ref, phi_ref)))
    return sp.Matrix.vstack(*[row.T for row in rows]).applyfunc(sp.expand)


@cache
def reference_from_flat() -> sp.Matrix:
    """Follower reference ``F_ref .. F_ref'''`` (4 x 2) from the leader's ``L .. L''''``
    (eqs 60-61 in flat output space).

    The leader heading is the flat one, ``theta_j = atan2(L2', L1')`` (eq 39); the unit
    tangent ``L' / |L'|`` replaces ``cos theta_j, sin theta_j``, so row ``k`` is a rational
    function of ``L .. L^(k+1)`` that is singular where the leader is at rest.
    """
    speed = sp.sqrt(L[1][0] ** 2 + L[1][1] ** 2)
    c, s = L[1][0] / speed, L[1][1] / speed
    cp, sp_ = sp.cos(phi_ref), sp.sin(phi_ref)
    p = sp.Matrix([L[0][0] - l_ref * (cp * c - sp_ * s), L[0][1] - l_ref * (sp_ * c + cp * s)])
    rows = [p]
    for _ in range(3):
        rows.append(d_dt(rows[-1], L_JET, constants=(l_ref, phi_ref)))
    return sp.Matrix.vstack(*[row.T for row in rows])


@cache
def measure() -> sp.Matrix:
    """Separation distance and bearing ``[l, phi]`` of follower ``i`` to leader ``j``
    (eq 27, in the convention that inverts eq 28); ``phi`` wrapped to ``(-pi, pi]``."""
    dx, dy = x_j - x_i, y_j - y_i
    bearing = sp.atan2(dy, dx) - theta_j[0]
    return sp.Matrix([sp.sqrt(dx**2 + dy**2), sp.atan2(sp.sin(bearing), sp.cos(bearing))])


@cache
def measure_residual() -> sp.Matrix:
    """``[l, phi]`` measured on the reference point minus ``[l, phi]`` put in.

    Zero for ``l > 0`` and ``phi + theta_j`` away from the branch cut; used to pin the
    convention.
    """
    ref = reference_from_heading()
    sub = {x_j: L[0][0], y_j: L[0][1], x_i: ref[0, 0], y_i: ref[0, 1]}
    got = measure().subs(sub)
    return sp.Matrix([sp.simplify(got[0] - l_ref), got[1] - phi_ref])



