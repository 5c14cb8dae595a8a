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
derived and the printed forms are compared in the errata. This module states the three
physical statements; the Euler-Lagrange terms are derived from them by the generic
:mod:`derive.models.lagrange`, run on the differential drive's spec
(:mod:`derive.models.diffdrive`), the same code that derives every other platform.
"""

from __future__ import annotations

from functools import cache

import sympy as sp

from derive.models import lagrange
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


def _spec():
    """The differential drive's spec, whose torque-level model :mod:`derive.models.lagrange` derives."""
    from derive.models.diffdrive import SPEC

    return SPEC


def mass_matrix() -> sp.Matrix:
    """Inertia matrix ``M(q)`` of eq 13: the Hessian of ``T`` in the velocities."""
    return lagrange.mass_matrix(_spec())


def euler_lagrange_lhs() -> sp.Matrix:
    """Left side ``d/dt dT/dq_dot - dT/dq`` of the Euler-Lagrange equations (eq 12)."""
    return lagrange.euler_lagrange_lhs(_spec())


def coriolis_vector() -> sp.Matrix:
    """Velocity-product terms ``h(q, q_dot) = lhs - M q_ddot`` of eq 12."""
    return lagrange.coriolis_vector(_spec())


def coriolis_matrix() -> sp.Matrix:
    """Centripetal/Coriolis matrix ``V(q, q_dot)`` with ``V q_dot = h`` (eq 13, Euler's theorem)."""
    return lagrange.coriolis_matrix(_spec())


@cache
def traction_power() -> sp.Expr:
    """Power of the wheel tractions: the virtual work behind the right side of eq 12.

    Traction ``tau_w / r`` acts along the heading at each wheel contact point; its power is
    ``(tau_w / r) * heading . v_w``. The right wheel is ``b`` to the right
    (``offset_left = -b``).
    """
    power = 0
    for tau_w, side in ((tau_r, -b), (tau_l, b)):
        power += (tau_w / r) * (heading.T * point_velocity(0, side))[0]
    return power


def generalized_forces() -> sp.Matrix:
    """Generalised forces of the wheel tractions: the gradient of :func:`traction_power` in ``q_dot``."""
    return lagrange.generalized_forces(_spec())


def input_matrix() -> sp.Matrix:
    """Actuation matrix ``E(q)`` with ``generalized_forces = E tau`` (eq 13)."""
    return lagrange.input_matrix(_spec())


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
