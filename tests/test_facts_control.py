"""The control laws against what they promise (issue 18, mutation shard of ``flatsim/control.py``).

Facts, none taken from the code's output: the flatness law realises ``F'' = delta`` with
``delta = F_ref'' + rho1 e' + rho0 e`` (eqs 49-52; eq 38 inverted exactly when ``eps = 0``);
its reported rates ``u_bar'``, ``omega'`` and ``omega''`` are the time derivatives of
``u_bar``, ``omega`` along the closed loop (checked by central differences of the law on a
finely integrated motion); the PID of eq 68 on the body errors of eq 59 by hand; the
broadcast jet is the unicycle's ``F' = v h``, ``F'' = u_bar h + v omega n`` and the
derivative of ``F''``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatsim import control
from flatsim.backend import NumpyBackend

B = NumpyBackend()
GAINS = {"rho0_x": np.array([2.0]), "rho1_x": np.array([3.0]), "rho0_y": np.array([5.0]), "rho1_y": np.array([1.5])}
#: reference rows F..F'''' of a polynomial reference, Taylor-shifted to any time
REF = np.array([[1.0, 0.5], [0.4, 0.2], [0.05, -0.1], [0.02, 0.03], [-0.01, 0.02]])


def _col(*v: float) -> list[np.ndarray]:
    return [np.array([x]) for x in v]


def _ref_at(t: float) -> list[list[np.ndarray]]:
    rows = [sum(REF[k + j] * t**j / math.factorial(j) for j in range(5 - k)) for k in range(5)]
    return [[np.array([r[0]]), np.array([r[1]])] for r in rows]


def _law(X: np.ndarray, t: float, eps: float) -> control.FlatnessOutput:
    return control.flatness_law(B, _col(*X[:3]), np.array([X[3]]), _ref_at(t), GAINS, np.array([eps]))


def _rate(X: np.ndarray, t: float, eps: float) -> np.ndarray:
    out = _law(X, t, eps)
    return np.array([X[3] * math.cos(X[2]), X[3] * math.sin(X[2]), out.omega[0], out.u_bar[0]])


def _flow(X: np.ndarray, t: float, h: float, eps: float, steps: int = 20) -> np.ndarray:
    """The closed loop (eq 37 with the law) from ``t`` over ``h`` by fine RK4."""
    dt = h / steps
    for k in range(steps):
        s = t + k * dt
        k1 = _rate(X, s, eps)
        k2 = _rate(X + dt / 2 * k1, s + dt / 2, eps)
        k3 = _rate(X + dt / 2 * k2, s + dt / 2, eps)
        k4 = _rate(X + dt * k3, s + dt, eps)
        X = X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return X


@pytest.mark.parametrize("eps", [0.0, 0.3])
def test_flatness_law_realises_delta_and_its_rates_are_derivatives(eps):
    X0 = np.array([0.8, 0.7, 0.3, 0.5])  # off the reference: every error term is non-zero
    out = _law(X0, 0.0, eps)
    x, y, th, v = X0
    c, s = math.cos(th), math.sin(th)
    e = REF[0] - [x, y]
    e_dot = REF[1] - [v * c, v * s]
    delta = REF[2] + np.array([3.0, 1.5]) * e_dot + np.array([2.0, 5.0]) * e
    g = v / (v * v + eps * eps)  # eq 38 inverse, regularised
    assert out.u_bar[0] == pytest.approx(c * delta[0] + s * delta[1], rel=1e-12)
    assert out.omega[0] == pytest.approx(g * (-s * delta[0] + c * delta[1]), rel=1e-12)
    h = 1e-3
    plus, minus = _flow(X0, 0.0, h, eps), _flow(X0, 0.0, -h, eps)
    lp, lm = _law(plus, h, eps), _law(minus, -h, eps)
    assert out.u_bar_dot[0] == pytest.approx((lp.u_bar[0] - lm.u_bar[0]) / (2 * h), rel=1e-5)
    assert out.omega_dot[0] == pytest.approx((lp.omega[0] - lm.omega[0]) / (2 * h), rel=1e-5)
    assert out.omega_ddot[0] == pytest.approx((lp.omega_dot[0] - lm.omega_dot[0]) / (2 * h), rel=1e-5)


def test_flatness_law_on_the_reference_tracks_it_with_zero_error():
    # a robot exactly on a straight reference at 0.5 m/s along +x: no correction, no turn
    ref = [_col(2.0, 1.0), _col(0.5, 0.0), _col(0.1, 0.0), _col(0.0, 0.0)]
    out = control.flatness_law(B, _col(2.0, 1.0, 0.0), np.array([0.5]), ref, GAINS, np.array([0.0]))
    assert (out.u_bar[0], out.omega[0], out.u_bar_dot[0], out.omega_dot[0], out.omega_ddot[0]) == pytest.approx(
        (0.1, 0.0, 0.0, 0.0, 0.0), abs=1e-15)
    # four rows: the reference snap is taken as 0, the same as a fifth row of zeros
    four = control.flatness_law(B, _col(0.8, 0.7, 0.3), np.array([0.5]), _ref_at(0.0)[:4], GAINS, np.array([0.01]))
    five = _ref_at(0.0)[:4] + [_col(0.0, 0.0)]
    with_zero = control.flatness_law(B, _col(0.8, 0.7, 0.3), np.array([0.5]), five, GAINS, np.array([0.01]))
    assert four.omega_ddot[0] == pytest.approx(with_zero.omega_ddot[0], rel=1e-14)
    given = _law(np.array([0.8, 0.7, 0.3, 0.5]), 0.0, 0.01)
    assert given.omega_ddot[0] != pytest.approx(four.omega_ddot[0], rel=1e-6)  # the snap enters omega''


def test_heading_jerk_of_a_robot_turning_at_constant_rate():
    # constant speed v = 1 on a circle: delta = F'' = v omega n turns with the robot, so omega'' = 0
    th = 0.4
    c, s = math.cos(th), math.sin(th)
    one = np.array([1.0])
    for eps, w in ((0.0, 1.0), (0.5, 0.8)):  # omega = g q with g = v / (v^2 + eps^2) and q = n . delta = 1
        delta = [np.array([-s]), np.array([c])]                  # n
        delta_dot = [np.array([-w * c]), np.array([-w * s])]     # n' = -omega h
        delta_ddot = [np.array([w * w * s]), np.array([-w * w * c])]  # -omega^2 n
        jerk = control.heading_jerk(B, np.array([th]), one, 0 * one, w * one, 0 * one, 0 * one, delta, delta_dot,
                                    delta_ddot, eps * one)
        assert jerk[0] == pytest.approx(0.0, abs=1e-15)


def test_pid_as_printed_and_corrected_by_hand():
    th = math.pi / 2  # follower facing +y: its forward is +y, its left is -x
    pose = _col(1.0, 2.0, th)
    ref = [_col(0.5, 2.4), _col(0.0, 0.3), _col(-0.06, 0.0)]
    e_x, e_y = 0.4, 0.5  # forward 0.4 (along +y), left 0.5 (along -x)
    gains = {"kp_x": np.array([2.0]), "ki_x": np.array([0.5]), "kd_x": np.array([0.1]),
             "kp_y": np.array([3.0]), "ki_y": np.array([0.25]), "kd_y": np.array([0.2])}
    integral, filt = _col(0.2, -0.4), _col(0.3, 0.1)
    N = np.array([100.0])
    D_x, D_y = 100 * (e_x - 0.3), 100 * (e_y - 0.1)
    pid_x = 2.0 * e_x + 0.5 * 0.2 + 0.1 * D_x
    pid_y = 3.0 * e_y + 0.25 * -0.4 + 0.2 * D_y
    printed = control.pid_law(B, pose, ref, np.array([0.7]), integral, filt, gains, N, np.array([1.0]),
                              np.array([0.0]))
    assert printed.v[0] == pytest.approx(0.7 * pid_x, rel=1e-12) and printed.omega[0] == pytest.approx(pid_y, rel=1e-12)
    assert [printed.integral_dot[0][0], printed.integral_dot[1][0]] == pytest.approx([e_x, e_y], rel=1e-12)
    assert [printed.filter_dot[0][0], printed.filter_dot[1][0]] == pytest.approx([D_x, D_y], rel=1e-12)
    eps = 0.1
    corrected = control.pid_law(B, pose, ref, np.array([0.7]), integral, filt, gains, N, np.array([0.0]),
                                np.array([eps]))
    omega_ref = (0.0 * 0.0 - 0.3 * -0.06) / (0.3**2 + eps**2)
    assert corrected.v[0] == pytest.approx(0.3 + pid_x, rel=1e-12)
    assert corrected.omega[0] == pytest.approx(omega_ref + pid_y, rel=1e-12)


def test_body_errors_rotate_into_the_robot_frame():
    ex, ey = control.body_errors(B, _col(1.0, 1.0, math.pi / 2), _col(1.0, 3.0))
    assert (ex[0], ey[0]) == pytest.approx((2.0, 0.0), abs=1e-15)  # straight ahead
    ex, ey = control.body_errors(B, _col(0.0, 0.0, math.pi), _col(0.0, 1.0))
    assert (ex[0], ey[0]) == pytest.approx((0.0, -1.0), abs=1e-15)  # facing -x, +y is on the right


def test_broadcast_is_the_unicycle_jet():
    x, y, th, v, u, w, ud, wd = 1.0, -1.0, 0.6, 0.8, 0.2, 0.5, -0.1, 0.3
    rows, heading = control.broadcast(B, _col(x, y, th), np.array([v]), np.array([u]), np.array([w]), np.array([ud]),
                                      np.array([wd]))
    c, s = math.cos(th), math.sin(th)
    got = np.array([[r[0][0], r[1][0]] for r in rows])
    F1 = [v * c, v * s]
    F2 = [u * c - v * w * s, u * s + v * w * c]
    # F''' = d/dt F'': (u' c - u w s) - (u w s + v w' s + v w^2 c), ...
    F3 = [ud * c - 2 * u * w * s - v * wd * s - v * w * w * c, ud * s + 2 * u * w * c + v * wd * c - v * w * w * s]
    np.testing.assert_allclose(got, [[x, y], F1, F2, F3], rtol=1e-14)
    assert [h[0] for h in heading] == pytest.approx([th, w, wd, 0.0])
    _, heading = control.broadcast(B, _col(x, y, th), np.array([v]), np.array([u]), np.array([w]), np.array([ud]),
                                   np.array([wd]), np.array([0.7]))
    assert heading[3][0] == 0.7


@pytest.mark.parametrize("th", [0.6, -2.3])
def test_body_errors_at_any_heading_rotate_back_to_the_world_error(th):
    # eq 59 is R(theta)^T (p_ref - p): same length, and R(theta) maps it back
    pose, ref = _col(0.4, -0.2, th), _col(1.1, 0.9)
    d = np.array([0.7, 1.1])
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    ex, ey = control.body_errors(B, pose, ref)
    np.testing.assert_allclose(R @ [ex[0], ey[0]], d, rtol=1e-14)
    zero = _col(0.0, 0.0)
    gains = {k: np.array([1.0 if k.startswith("kp") else 0.0]) for k in control.PID_GAINS}
    out = control.pid_law(B, pose, [ref, zero, zero], np.array([1.0]), zero, [ex, ey], gains, np.array([100.0]),
                          np.array([1.0]), np.array([0.1]))
    np.testing.assert_allclose(R @ [out.integral_dot[0][0], out.integral_dot[1][0]], d, rtol=1e-14)
    np.testing.assert_allclose([out.v[0], out.omega[0]], [ex[0], ey[0]], rtol=1e-14)  # kp = 1, v_j = 1, no I, D
