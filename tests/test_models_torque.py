"""The torque-level (Lagrangian) models derived from the specs (derive/models/lagrange.py).

Facts: the differential drive's spec reproduces the dissertation's torque model of
flatsim.model (derived by the older path, eqs 12-24 and 39-40) to round-off; Newton's law
on a steady circle by hand (the net force of the drive and of the constraint forces is the
centripetal force on the centre of mass); straight-line and at-rest limits by hand; the
energy balance with the actuator power written by hand; integrating the torque model
driven by the flat torques reproduces the flat output.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flatsim import model as dd
from flatsim import models
from flatsim.integrate import rk4_step

RNG = np.random.default_rng(20261215)
car = models.get("car")
diff = models.get("diffdrive")
CAR = car.torque_default_params  # L, m, I, d, r, J_s


def test_torque_model_metadata():
    assert car.torque_state_names == ("x", "y", "theta", "v", "delta", "delta_dot")
    assert car.torque_names == ("tau_d", "tau_s") and car.torque_rate_names == ("v_dot", "delta_ddot")
    assert car.torque_param_names == ("L", "m", "I", "d", "r", "J_s") and car.torque_flat_order == 4
    assert diff.torque_state_names == ("x", "y", "theta", "v", "omega")
    assert diff.torque_param_names == ("m", "I", "b", "d", "r")
    assert diff.torque_default_params == {"m": 11.0, "I": 0.4136, "b": 0.1, "d": 0.04, "r": 0.025}  # Table 3
    trailer = models.get("trailer")
    assert trailer.torque_state_names == ("x", "y", "theta", "phi", "v", "omega")
    assert trailer.torque_param_names == ("d1", "m", "I", "b", "r", "m1", "I1")
    kinematic_only = dataclasses.replace(car, torque_names=())  # a spec without kinetic energy
    with pytest.raises(ValueError, match="car has no torque-level model"):
        kinematic_only.torque_dynamics(np.zeros(6), np.zeros(2))
    with pytest.raises(ValueError, match="unknown 'mass'"):
        car.torque_params_array({"mass": 3.0})


def _diff_states(n: int) -> np.ndarray:
    x = RNG.uniform(-1, 1, (n, 5))
    x[:, 2] *= math.pi
    return x


def test_diffdrive_torque_model_is_eq_23_by_hand():
    """v' = d omega^2 + (tau_r + tau_l) / (m r), omega' = (b (tau_r - tau_l) / r - m d v omega) / (I + m d^2)."""
    p = diff.torque_default_params
    m, I, b, d, r = (p[k] for k in ("m", "I", "b", "d", "r"))
    x, tau = _diff_states(20), RNG.uniform(-2, 2, (20, 2))
    v, omega = x[:, 3], x[:, 4]
    f = diff.torque_dynamics(x, tau)
    np.testing.assert_allclose(f[:, 0], v * np.cos(x[:, 2]), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(f[:, 3], d * omega**2 + (tau[:, 0] + tau[:, 1]) / (m * r), rtol=1e-12)
    np.testing.assert_allclose(f[:, 4], (b * (tau[:, 0] - tau[:, 1]) / r - m * d * v * omega) / (I + m * d**2),
                               rtol=1e-12)


def test_diffdrive_spec_maps_agree_with_flatsim_model():
    """Wiring, not physics: both emitted copies of the same derivation (flatsim.model is generated
    from derive/projection.py, which calls the generic derivation on this spec), and the flat
    torques against derive/flatness.py's own torque flat map (a separate derivation)."""
    x, tau, rates = _diff_states(50), RNG.uniform(-2, 2, (50, 2)), RNG.uniform(-1, 1, (50, 2))
    np.testing.assert_allclose(diff.torque_dynamics(x, tau), dd.dynamics(x, tau), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(diff.inverse_dynamics(x, rates), dd.inverse_dynamics(x, rates), rtol=1e-13, atol=1e-13)
    # lambda along the motion the torques produce equals flatsim.model's lambda(x, tau)
    nu_dot = dd.dynamics(x, tau)[:, 3:]
    np.testing.assert_allclose(diff.constraint_forces(x, nu_dot)[:, 0], dd.constraint_force(x, tau).reshape(-1),
                               rtol=1e-12, atol=1e-12)
    jet = RNG.uniform(-1, 1, (50, 4, 2))
    state, torque = dd.flat_to_state(jet)
    np.testing.assert_allclose(diff.flat_to_torque_state(jet), state, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(diff.flat_to_torque(jet), torque, rtol=1e-10, atol=1e-10)


def test_energy_balance_with_the_power_written_by_hand():
    """d/dt T along the torque model = power of the actuators (constraint forces do no work)."""
    h = 1e-6
    x = np.column_stack([RNG.uniform(-1, 1, (20, 3)), RNG.uniform(0.1, 1, 20), RNG.uniform(-0.4, 0.4, 20),
                         RNG.uniform(-1, 1, 20)])
    tau = RNG.uniform(-1, 1, (20, 2))
    f = car.torque_dynamics(x, tau)
    dT = (car.kinetic_energy(x + h * f) - car.kinetic_energy(x - h * f)) / (2 * h)
    power = tau[:, 0] / CAR["r"] * x[:, 3] + tau[:, 1] * x[:, 5]  # drive on v, steering on delta'
    np.testing.assert_allclose(dT, power, rtol=1e-6, atol=1e-8)
    xd, td = _diff_states(20), RNG.uniform(-1, 1, (20, 2))
    p = diff.torque_default_params
    fd = diff.torque_dynamics(xd, td)
    dT = (diff.kinetic_energy(xd + h * fd) - diff.kinetic_energy(xd - h * fd)) / (2 * h)
    power = (td[:, 0] + td[:, 1]) / p["r"] * xd[:, 3] + p["b"] / p["r"] * (td[:, 0] - td[:, 1]) * xd[:, 4]
    np.testing.assert_allclose(dT, power, rtol=1e-6, atol=1e-8)


def test_car_kinetic_energy_by_hand():
    L, m, I, d, J = CAR["L"], CAR["m"], CAR["I"], CAR["d"], CAR["J_s"]
    v, delta, sdot = 0.7, 0.3, -0.4
    w = v * math.tan(delta) / L  # yaw rate of the bicycle
    v_cm2 = v**2 + (d * w) ** 2  # rear axle speed along the heading, CM offset d ahead turning at w
    T = m * v_cm2 / 2 + I * w**2 / 2 + J * (w + sdot) ** 2 / 2
    assert car.kinetic_energy([0.2, -0.1, 1.0, v, delta, sdot]) == pytest.approx(T, rel=1e-13)


def test_car_limits_by_hand():
    m, r, J = CAR["m"], CAR["r"], CAR["J_s"]
    # straight, steering centred: the drive accelerates the mass, the steering torque spins J_s
    f = car.torque_dynamics([0, 0, 0.3, 0.5, 0.0, 0.0], [0.2, 0.01])
    assert f[3] == pytest.approx(0.2 / (r * m), rel=1e-12)
    assert f[5] == pytest.approx(0.01 / J, rel=1e-12)
    # at rest with the wheel turned: yawing needs v (theta' = v tan(delta) / L), so the steering
    # torque's reaction on the body also pushes v; by hand, M_bar [v', delta''] = [0, tau_s] with
    # M_bar = [[m + (I + J_s + m d^2) t^2 / L^2, J_s t / L], [J_s t / L, J_s]], t = tan(delta)
    L, I, d = CAR["L"], CAR["I"], CAR["d"]
    t = math.tan(0.4)
    M = np.array([[m + (I + J + m * d**2) * t**2 / L**2, J * t / L], [J * t / L, J]])
    f = car.torque_dynamics([0, 0, 0.3, 0.0, 0.4, 0.0], [0.0, 0.01])
    assert f[2] == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(f[[3, 5]], np.linalg.solve(M, [0.0, 0.01]), rtol=1e-12)
    # rolling straight at constant speed: no side force at either wheel
    np.testing.assert_allclose(car.constraint_forces([0, 0, 0.3, 0.5, 0.0, 0.0], [0.0, 0.0]), [0.0, 0.0], atol=1e-14)


@pytest.mark.parametrize("delta", [0.25, -0.4])
def test_car_steady_circle_net_force_is_centripetal(delta):
    """Newton on the CM: drive traction + both wheels' side forces = m * (-w^2) * (p_cm - centre)."""
    L, m, d, r = CAR["L"], CAR["m"], CAR["d"], CAR["r"]
    theta, v = 0.7, 0.6
    state = np.array([0.3, -0.2, theta, v, delta, 0.0])
    tau = car.inverse_dynamics(state, [0.0, 0.0])
    lam = car.constraint_forces(state, [0.0, 0.0])
    heading = np.array([math.cos(theta), math.sin(theta)])
    n_rear = np.array([-math.sin(theta), math.cos(theta)])
    n_front = np.array([-math.sin(theta + delta), math.cos(theta + delta)])
    force = tau[0] / r * heading - lam[0] * n_rear - lam[1] * n_front  # eq 12: E tau - A^T lambda, x-y rows
    R = L / math.tan(delta)
    centre = state[:2] + R * n_rear
    w = v / R
    a_cm = -(w**2) * (state[:2] + d * heading - centre)
    np.testing.assert_allclose(force, m * a_cm, rtol=1e-10, atol=1e-12)
    # and the torques keep the circle: the torque model's rates vanish
    np.testing.assert_allclose(car.torque_dynamics(state, tau)[3:], [0.0, 0.0, 0.0], atol=1e-12)


def _poly_flat(t: float, c: np.ndarray, rows: int) -> np.ndarray:
    """Rows 0..rows-1 of the polynomial flat output sum_k c_k t^k (c: (K, 2))."""
    out = np.zeros((rows, 2))
    for k in range(rows):
        for p in range(k, len(c)):
            out[k] += c[p] * math.factorial(p) / math.factorial(p - k) * t ** (p - k)
    return out


def test_trailer_energy_and_straight_line_by_hand():
    tr = models.get("trailer")
    p = tr.torque_default_params
    d1, m, I, b, r, m1, I1 = (p[k] for k in ("d1", "m", "I", "b", "r", "m1", "I1"))
    v, omega, phi = 0.4, 0.3, 0.5
    # the trailer rolls at v cos(phi) and yaws at v sin(phi) / d1 (its axle's no-slip condition)
    T = m * v**2 / 2 + I * omega**2 / 2 + m1 * (v * math.cos(phi)) ** 2 / 2 + I1 * (v * math.sin(phi) / d1) ** 2 / 2
    assert tr.kinetic_energy([0.1, 0.2, 0.3, phi, v, omega]) == pytest.approx(T, rel=1e-13)
    # straight (phi = 0): the trailer's mass adds to the tractor's; at rest the yaw is the tractor's own
    f = tr.torque_dynamics([0, 0, 0.2, 0.0, 0.0, 0.0], [0.3, 0.1])
    assert f[4] == pytest.approx(0.4 / (r * (m + m1)), rel=1e-12)
    assert f[5] == pytest.approx(b * 0.2 / (r * I), rel=1e-12)
    h = 1e-6
    x = np.column_stack([RNG.uniform(-1, 1, (20, 3)), RNG.uniform(-0.8, 0.8, 20), RNG.uniform(0.1, 1, 20),
                         RNG.uniform(-1, 1, 20)])
    tau = RNG.uniform(-1, 1, (20, 2))
    fx = tr.torque_dynamics(x, tau)
    dT = (tr.kinetic_energy(x + h * fx) - tr.kinetic_energy(x - h * fx)) / (2 * h)
    power = (tau[:, 0] + tau[:, 1]) / r * x[:, 4] + b / r * (tau[:, 0] - tau[:, 1]) * x[:, 5]
    np.testing.assert_allclose(dT, power, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("name", ["car", "diffdrive", "trailer"])
def test_flat_torques_drive_the_torque_model_along_the_flat_output(name):
    m = models.get(name)
    K = m.torque_flat_order + 1
    c = np.zeros((6, 2))
    c[1] = [0.5, 0.1]  # moving at t = 0, gentle curvature
    c[2] = [0.02, 0.05]
    c[3] = [-0.004, 0.003]
    c[4:] = RNG.uniform(-1e-4, 1e-4, (2, 2))
    x = m.flat_to_torque_state(_poly_flat(0.0, c, K))
    dt = 2e-3
    for k in range(1500):
        t = k * dt

        def rate(tt: float, xx: np.ndarray) -> np.ndarray:
            return m.torque_dynamics(xx, m.flat_to_torque(_poly_flat(tt, c, K)))

        x = rk4_step(rate, t, x, dt)
    assert np.abs(x[:2] - _poly_flat(3.0, c, 1)[0]).max() < 1e-6



def test_model_names_are_the_emitted_platforms():
    """The runtime lists what derive emitted; derive/models/__init__.py is the one list."""
    from derive import models as spec_models

    assert models.names() == list(spec_models.NAMES)


def _car_spec(**changes):
    """A fresh copy of the car's spec (its derivation is cached per spec object)."""
    from derive.models.car import SPEC

    return dataclasses.replace(SPEC, **changes)


@pytest.mark.slow  # derives the car's reduced model again (about 10 s)
def test_the_derivation_refuses_a_malformed_torque_spec():
    from derive.models import lagrange
    from derive.models.car import ACTUATOR_POWER, KINETIC_ENERGY, tau_d, tau_s, x_dot
    from derive.models.pipeline import SpecError

    with pytest.raises(SpecError, match="model car: kinetic_energy is not a quadratic form"):
        lagrange.torque_model(_car_spec(kinetic_energy=KINETIC_ENERGY + x_dot**3))
    with pytest.raises(SpecError, match="model car: actuator_power must be linear in the torques"):
        lagrange.torque_model(_car_spec(actuator_power=ACTUATOR_POWER + tau_d**2))
    with pytest.raises(SpecError, match="model car: 1 torques for 2 quasi-velocities"):
        lagrange.torque_model(_car_spec(torques=(tau_d,), actuator_power=ACTUATOR_POWER.subs(tau_s, 0)))
    with pytest.raises(SpecError, match="E_bar = S\\^T E is singular"):  # the steering torque does no work
        lagrange.torque_model(_car_spec(actuator_power=ACTUATOR_POWER.subs(tau_s, 0)))


@pytest.mark.slow  # derives the car's reduced model again (about 10 s)
def test_the_energy_proof_catches_wrong_velocity_terms(monkeypatch):
    """With V_bar dropped (a plausible slip in eq 18), the reduced car model creates energy."""
    from derive.models import lagrange
    from derive.models.pipeline import SpecError

    monkeypatch.setattr(lagrange, "reduced_velocity_terms", lambda spec: lagrange.quasi(spec) * 0)
    with pytest.raises(SpecError, match="model car: energy balance"):
        lagrange.torque_model(_car_spec())
