"""python-control interop: its point_to_point on our FlatSystem agrees with our planners.

The boundary states and inputs handed to python-control come from our trajectory; its
plan is then solved by python-control alone (its own basis, its own boundary solve, our
forward/reverse maps), so agreement checks both the maps and the planners.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from control import flatsys  # the test extra installs python-control: a missing extra fails, never skips

from flatsim import RobotParams, interop, model
from flatsim import planning as pl

from conftest import random_flat


def extended(traj, t, params):
    """Extended torque-model state ``[x, y, theta, v, omega, a]`` and input ``[a_dot, omega_dot]``."""
    t = np.atleast_1d(t)
    state, torque = traj.states(t, params)
    rates = model.dynamics(state, torque, params)
    jet = traj.eval(t, 3)
    a_dot = model.torque_decouple(state, rates[:, 3], jet[:, 3], 0.0)[:, 0]
    return np.column_stack([state, rates[:, 3]]), np.column_stack([a_dot, rates[:, 4]])


def test_point_to_point_agrees_with_hermite_on_the_torque_model(rng):
    p = RobotParams(m=8.0, I=0.3, b=0.12, d=0.03, r=0.03)
    sys = interop.to_flatsys(p)
    assert (sys.nstates, sys.ninputs) == (6, 2)
    T = 4.0
    for j0, jT in zip(random_flat(rng, 4, 4, min_speed=0.4), random_flat(rng, 4, 4, min_speed=0.4), strict=True):
        j0[2:] *= 0.1  # moderate accelerations and jerks: speed stays away from zero
        jT[2:] *= 0.1
        jT[0] = j0[0] + rng.uniform(1, 2, 2)
        ours = pl.hermite(j0, jT, T)
        t = np.linspace(0, T, 41)
        x_ours, u_ours = extended(ours, t, p)
        assert np.all(x_ours[:, 3] > 0.05), "non-zero speed throughout: both planners apply"
        theirs = flatsys.point_to_point(sys, T, x_ours[0], u_ours[0], x_ours[-1], u_ours[-1],
                                        basis=flatsys.PolyFamily(8, T))
        x, u = theirs.eval(t)
        np.testing.assert_allclose(x.T, x_ours, atol=1e-9)
        np.testing.assert_allclose(u.T, u_ours, atol=1e-9)
        # the wheel torques along python-control's plan are ours
        _, torque = ours.states(t, p)
        np.testing.assert_allclose(interop.torques(x.T, u.T, p), torque, atol=1e-9)
        # and its plan satisfies the system's update function (finite differences)
        h = 1e-5
        xp, _ = theirs.eval(t[1:-1] + h)
        xm, _ = theirs.eval(t[1:-1] - h)
        rhs = np.array([sys.dynamics(0.0, x[:, k], u[:, k]) for k in range(1, len(t) - 1)])
        np.testing.assert_allclose((xp - xm).T / (2 * h), rhs, atol=1e-6)


def test_point_to_point_agrees_with_the_quintic_on_the_kinematic_model(rng):
    sys = interop.to_flatsys(kind="kinematic")
    T = 3.0
    for j0, jT in zip(random_flat(rng, 4, 3, min_speed=0.5), random_flat(rng, 4, 3, min_speed=0.5), strict=True):
        j0[2] *= 0.1
        jT[2] *= 0.1
        jT[0] = j0[0] + rng.uniform(1, 2, 2)
        ours = pl.quintic(j0, jT, T)
        t = np.linspace(0, T, 31)
        x_ours, u_ours = model.kin_flat_to_state(ours.eval(t, 2))
        assert np.all(x_ours[:, 3] > 0.05)
        theirs = flatsys.point_to_point(sys, T, x_ours[0], u_ours[0], x_ours[-1], u_ours[-1],
                                        basis=flatsys.PolyFamily(6, T))
        x, u = theirs.eval(t)
        np.testing.assert_allclose(x.T, x_ours, atol=1e-9)
        np.testing.assert_allclose(u.T, u_ours, atol=1e-9)


def test_forward_and_reverse_are_inverse(rng):
    p = RobotParams()
    for _ in range(20):
        x = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-3, 3), rng.uniform(0.2, 1.5), rng.uniform(-1, 1, 2)]
        u = rng.uniform(-1, 1, 2)
        x_back, u_back = interop.torque_reverse(interop.torque_forward(x, u, p), p)
        np.testing.assert_allclose(x_back, x, atol=1e-12)
        np.testing.assert_allclose(u_back, u, atol=1e-12)


def test_python_control_rest_to_rest_misses_the_table4_heading():
    # Table 4: rest to rest, heading 0 at both ends. python-control can only pass rest
    # states (v = 0): the flags carry no heading, its plan is the straight line.
    sys = interop.to_flatsys()
    x0, xf = np.zeros(6), np.array([1.5, 0.5, 0.0, 0.0, 0.0, 0.0])
    theirs = flatsys.point_to_point(sys, 15.0, x0, np.zeros(2), xf, np.zeros(2), basis=flatsys.PolyFamily(8, 15.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        x, _ = theirs.eval(np.array([0.1, 14.9]))
    np.testing.assert_allclose(x[2], np.arctan2(0.5, 1.5), atol=1e-6)  # the line's direction, not 0
    ours = pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 15.0)
    state, _ = ours.states(np.array([0.0, 0.1, 14.9, 15.0]))
    assert np.all(np.abs(state[[0, 3], 2]) < 1e-12) and np.all(np.abs(state[[1, 2], 2]) < 1e-3)


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="kind"):
        interop.to_flatsys(kind="dynamic")


TABLE4 = ((0.0, 0.0, 0.0), (1.5, 0.5, 0.0), 15.0)


def straight_line_plan(sys, xf=(1.5, 0.5, 0, 0, 0, 0), **kwargs):
    """python-control's own plan between all-zero rest flags (PolyFamily(8): a degree-7 polynomial)."""
    return flatsys.point_to_point(sys, 15.0, np.zeros(6), np.zeros(2), np.array(xf, float), np.zeros(2),
                                  basis=flatsys.PolyFamily(8, 15.0), **kwargs)


