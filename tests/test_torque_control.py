"""Torque-level flatness control on the torque plant: error dynamics, exactness, saturation.

Facts checked: the closed loop reproduces the reference to integration accuracy from exact
initial conditions (with fourth-order convergence in the step), the flat-output error of
a perturbed run follows the analytic solution of ``e''' + k2 e'' + k1 e' + k0 e = 0``, and
saturated runs complete within the limit and report the time spent saturated.
"""

from __future__ import annotations

import numpy as np
import pytest

from flatsim import RobotParams
from flatsim import planning as pl
from flatsim import torque_control as tc


def test_gains_place_the_requested_poles(rng):
    for _ in range(20):
        re = -rng.uniform(0.1, 5, 2)
        im = rng.uniform(0, 3)
        poles = np.array([re[0] + 1j * im, re[0] - 1j * im, re[1]])
        k = tc.gains_from_poles(poles)
        for row in k:
            got = np.roots([1.0, row[2], row[1], row[0]])
            np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(poles), atol=1e-8)
    both = tc.gains_from_poles([[-1, -2, -3], [-4, -5, -6]])
    np.testing.assert_allclose(both, [[6, 11, 6], [120, 74, 15]])


@pytest.mark.parametrize("poles, match", [((-1, -2, 0.5), "negative"), ((-1 + 1j, -1 + 1j, -2), "conjugate"),
                                          ((-1, -2), "poles")])
def test_bad_poles_are_refused(poles, match):
    with pytest.raises(ValueError, match=match):
        tc.gains_from_poles(poles)


def test_exact_initial_conditions_track_to_integration_accuracy():
    trajs = [pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 5.0),  # the thesis-corrected leader, faster
             pl.rest_to_rest((0, 0, 0.3), (-1.0, 0.2, 0.6), 6.0),  # a reversing plan
             pl.rest_to_rest((1, 1, 2.0), (2.5, -0.5, -1.0), 8.0)]
    params = np.array([RobotParams().as_array(), [5.0, 0.2, 0.15, 0.0, 0.04], [20.0, 0.9, 0.25, 0.08, 0.05]])
    errs = []
    for dt in (0.04, 0.02):
        run = tc.simulate(trajs, params, dt=dt)
        assert run.state.shape == (len(run.time), 3, 5)
        errs.append(run.position_error.max(axis=0))
        assert np.all(np.abs(run.heading_error) < 1e-4)
        assert not run.saturated.any() and np.all(run.saturation_time == 0)
    assert np.all(errs[1] < 1e-7)
    assert np.all(errs[1] < errs[0] / 8)  # converges with the RK4 order (2^4 = 16 per halving)
    # the batch is the same as separate runs
    single = tc.simulate(trajs[1], params[1], dt=0.02, t_end=8.0)
    np.testing.assert_allclose(single.state[:, 0], run.state[:, 1], atol=1e-13)


def analytic_error(poles, e0, t):
    """Solution of the linear error dynamics from ``(e, e', e'') = (e0, 0, 0)``, distinct poles."""
    V = np.vander(poles, 3, increasing=True).T  # V[j, i] = p_i^j
    c = np.linalg.solve(V, np.array([e0, 0.0, 0.0]))
    return np.exp(np.outer(t, poles)) @ c


def test_perturbed_run_follows_the_analytic_error_dynamics():
    # a reference that keeps moving (boundary speeds non-zero), so the decoupling is exact
    start = [[0.0, 0.0], [0.5, 0.1], [0.0, 0.05], [0.0, 0.0]]
    goal = [[2.0, 1.2], [0.3, 0.4], [0.0, 0.0], [0.0, 0.0]]
    traj = pl.hermite(start, goal, 5.0)
    ref_state, _ = traj.states(np.linspace(0, 5, 501))
    assert ref_state[:, 3].min() > 0.2
    poles = np.array([[-1.0, -2.0, -3.0], [-1.5, -2.5, -4.0]])
    x0, _ = traj.states(np.array([0.0]))
    delta = np.array([0.02, -0.015])
    x0[0, :2] += delta  # same heading, speed and yaw rate: e' = e'' = 0 at t = 0
    run = tc.simulate(traj, poles=poles, dt=0.005, x0=x0, epsilon=0.0)
    e = run.state[:, 0, :2] - run.reference[:, 0, :2]
    for axis in range(2):
        np.testing.assert_allclose(e[:, axis], analytic_error(poles[axis], delta[axis], run.time), atol=1e-9)


def test_saturated_run_completes_within_the_limit_and_reports_saturation_time():
    traj = pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 6.0)
    free = tc.simulate(traj, dt=0.02)
    peak = np.abs(free.torque).max()
    for mode in ("clip", "scale"):
        run = tc.simulate(traj, dt=0.02, torque_limit=0.9 * peak, saturation=mode)
        assert np.all(np.isfinite(run.state))
        assert np.abs(run.torque).max() <= 0.9 * peak * (1 + 1e-12)
        sat = run.saturation_time[0]
        assert 0 < sat < traj.duration
        assert sat == pytest.approx(np.sum(run.saturated[:-1, 0]) * 0.02)
        # the commanded torque exceeds the limit exactly where saturation is reported
        over = np.abs(run.torque_cmd[:, 0]).max(axis=-1) > 0.9 * peak * (1 + 1e-12)
        np.testing.assert_array_equal(over, run.saturated[:, 0])
        assert run.position_error[-1, 0] < 0.01  # mild saturation: still arrives
    # a limit above the need changes nothing
    loose = tc.simulate(traj, dt=0.02, torque_limit=2 * peak)
    np.testing.assert_allclose(loose.state, free.state, atol=1e-12)
    assert loose.saturation_time[0] == 0


def test_cascade_baseline_runs_on_the_torque_plant():
    traj = pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 15.0)
    # robot 0 starts exactly on the plan, robot 1 behind it with a heading error
    x0 = np.array([[0.0, 0.0, 0.0, 0.0, 0.0], [-0.03, 0.02, 0.1, 0.0, 0.0]])
    torque = tc.simulate([traj, traj], dt=0.02, x0=x0)
    cascade = tc.simulate_cascade([traj, traj], dt=0.02, x0=x0)
    assert cascade.position_error[:, 0].max() < 1e-3  # tracks, limited by its 1/v regularisation
    assert torque.position_error[:, 0].max() < cascade.position_error[:, 0].max()
    # from the offset both converge; the torque-level torques start continuously at 0
    assert torque.position_error[-1, 1] < 1e-3 and cascade.position_error[-1, 1] < 1e-3
    assert np.abs(torque.torque[0, 1]).max() < 1e-12
    assert np.abs(cascade.torque[0, 1]).max() > 1e-3  # the kinematic design steps its acceleration


@pytest.mark.parametrize(
    "kwargs, match",
    [(dict(dt=0.0), "dt"), (dict(x0=np.zeros(4)), "x0"), (dict(epsilon=-1.0), "epsilon"),
     (dict(torque_limit=-1.0), "torque_limit"), (dict(saturation="soft", torque_limit=1.0), "saturation"),
     (dict(t_end=-1.0), "t_end")],
)
def test_bad_simulation_input_names_the_field(kwargs, match):
    traj = pl.rest_to_rest((0, 0, 0), (1, 0, 0), 2.0)
    with pytest.raises(ValueError, match=match):
        tc.simulate(traj, **kwargs)
