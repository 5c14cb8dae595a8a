"""``trailer``: a differential-drive tractor towing one on-axle trailer, hitch length ``d1``.

Configuration ``q = [x, y, theta, phi]`` in trailer coordinates: ``(x, y)`` the trailer's
axle midpoint (the flat output), ``theta`` the trailer's heading, ``phi`` the hitch
(jack-knife) angle, the tractor's heading minus the trailer's. The tractor's axle midpoint,
the hitch, is ``d1`` ahead of the trailer's: ``(x + d1 cos theta, y + d1 sin theta)``, with
heading ``theta + phi``. Both axles roll without side slip (dissertation eq 1 for each
body); the quasi-velocities are the tractor's speed ``v`` and yaw rate ``omega``, which are
the inputs (kinematic model, no integrated quasi-velocity). This is the classic case of a
flat output off the driven body: the trailer's path has heading ``theta`` and
``tan(phi) = d1 * curvature``. The tracking extension uses the trailer's speed ``v1`` and
its rate ``a1`` (the tractor's speed is then ``v1 / cos(phi)``); the tracking inputs are
``j1 = a1'`` and the hitch-angle rate ``phi_dot``.

The torque-level model (derived by :mod:`derive.models.lagrange`): the tractor is the
dissertation's differential drive (Table 3's mass ``m``, inertia ``I``, half track ``b``,
wheel radius ``r``; its centre of mass on the axle, ``d = 0``, to keep the hitch at the CM)
driven by its wheel torques ``tau_r``, ``tau_l`` (traction along its heading at each wheel,
as eq 12); the trailer is a second rigid body, mass ``m1`` and inertia ``I1`` about its axle
midpoint where its centre of mass is. The trailer's default mass properties are
illustrative values (no source: set them for your platform).
"""

from __future__ import annotations

import sympy as sp

from derive.models.spec import Limit, ModelSpec, Param, curvature, heading_speed, jet_symbols, tangential_acceleration
from derive.symbols import I, b, d_dt, flat_jet_derivatives, m, r, tau_l, tau_r

x, y, theta, phi = sp.symbols("x y theta phi", real=True)
x_dot, y_dot, theta_dot, phi_dot = sp.symbols("x_dot y_dot theta_dot phi_dot", real=True)
v, omega = sp.symbols("v omega", real=True)
v1, a1, j1 = sp.symbols("v1 a1 j1", real=True)
d1 = sp.Symbol("d1", positive=True)

_qd = (x_dot, y_dot, theta_dot, phi_dot)
#: velocity of the hitch (the tractor's axle midpoint)
_hitch_velocity = sp.Matrix([x_dot - d1 * sp.sin(theta) * theta_dot, y_dot + d1 * sp.cos(theta) * theta_dot])
_tractor_heading = theta + phi
CONSTRAINTS = sp.Matrix([
    -sp.sin(theta) * x_dot + sp.cos(theta) * y_dot,
    -sp.sin(_tractor_heading) * _hitch_velocity[0] + sp.cos(_tractor_heading) * _hitch_velocity[1],
]).jacobian(sp.Matrix(_qd))
_forward = [sp.cos(_tractor_heading), sp.sin(_tractor_heading)]
m1, I1 = sp.symbols("m1 I1", positive=True)
_psi_dot = theta_dot + phi_dot  # the tractor's yaw rate
#: König for each body: the tractor's CM at the hitch, the trailer's at its axle midpoint
KINETIC_ENERGY = (m * (_hitch_velocity.T * _hitch_velocity)[0] / 2 + I * _psi_dot**2 / 2
                  + m1 * (x_dot**2 + y_dot**2) / 2 + I1 * theta_dot**2 / 2)
_speed = _forward[0] * _hitch_velocity[0] + _forward[1] * _hitch_velocity[1]
#: the tractor's wheel tractions tau_w / r along its heading at the wheels, b either side of the hitch
ACTUATOR_POWER = ((tau_r + tau_l) / r) * _speed + (b / r) * (tau_r - tau_l) * _psi_dot

_F = jet_symbols(4)
_theta_f, _v1_f = heading_speed(_F)
_kappa_f = curvature(_F)
_phi_f = sp.atan(d1 * _kappa_f)
_jet = flat_jet_derivatives(_F)

SPEC = ModelSpec(
    name="trailer",
    title="Differential-drive tractor towing one on-axle trailer",
    refs="one-trailer system with the trailer's axle midpoint as flat output (Fliess, Levine, Martin, Rouchon 1995)",
    coordinates=(x, y, theta, phi),
    velocities=_qd,
    constraints=CONSTRAINTS,
    quasi=(
        (v, tuple(sp.Matrix([_forward]) * _hitch_velocity.jacobian(sp.Matrix(_qd)))),
        (omega, (0, 0, 1, 1)),
    ),
    integrated=(),
    inputs=(v, omega),
    params=(Param(d1, "m", 0.5, "hitch length: tractor axle midpoint to trailer axle midpoint"),),
    flat_output=(x, y),
    flat_order=3,
    flat_state=(_F[0][0], _F[0][1], _theta_f, _phi_f),
    flat_input=(_v1_f * sp.sqrt(1 + (d1 * _kappa_f) ** 2), d_dt(_theta_f + _phi_f, _jet, (d1,))),
    extension=((v1, a1), (a1, j1)),
    tracking_inputs=(j1, phi_dot),
    plant_input=(v1 / sp.cos(phi), v1 * sp.tan(phi) / d1 + phi_dot),
    tracking_from_flat=(_F[0][0], _F[0][1], _theta_f, _phi_f, _v1_f, tangential_acceleration(_F)),
    speed=v1,
    angles=(theta, phi),
    units={
        "x": "m",
        "y": "m",
        "theta": "rad",
        "phi": "rad",
        "v": "m/s",
        "omega": "rad/s",
        "v1": "m/s",
        "a1": "m/s^2",
        "j1": "m/s^3",
        "phi_dot": "rad/s",
        "tau_r": "N m",
        "tau_l": "N m",
    },
    limits=(
        Limit("jackknife_max", "rad", 1.0, _phi_f, "jack-knife (hitch) angle |phi|"),
    ),
    branch="forward branch v1 > 0, |phi| < pi/2",
    kinetic_energy=KINETIC_ENERGY,
    actuator_power=ACTUATOR_POWER,
    torques=(tau_r, tau_l),
    dynamic_params=(  # the tractor: Table 3 (d = 0); the trailer: illustrative values
        Param(m, "kg", 11.0, "tractor mass (Table 3)"),
        Param(I, "kg m^2", 0.4136, "tractor yaw inertia about its axle midpoint (Table 3)"),
        Param(b, "m", 0.1, "tractor half track (Table 3)"),
        Param(r, "m", 0.025, "tractor wheel radius (Table 3)"),
        Param(m1, "kg", 3.0, "trailer mass"),
        Param(I1, "kg m^2", 0.1, "trailer yaw inertia about its axle midpoint"),
    ),
)
