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
"""

from __future__ import annotations

import sympy as sp

from derive.models.spec import Limit, ModelSpec, Param, curvature, heading_speed, jet_symbols, tangential_acceleration
from derive.symbols import d_dt, flat_jet_derivatives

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
    },
    limits=(
        Limit("jackknife_max", "rad", 1.0, _phi_f, "jack-knife (hitch) angle |phi|"),
    ),
    branch="forward branch v1 > 0, |phi| < pi/2",
)
