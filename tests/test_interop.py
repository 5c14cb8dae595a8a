"""python-control interop: its point_to_point on our FlatSystem agrees with our planners.

The boundary states and inputs handed to python-control come from our trajectory; its
plan is then solved by python-control alone (its own basis, its own boundary solve, our
forward/reverse maps), so agreement checks both the maps and the planners.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from flatsim import RobotParams, model
from flatsim import planning as pl

from conftest import random_flat

flatsys = pytest.importorskip("control.flatsys")
from flatsim import interop  # noqa: E402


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
