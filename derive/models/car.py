"""``car``: kinematic bicycle, rear-wheel drive, front steering, wheelbase ``L``.

Configuration ``q = [x, y, theta, delta]`` with ``(x, y)`` the rear-axle midpoint, ``theta``
the heading and ``delta`` the steering angle. Two wheels that do not slip sideways give two
constraints; the rear-axle speed ``v`` (integrated: its rate ``a`` is an input) and the
steering rate complete them. The flat output is the rear-axle midpoint, as for the
differential drive of the dissertation (eq 35): ``theta`` is the direction of ``F'``,
``v = |F'|``, and the curvature of the path gives ``tan(delta) / L``. The tracking extension
adds ``a`` as a state (its rate ``j`` a tracking input), so that ``F''' = w`` is solvable.

The torque-level model (derived by :mod:`derive.models.lagrange` as eqs 12-24 are for the
differential drive): a rigid body of mass ``m`` and yaw inertia ``I`` about its centre of
mass, ``d`` ahead of the rear axle on the heading, plus the front wheel assembly's inertia
``J_s`` about its steering axis (absolute angle ``theta + delta``); a drive torque ``tau_d``
on the rear wheels (radius ``r``), whose traction ``tau_d / r`` acts along the heading at
the rear axle, and a steering torque ``tau_s`` between body and front assembly (power
``tau_s delta'``). The default mass properties are illustrative values for a small
car-like robot (no source: set them for your platform).
"""

from __future__ import annotations

import sympy as sp

from derive.models.spec import Limit, ModelSpec, Param, curvature, heading_speed, jet_symbols, tangential_acceleration
from derive.symbols import I, d, d_dt, flat_jet_derivatives, m, r

x, y, theta, delta, v = sp.symbols("x y theta delta v", real=True)
x_dot, y_dot, theta_dot, delta_dot = sp.symbols("x_dot y_dot theta_dot delta_dot", real=True)
a, j = sp.symbols("a j", real=True)
L = sp.Symbol("L", positive=True)
tau_d, tau_s = sp.symbols("tau_d tau_s", real=True)
J_s = sp.Symbol("J_s", positive=True)

heading = sp.Matrix([sp.cos(theta), sp.sin(theta)])
front = sp.Matrix([sp.cos(theta + delta), sp.sin(theta + delta)])


def _lateral(direction_angle: sp.Expr, velocity: sp.Matrix) -> sp.Expr:
    """Velocity component normal to a wheel's rolling direction (no side slip: zero)."""
    return -sp.sin(direction_angle) * velocity[0] + sp.cos(direction_angle) * velocity[1]


_rear_velocity = sp.Matrix([x_dot, y_dot])
_front_velocity = _rear_velocity + L * theta_dot * sp.Matrix([-sp.sin(theta), sp.cos(theta)])
_qd = (x_dot, y_dot, theta_dot, delta_dot)
_cm_velocity = _rear_velocity + d * theta_dot * sp.Matrix([-sp.sin(theta), sp.cos(theta)])
#: König: the body's translation of its CM and rotation about it, and the front assembly's spin
KINETIC_ENERGY = (m * (_cm_velocity.T * _cm_velocity)[0] / 2 + I * theta_dot**2 / 2
                  + J_s * (theta_dot + delta_dot) ** 2 / 2)
#: rear traction tau_d / r along the heading at the rear axle; steering torque on the relative angle
ACTUATOR_POWER = (tau_d / r) * (heading.T * _rear_velocity)[0] + tau_s * delta_dot
CONSTRAINTS = sp.Matrix([_lateral(theta, _rear_velocity), _lateral(theta + delta, _front_velocity)]).jacobian(
    sp.Matrix(_qd))

_F = jet_symbols(4)
_theta_f, _v_f = heading_speed(_F)
_kappa_f = curvature(_F)
_delta_f = sp.atan(L * _kappa_f)
_a_f = tangential_acceleration(_F)
_jet = flat_jet_derivatives(_F)

SPEC = ModelSpec(
    name="car",
    title="Kinematic bicycle (car-like robot): rear-wheel drive, front steering",
    refs="kinematic bicycle with the rear-axle midpoint as flat output (the dissertation's eq 35 choice)",
    coordinates=(x, y, theta, delta),
    velocities=_qd,
    constraints=CONSTRAINTS,
    quasi=((v, (sp.cos(theta), sp.sin(theta), 0, 0)), (delta_dot, (0, 0, 0, 1))),
    integrated=((v, a),),
    inputs=(a, delta_dot),
    params=(Param(L, "m", 0.25, "wheelbase: rear axle to front axle"),),
    flat_output=(x, y),
    flat_order=3,
    flat_state=(_F[0][0], _F[0][1], _theta_f, _v_f, _delta_f),
    flat_input=(_a_f, d_dt(_delta_f, _jet, (L,))),
    extension=((a, j),),
    tracking_inputs=(j, delta_dot),
    plant_input=(a, delta_dot),
    tracking_from_flat=(_F[0][0], _F[0][1], _theta_f, _v_f, _delta_f, _a_f),
    speed=v,
    angles=(theta, delta),
    units={
        "x": "m",
        "y": "m",
        "theta": "rad",
        "delta": "rad",
        "v": "m/s",
        "a": "m/s^2",
        "delta_dot": "rad/s",
        "j": "m/s^3",
        "tau_d": "N m",
        "tau_s": "N m",
    },
    limits=(
        Limit("delta_max", "rad", 0.5, _delta_f, "steering angle |delta|"),
        Limit("curvature_max", "1/m", 2.0, _kappa_f, "path curvature |tan(delta) / L| of the rear axle"),
    ),
    branch="forward branch v > 0, |delta| < pi/2",
    state_order=(x, y, theta, v, delta),
    kinetic_energy=KINETIC_ENERGY,
    actuator_power=ACTUATOR_POWER,
    torques=(tau_d, tau_s),
    dynamic_params=(  # illustrative values for a small car-like robot (see the module text)
        Param(m, "kg", 4.0, "mass"),
        Param(I, "kg m^2", 0.05, "yaw inertia about the centre of mass"),
        Param(d, "m", 0.1, "centre of mass ahead of the rear axle"),
        Param(r, "m", 0.04, "rear wheel radius"),
        Param(J_s, "kg m^2", 0.002, "front wheel assembly's inertia about its steering axis"),
    ),
)
