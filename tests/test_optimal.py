"""Optimal flat trajectories (CasADi Opti + IPOPT): exact boundary conditions, and limits and
obstacles met on grids 10 times denser than the optimiser's, checked here with the NumPy maps."""

from __future__ import annotations

import numpy as np
import pytest
from test_planning import endpoint_facts

from flatsim import RobotParams, model
from flatsim import optimal as op
from flatsim import planning as pl


def dense_facts(traj, params, n):
    t = np.linspace(0, traj.duration, n + 1)
    state, torque = traj.states(t, params)
    wheels = np.abs(model.wheel_speeds(state[:, 3], state[:, 4], params))
    peaks = {"v": np.abs(state[:, 3]).max(), "omega": np.abs(state[:, 4]).max(),
             "wheel_speed": wheels.max(), "torque": np.abs(torque).max()}
    return state, peaks


def check_plan(res, start, goal, params, limits, obstacles):
    traj = res.trajectory
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    endpoint_facts(traj, start, goal, params)
    state, torque = traj.states(np.array([0.0, traj.duration]), params)
    np.testing.assert_allclose(state[:, 4], 0, atol=1e-9)  # omega = 0: fully at rest
    np.testing.assert_allclose(torque, 0, atol=1e-9)
    # limits: 10x the optimiser's limit grid; obstacles: 10x its (denser) obstacle grid
    _, peaks = dense_facts(traj, params, 10 * res.grid)
    for name, bound in limits.items():
        assert peaks[name] <= bound * (1 + 1e-9), (name, peaks[name], bound)
    if obstacles:
        pos, _ = dense_facts(traj, params, 10 * op.OBSTACLE_FACTOR * res.grid)
        for cx, cy, r in obstacles:
            assert np.min(np.hypot(pos[:, 0] - cx, pos[:, 1] - cy)) >= r
    assert res.ok


def test_optimal_plan_goes_around_the_obstacle_the_closed_form_plan_hits():
    start, goal, T = (0.0, 0.0, 0.0), (1.5, 0.5, 0.0), 15.0
    obstacles = [(0.75, 0.25, 0.15)]
    limits = {"torque": 0.01, "v": 0.2}
    closed = pl.rest_to_rest(start, goal, T)
    pos = closed.eval(np.linspace(0, T, 3001), 0)[:, 0]
    assert np.min(np.hypot(pos[:, 0] - 0.75, pos[:, 1] - 0.25)) < 0.15  # straight through it
    res = op.solve(start, goal, T, None, limits=limits, obstacles=obstacles, grid=20)
    assert res.status == "Solve_Succeeded"
    check_plan(res, start, goal, None, limits, obstacles)


def test_reverse_plan_with_wheel_speed_and_torque_limits():
    p = RobotParams()
    start, goal = (0.0, 0.0, 0.0), (-1.2, 0.4, 0.3)
    limits = {"torque": 0.08, "wheel_speed": 16.0}
    obstacles = [(-0.6, 0.15, 0.1)]
    # the closed-form plan breaks the wheel-speed limit and hits the obstacle
    closed = pl.rest_to_rest(start, goal, 6.0)
    _, peaks = dense_facts(closed, p, 3000)
    assert peaks["wheel_speed"] > 16.0
    res = op.solve(start, goal, 6.0, p, limits=limits, obstacles=obstacles, grid=20)
    assert res.trajectory.gear[0] == -1
    check_plan(res, start, goal, p, limits, obstacles)


def test_plan_returns_the_trajectory_and_costs_differ():
    start, goal = (0.0, 0.0, 0.5), (2.0, 1.0, -0.5)
    jerk = op.plan(start, goal, 5.0, limits={"omega": 1.5})
    snap = op.plan(start, goal, 5.0, limits={"omega": 1.5}, cost="snap", grid=20)
    for traj in (jerk, snap):
        assert isinstance(traj, pl.FlatTrajectory)
        endpoint_facts(traj, np.array(start), np.array(goal))
    # each minimises its own cost: the integral of |F'''|^2 is lower for the jerk plan
    t, w = np.polynomial.legendre.leggauss(40)
    t = (t + 1) / 2 * 5.0
    jerk_cost = [np.sum(w * np.sum(tr.eval(t, 3)[:, 3] ** 2, axis=-1)) for tr in (jerk, snap)]
    assert jerk_cost[0] <= jerk_cost[1] * (1 + 1e-6)


def test_infeasible_limits_and_bad_input_are_refused():
    with pytest.raises(ValueError, match="limits"):
        op.solve((0, 0, 0), (1.5, 0.5, 0), 2.0, limits={"torque": 1e-4}, grid=10)
    with pytest.raises(ValueError, match="cost"):
        op.solve((0, 0, 0), (1, 0, 0), 2.0, cost="time")
    with pytest.raises(ValueError, match="degree"):
        op.solve((0, 0, 0), (1, 0, 0), 2.0, degree=9)
    with pytest.raises(ValueError, match="obstacles"):
        op.solve((0, 0, 0), (1, 0, 0), 2.0, obstacles=[(0.5, 0.5, -1.0)])


def test_bernstein_conversion_is_exact():
    rng = np.random.default_rng(3)
    P = rng.uniform(-1, 1, (12, 2))
    traj = op.trajectory_from_points(P, 3.0, 1)
    tau = np.linspace(0, 1, 33)
    N = len(P) - 1
    from math import comb

    bern = np.array([[comb(N, i) * x**i * (1 - x) ** (N - i) for i in range(N + 1)] for x in tau])
    np.testing.assert_allclose(traj.eval(3.0 * tau, 0)[:, 0], bern @ P, atol=1e-12)