def test_reverse_at_exact_rest_with_all_derivatives_zero_names_the_heading():
    for kind, rows in (("torque", 4), ("kinematic", 3)):
        sys = interop.to_flatsys(kind=kind)
        with pytest.raises(ValueError, match="heading theta is undetermined"):
            sys.reverse([np.r_[1.0, np.zeros(rows - 1)], np.r_[2.0, np.zeros(rows - 1)]])
    # python-control's Table 4 plan starts and ends at such a flag: eval there raises, never NaN
    theirs = straight_line_plan(interop.to_flatsys())
    for t in (0.0, 15.0):
        with pytest.raises(ValueError, match="theta"):
            theirs.eval(np.array([t]))


def test_reverse_at_rest_takes_the_heading_of_the_first_nonzero_derivative():
    sys = interop.to_flatsys()
    # F' = F'' = 0, F''' = 0.3 (cos 0.7, sin 0.7): k = 2; omega needs F'''', omega_dot F^(5)
    h = np.array([np.cos(0.7), np.sin(0.7)])
    rows = np.zeros((4, 2))
    rows[3] = 0.3 * h
    with pytest.raises(ValueError, match=r"omega depends on F\^\(4\).*6 rows"):
        sys.reverse([rows[:, 0], rows[:, 1]])
    n = np.array([-h[1], h[0]])
    full = np.vstack([rows, 0.24 * n, np.zeros(2)])  # F'''' = 0.24 n: G1 = F''''/3! = 0.04 n
    x, u = sys.reverse([full[:, 0], full[:, 1]])
    # G0 = F'''/2 = 0.15 h: omega = G0 x G1 / |G0|^2 = 0.04 / 0.15; a = 0, a_dot = |F'''|
    np.testing.assert_allclose(x, [0, 0, 0.7, 0, 0.04 / 0.15, 0], atol=1e-15)
    np.testing.assert_allclose(u[0], 0.3, rtol=1e-15)
    # k = 1 (F'' = a h, the rest state point_to_point starts from with a > 0): x round-trips
    x0 = np.array([0.2, -0.1, -2.0, 0.0, 0.3, 0.5])
    flag = interop.torque_forward(x0, [0.1, 0.0])
    with pytest.raises(ValueError, match="omega_dot"):
        sys.reverse([flag[:, 0], flag[:, 1]])  # omega_dot does not enter F''' at v = 0
    flag5 = np.vstack([flag, np.zeros(2)])
    x, u = sys.reverse([flag5[:, 0], flag5[:, 1]])
    np.testing.assert_allclose(x, x0, atol=1e-14)
    np.testing.assert_allclose(u[0], 0.1, atol=1e-14)


