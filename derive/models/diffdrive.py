"""``diffdrive``: the dissertation's differential-drive robot, extended kinematic model (eq 37).

Configuration ``q = [x, y, theta]`` of the axle midpoint, the no-side-slip constraint of
eq 1 (from :mod:`derive.lagrangian`, with its kinetic energy), quasi-velocities ``v`` and
``omega`` (eq 9); ``v`` is integrated (``u_bar = v'``, eq 37). Flat output ``F = (x, y)``
(eq 35), parametrisation eq 39. The decoupling is static (relative degree 2, eq 38), so the
tracking state is the state. The torque-level model of eqs 12-24 follows from the kinetic
energy of :func:`derive.lagrangian.kinetic_energy` (the CM ``d`` ahead of the axle), the
traction power of the wheel torques (:func:`derive.lagrangian.traction_power`) and Table 3's
parameters, through the generic :mod:`derive.models.lagrange`; :mod:`derive.lagrangian` and
:mod:`derive.projection` are that derivation under the dissertation's names, and
``generated/numpy_model.py`` prints it.
"""

from __future__ import annotations

import sympy as sp

from derive import lagrangian as lg
from derive.models.spec import ModelSpec, Param, curvature, heading_speed, jet_symbols, tangential_acceleration
from derive.symbols import I, b, d, m, omega, r, tau_l, tau_r, theta, u_bar, v, x, y

_F = jet_symbols(2)
_theta_f, _v_f = heading_speed(_F)

SPEC = ModelSpec(
    name="diffdrive",
    title="Differential-drive robot (the dissertation's), extended kinematic model",
    refs="eqs 1, 9, 35-39",
    coordinates=(x, y, theta),
    velocities=tuple(lg.q_dot),
    constraints=lg.constraint_matrix(),
    quasi=((v, (sp.cos(theta), sp.sin(theta), 0)), (omega, (0, 0, 1))),
    integrated=((v, u_bar),),
    inputs=(u_bar, omega),
    params=(),
    flat_output=(x, y),
    flat_order=2,
    flat_state=(_F[0][0], _F[0][1], _theta_f, _v_f),
    flat_input=(tangential_acceleration(_F), curvature(_F) * _v_f),
    extension=(),
    tracking_inputs=(u_bar, omega),
    plant_input=(u_bar, omega),
    tracking_from_flat=(_F[0][0], _F[0][1], _theta_f, _v_f),
    speed=v,
    angles=(theta,),
    units={"x": "m", "y": "m", "theta": "rad", "v": "m/s", "u_bar": "m/s^2", "omega": "rad/s",
           "tau_r": "N m", "tau_l": "N m"},
    limits=(),
    kinetic_energy=lg.kinetic_energy(),
    actuator_power=lg.traction_power(),
    torques=(tau_r, tau_l),
    dynamic_params=(  # Table 3
        Param(m, "kg", 11.0, "mass"),
        Param(I, "kg m^2", 0.4136, "yaw inertia about the centre of mass"),
        Param(b, "m", 0.1, "half the wheel track (axle midpoint to each wheel)"),
        Param(d, "m", 0.04, "centre of mass ahead of the axle midpoint"),
        Param(r, "m", 0.025, "wheel radius"),
    ),
)
