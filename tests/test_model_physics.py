"""The derived model against independent physics: limits, energy balance, symmetry."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from flatsim import RobotParams, model
from flatsim.integrate import rk4

from conftest import random_params, random_states


def test_table3_defaults():
    p = RobotParams()
    assert (p.m, p.I, p.b, p.d, p.r) == (11, 0.4136, 0.1, 0.04, 0.025)


@pytest.mark.parametrize(
    "field, value", [("m", 0), ("I", -1), ("b", float("nan")), ("r", float("inf")), ("d", -0.01), ("m", "11")]
)
def test_params_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=rf"RobotParams\.{field}"):
        RobotParams(**{field: value})


def test_d_zero_is_allowed():
    assert RobotParams(d=0).d == 0.0


def test_d_zero_decouples(rng):
    """m v' = (tau_r + tau_l)/r and I omega' = b (tau_r - tau_l)/r when the CM is on the axle."""
    p = RobotParams(d=0.0)
    x = random_states(rng, 50)
    tau = rng.uniform(-1, 1, (50, 2))
    rate = model.dynamics(x, tau, p)
    np.testing.assert_allclose(rate[:, 3], (tau[:, 0] + tau[:, 1]) / (p.r * p.m), rtol=1e-13)
    np.testing.assert_allclose(rate[:, 4], p.b * (tau[:, 0] - tau[:, 1]) / (p.r * p.I), rtol=1e-13)
    np.testing.assert_allclose(rate[:, 0], x[:, 3] * np.cos(x[:, 2]), rtol=1e-13)


def _drive(p, torque, theta0=0.3, duration=2.0):
    times = np.linspace(0, duration, 2001)
    x0 = np.array([0.5, -0.2, theta0, 0.0, 0.0])
    return rk4(lambda t, x: model.dynamics(x, torque, p), x0, times)


def test_equal_torques_drive_straight():
    p = RobotParams(d=0.0)
    traj = _drive(p, np.array([0.2, 0.2]))
    heading = np.array([np.cos(0.3), np.sin(0.3)])
    lateral = (traj[:, :2] - traj[0, :2]) @ np.array([-heading[1], heading[0]])
    assert np.max(np.abs(lateral)) < 1e-12
    assert np.max(np.abs(traj[:, 2] - 0.3)) < 1e-12
    # constant acceleration: s = a t^2 / 2 with a = 2 tau / (m r)
    a = 2 * 0.2 / (p.m * p.r)
    s = (traj[-1, :2] - traj[0, :2]) @ heading
    assert s == pytest.approx(a * 2.0**2 / 2, rel=1e-10)


def test_opposite_torques_spin_in_place():
    p = RobotParams(d=0.0)
    traj = _drive(p, np.array([0.05, -0.05]))
    assert np.max(np.abs(traj[:, :2] - traj[0, :2])) < 1e-12
    alpha = p.b * 0.1 / (p.r * p.I)
    assert traj[-1, 2] - 0.3 == pytest.approx(alpha * 2.0**2 / 2, rel=1e-10)


def test_power_balance(rng):
    """d/dt kinetic energy equals the wheel power tau_r theta_r' + tau_l theta_l' (any d)."""
    params = random_params(rng, 100)
    x = random_states(rng, 100)
    tau = rng.uniform(-1, 1, (100, 2))
    m, I, d = params[:, 0], params[:, 1], params[:, 3]
    v, w = x[:, 3], x[:, 4]
    rate = model.dynamics(x, tau, params)
    # kinetic energy on the admissible motion: CM speed^2 = v^2 + d^2 w^2
    dT = m * v * rate[:, 3] + (I + m * d**2) * w * rate[:, 4]
    power = np.sum(tau * model.wheel_speeds(v, w, params), axis=-1)
    np.testing.assert_allclose(dT, power, rtol=1e-10, atol=1e-12)


def test_wheel_speeds_roll_without_slip():
    p = RobotParams()
    got = model.wheel_speeds(np.array([1.0, 0.0]), np.array([0.0, 2.0]), p)
    np.testing.assert_allclose(got, [[40.0, 40.0], [8.0, -8.0]])


def test_inverse_dynamics_inverts_dynamics(rng):
    params = random_params(rng, 30)
    x = random_states(rng, 30)
    tau = rng.uniform(-1, 1, (30, 2))
    rates = model.dynamics(x, tau, params)[:, 3:]
    np.testing.assert_allclose(model.inverse_dynamics(x, rates, params), tau, rtol=1e-10, atol=1e-12)


def test_constraint_force_is_centripetal_when_d_zero(rng):
    """With the CM on the axle the wheels carry exactly the centripetal force m v omega."""
    p = RobotParams(d=0.0)
    x = random_states(rng, 20)
    tau = rng.uniform(-1, 1, (20, 2))
    np.testing.assert_allclose(model.constraint_force(x, tau, p), p.m * x[:, 3] * x[:, 4], rtol=1e-12)


def test_bad_shapes_are_rejected():
    with pytest.raises(ValueError, match="state"):
        model.dynamics(np.zeros(4), np.zeros(2))
    with pytest.raises(ValueError, match="flat"):
        model.flat_to_state(np.zeros((3, 2)))


def test_runtime_needs_no_sympy():
    code = (
        "import sys; sys.modules['sympy'] = None\n"
        "from flatsim import RobotParams, model\n"
        "f = model.casadi_functions()\n"
        "assert {'dynamics', 'wheel_speeds', 'flat_to_state', 'state_to_flat'} <= set(f)\n"
        "print(float(model.dynamics([0, 0, 0, 1, 0], [0, 0], RobotParams())[0]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "1.0"
