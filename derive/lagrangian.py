"""Euler-Lagrange model of the differential-drive robot with the no-side-slip constraint.

Dissertation section 3.2 (eqs 1-13). The configuration ``q = [x, y, theta]`` locates the
midpoint of the wheel axle; the centre of mass (CM) lies a distance ``d`` ahead of it on
the heading. Everything here follows from three physical statements:

1. the kinetic energy of a rigid body of mass ``m`` and inertia ``I`` about its CM;
2. the virtual work of the wheel traction forces ``tau_r / r`` and ``tau_l / r`` acting
   along the heading at the two wheel contact points, ``b`` to either side of the axle
   midpoint (right wheel on the right of the heading);
3. the no-side-slip constraint: the axle midpoint has no lateral velocity.

The dissertation prints the results (eq 13, taken from its reference [68]); here they are
derived and the printed forms are compared in the errata.
"""

from __future__ import annotations

from functools import cache

import sympy as sp

from derive.symbols import (
    I,
    b,
    d,
    m,
    r,
    tau_l,
    tau_r,
    theta,
    theta_ddot,
    theta_dot,
    x,
    x_ddot,
    x_dot,
    y,
    y_ddot,
    y_dot,
)

q = sp.Matrix([x, y, theta])
q_dot = sp.Matrix([x_dot, y_dot, theta_dot])
q_ddot = sp.Matrix([x_ddot, y_ddot, theta_ddot])
tau = sp.Matrix([tau_r, tau_l])

#: time derivatives of the configuration jet, for :func:`derive.symbols.d_dt`
Q_JET = {x: x_dot, y: y_dot, theta: theta_dot, x_dot: x_ddot, y_dot: y_ddot, theta_dot: theta_ddot}

#: unit vectors of the body frame: heading and its left normal
heading = sp.Matrix([sp.cos(theta), sp.sin(theta)])
normal = sp.Matrix([-sp.sin(theta), sp.cos(theta)])


def point_velocity(offset_ahead: sp.Expr, offset_left: sp.Expr) -> sp.Matrix:
    """Inertial velocity of the body point ``offset_ahead * heading + offset_left * normal``.

    Used for the CM (``d`` ahead, eq 13's ``d m_0`` terms), and for the wheel contact points
    (``-b`` and ``+b`` to the left) that give eq 11 and the input matrix of eq 13.
    """
    p = sp.Matrix([x, y]) + offset_ahead * heading + offset_left * normal
    return p.jacobian(q) * q_dot


@cache
def kinetic_energy() -> sp.Expr:
    """Kinetic energy ``T = m |v_CM|^2 / 2 + I theta_dot^2 / 2`` (König's theorem).

    The starting point of eqs 12-13: translation of the CM plus rotation about it.
    """
    v_cm = point_velocity(d, 0)
    return sp.expand(sp.trigsimp(sp.expand(m * (v_cm.T * v_cm)[0] / 2 + I * theta_dot**2 / 2)))


@cache
def mass_matrix() -> sp.Matrix:
    """Inertia matrix ``M(q)`` of eq 13: the Hessian of ``T`` in the velocities."""
    return sp.hessian(kinetic_energy(), q_dot).applyfunc(sp.simplify)


@cache
def euler_lagrange_lhs() -> sp.Matrix:
    """Left side ``d/dt dT/dq_dot - dT/dq`` of the Euler-Lagrange equations (eq 12)."""
    from derive.symbols import d_dt

    T = kinetic_energy()
    dT_dqd = sp.Matrix([sp.diff(T, s) for s in q_dot])
    dT_dq = sp.Matrix([sp.diff(T, s) for s in q])
    return (d_dt(dT_dqd, Q_JET) - dT_dq).applyfunc(sp.expand)


@cache
def coriolis_vector() -> sp.Matrix:
    """Velocity-product terms ``h(q, q_dot) = lhs - M q_ddot`` of eq 12."""
    return (euler_lagrange_lhs() - mass_matrix() * q_ddot).applyfunc(sp.simplify)


@cache
def coriolis_matrix() -> sp.Matrix:
    """Centripetal/Coriolis matrix ``V(q, q_dot)`` with ``V q_dot = h`` (eq 13).

    ``h`` is homogeneous of degree two in ``q_dot``, so by Euler's theorem
    ``h = (1/2) (dh/dq_dot) q_dot``; that factorisation is the one eq 13 prints.
    """
    return (coriolis_vector().jacobian(q_dot) / 2).applyfunc(sp.simplify)


@cache
def generalized_forces() -> sp.Matrix:
    """Generalised forces of the wheel tractions, by virtual work (right side of eq 12).

    Traction ``tau_w / r`` acts along the heading at each wheel contact point; its power
    is ``(tau_w / r) * heading . v_w`` and the generalised force is its gradient in
    ``q_dot``. The right wheel is ``b`` to the right (``offset_left = -b``).
    """
    power = 0
    for tau_w, side in ((tau_r, -b), (tau_l, b)):
        power += (tau_w / r) * (heading.T * point_velocity(0, side))[0]
    return sp.Matrix([sp.diff(power, s) for s in q_dot]).applyfunc(sp.simplify)


@cache
def input_matrix() -> sp.Matrix:
    """Actuation matrix ``E(q)`` with ``generalized_forces = E tau`` (eq 13)."""
    return generalized_forces().jacobian(tau).applyfunc(sp.simplify)


@cache
def lateral_velocity() -> sp.Expr:
    """Lateral velocity ``v_y`` of the axle midpoint (eqs 3-4 solved for ``v_y``)."""
    return sp.simplify((normal.T * point_velocity(0, 0))[0])


@cache
def constraint_matrix() -> sp.Matrix:
    """No-side-slip constraint ``A(q) q_dot = 0`` (eqs 1-2).

    ``A = -d v_y / d q_dot``, i.e. ``x_dot sin(theta) - y_dot cos(theta) = 0`` with the
    sign of eq 1.
    """
    return (-sp.Matrix([lateral_velocity()]).jacobian(q_dot)).applyfunc(sp.simplify)