def test_table4_heading_at_rest_is_the_direction_of_the_first_nonzero_derivative():
    theirs = straight_line_plan(interop.to_flatsys())
    theirs.flaglen = [11, 11]  # rows up to F^(10): the degree-7 plan is complete
    x, _ = theirs.eval(np.array([0.0]))
    np.testing.assert_allclose(x[2], np.arctan2(0.5, 1.5), atol=1e-12)  # F'''' along (1.5, 0.5)
    np.testing.assert_allclose(x[3:], 0.0, atol=1e-12)
    # the heading-aware plan through python-control: Table 4's heading 0 at both rest ends
    ours = interop.rest_to_rest(*TABLE4)
    t = np.linspace(0.0, 15.0, 31)
    x, u = ours.eval(t)
    assert x.shape == (6, 31) and u.shape == (2, 31)  # python-control's time-last convention
    np.testing.assert_allclose(x[2, [0, -1]], 0.0, atol=1e-15)
    np.testing.assert_allclose(x[[3, 4, 5], 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(x[:2, -1], [1.5, 0.5], atol=1e-12)
    # its states are those of FlatTrajectory.states, and satisfy the system's update function
    state, torque = pl.rest_to_rest(*TABLE4).states(t)
    np.testing.assert_allclose(x[:5].T, state, atol=1e-12)
    np.testing.assert_allclose(interop.torques(x.T, u.T), torque, atol=1e-12)
    h = 1e-4
    xp, _ = ours.eval(t[1:-1] + h)
    xm, _ = ours.eval(t[1:-1] - h)
    sys = interop.to_flatsys()
    rhs = np.array([sys.dynamics(0.0, x[:, k], u[:, k]) for k in range(1, 30)])
    np.testing.assert_allclose((xp - xm).T / (2 * h), rhs, atol=1e-9)


def test_reverse_gear_plan_through_python_control():
    plan = pl.rest_to_rest((0.0, 0.0, 0.0), (-1.0, 0.3, 0.0), 10.0)  # behind the start: auto reverses
    assert plan.gear[0] == -1
    t = np.linspace(0, 10, 11)
    x, _ = interop.system_trajectory(plan).eval(t)
    state, _ = plan.states(t)
    np.testing.assert_allclose(x[:5].T, state, atol=1e-12)
    assert np.all(x[3, 1:-1] < 0)
    mixed = pl.chain([pl.rest_to_rest((0, 0, 0), (1, 1, np.pi / 2), 5.0),
                      pl.rest_to_rest((1, 1, np.pi / 2), (0, 2, 0), 5.0, direction="reverse")])
    with pytest.raises(ValueError, match="gear"):
        interop.system_trajectory(mixed)


def test_python_control_params_are_honoured():
    # translation along x: (tau_r + tau_l) / r = m (a - d omega^2) (eq 19), omega = 0 up to round-off
    sys = interop.to_flatsys()
    assert sys.params == {"m": 11.0, "I": 0.4136, "b": 0.1, "d": 0.04, "r": 0.025, "gear": 1.0}
    theirs = straight_line_plan(sys, xf=(1.5, 0, 0, 0, 0, 0), params={"m": 99})
    assert theirs.params == {"m": 99}
    t = np.linspace(1.0, 14.0, 6)
    x, u = theirs.eval(t)
    y11 = np.array([sys.output(0.0, x[:, k], u[:, k]) for k in range(len(t))])
    y99 = np.array([sys.output(0.0, x[:, k], u[:, k], theirs.params) for k in range(len(t))])
    np.testing.assert_allclose(y99[:, 2] + y99[:, 3], 99 * 0.025 * (x[5] - 0.04 * x[4] ** 2), rtol=1e-12)
    assert np.max(np.abs(x[4])) < 1e-9
    np.testing.assert_allclose((y99[:, 2] + y99[:, 3]) / (y11[:, 2] + y11[:, 3]), 99 / 11, rtol=1e-12)
    np.testing.assert_allclose(y99[:, 2], y99[:, 3], rtol=1e-8)


@pytest.mark.parametrize(("params", "match"), [
    ({"m": 0}, r"params\.m must be > 0"),
    ({"mass": 1.0}, "params.mass: unknown"),
    ({"gear": 0}, "params.gear"),
    ({"r": float("nan")}, r"params\.r must be finite"),
])
def test_python_control_bad_params_are_rejected_naming_the_key(params, match):
    with pytest.raises(ValueError, match=match):
        straight_line_plan(interop.to_flatsys(), params=params)


def test_kinematic_model_rejects_physical_params():
    sys = interop.to_flatsys(kind="kinematic")
    with pytest.raises(ValueError, match="params.m: the kinematic model has no physical parameters"):
        sys.forward(np.array([0, 0, 0, 1.0]), np.zeros(2), {"m": 99})


def test_system_trajectory_refuses_what_its_flag_cannot_carry():
    with pytest.raises(ValueError, match="stands still"):
        interop.system_trajectory(pl.rest_to_rest((1, 1, 0.3), (1, 1, 0.3), 5.0))
    # arriving at rest while decelerating (F'(T) = 0, F''(T) != 0): the flag gives the departure heading
    decel = pl.hermite([[0, 0], [1, 0]], [[1, 0], [0, 0]], 2.0)
    with pytest.raises(ValueError, match="arrives at rest"):
        interop.system_trajectory(decel)
