"""The Python API fails loudly (issue 15 item 5): ValueError naming the argument, rest limits or an error, never NaN.

Every expected value is an independent fact: eq 19 by hand, the direction of a derivative,
a limit computed on paper; and no call here may emit a RuntimeWarning (NaN in disguise).
"""

from __future__ import annotations

import inspect
import warnings

import numpy as np
import pytest

from flatsim import RobotParams, interop, model
from flatsim import planning as pl
from flatsim.planning import optimal

TABLE3 = RobotParams()


@pytest.fixture(autouse=True)
def _no_runtime_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        yield


@pytest.mark.parametrize("duration", [1e30, 1e-30])
def test_rest_to_rest_refuses_a_duration_float64_cannot_represent(duration):
    with pytest.raises(ValueError, match=r"^duration: .* representable in float64"):
        pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), duration)
    with pytest.raises(ValueError, match=r"^duration: .* representable in float64"):
        pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 15.0).scaled(duration)


def test_rest_to_rest_at_long_but_representable_durations_stays_finite_and_exact():
    # time scaling is exact: at T = 1e6 s the midpoint speed is 15/1e6 of the one at T = 15 s
    ref, _ = pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 15.0).states([7.5])
    state, torque = pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 1e6).states([0.0, 5e5, 1e6])
    assert np.all(np.isfinite(state)) and np.all(np.isfinite(torque))
    np.testing.assert_allclose(state[1, 3], ref[0, 3] * 15 / 1e6, rtol=1e-9)
    np.testing.assert_allclose(state[[0, 2], 2], 0.0, atol=1e-12)


@pytest.mark.parametrize(("index", "value", "match"), [
    (0, 0.0, r"params\.m must be > 0"),
    (4, 0.0, r"params\.r must be > 0"),
    (1, -1.0, r"params\.I must be > 0"),
    (3, -0.01, r"params\.d must be >= 0"),
    (2, np.nan, r"params\.b must be finite"),
])
def test_raw_params_are_validated_like_robot_params(index, value, match):
    p = TABLE3.as_array()
    p[index] = value
    for call in (lambda: model.dynamics([0, 0, 0, 1, 1], [1, 1], p),
                 lambda: model.inverse_dynamics([0, 0, 0, 1, 1], [0, 0], p),
                 lambda: model.wheel_speeds(1.0, 0.5, p)):
        with pytest.raises(ValueError, match=match):
            call()


def test_d_zero_is_a_valid_robot():
    p = RobotParams(d=0.0).as_array()
    # eq 19 with d = 0: v_dot = (tau_r + tau_l) / (m r), omega_dot = b (tau_r - tau_l) / (r I)
    rate = model.dynamics([0, 0, 0, 1.0, 1.0], [0.3, 0.1], p)
    np.testing.assert_allclose(rate[3:], [0.4 / (11 * 0.025), 0.1 * 0.2 / (0.025 * 0.4136)], rtol=1e-14)


def test_flat_to_state_at_rest_is_the_exact_limit():
    # F' = F'' = 0, F''' = j h(phi), F'''' = c n(phi): heading phi, v = 0, omega = c / (3 j)
    # (G0 = F'''/2, G1 = F''''/6, omega = G0 x G1 / |G0|^2), omega_dot = 0 (G0 . G1 = 0, F^(5) = 0);
    # eq 19 with v = v_dot = omega_dot = 0: tau_r = tau_l = -m d omega^2 r / 2
    phi, j, c = 2.5, 0.3, 0.12
    h, n = np.array([np.cos(phi), np.sin(phi)]), np.array([-np.sin(phi), np.cos(phi)])
    flat = np.array([[1.0, -2.0], [0, 0], [0, 0], j * h, c * n, [0, 0]])
    state, torque = model.flat_to_state(flat)
    omega = c / (3 * j)
    np.testing.assert_allclose(state, [1.0, -2.0, phi, 0.0, omega], atol=1e-15)
    np.testing.assert_allclose(torque, -11 * 0.04 * omega**2 * 0.025 / 2 * np.ones(2), rtol=1e-14)
    # batched, with moving rows alongside: the moving rows are those of the generated map
    moving = flat.copy()
    moving[1] = [0.5, 0.0]
    both, _ = model.flat_to_state(np.stack([flat, moving]))
    np.testing.assert_allclose(both[0], state[()], atol=1e-15)
    np.testing.assert_allclose(both[1, [2, 3]], [0.0, 0.5], atol=1e-15)


def test_flat_to_state_at_rest_raises_when_the_rows_do_not_determine_it():
    with pytest.raises(ValueError, match="^flat: .*heading theta is undetermined"):
        model.flat_to_state(np.zeros((4, 2)))
    rows = np.zeros((4, 2))
    rows[3] = [0.0, 1.0]  # F''' only: omega needs F''''
    with pytest.raises(ValueError, match=r"^flat: .*omega depends on F\^\(4\); pass rows F\.\.F\^\(5\) \(6 rows\)"):
        model.flat_to_state(rows)


def test_kinematic_reverse_at_rest():
    # F' = 0, F'' = a h, F''' = w: heading along F'', u_bar = |F''|, omega = n . F''' / (2 a)
    a, phi = 0.4, -1.0
    h, n = np.array([np.cos(phi), np.sin(phi)]), np.array([-np.sin(phi), np.cos(phi)])
    state, inputs = interop.kinematic_reverse(np.array([[0, 0], [0, 0], a * h, 0.2 * n + 0.7 * h]))
    np.testing.assert_allclose(state, [0, 0, phi, 0], atol=1e-15)
    np.testing.assert_allclose(inputs, [a, 0.2 / (2 * a)], atol=1e-15)
    with pytest.raises(ValueError, match="omega"):
        interop.kinematic_reverse(np.array([[0, 0], [0, 0], a * h]))


@pytest.mark.parametrize("eps", [np.nan, -1.0, np.inf, "small"])
def test_decouple_epsilon_is_validated(eps):
    x = np.array([0, 0, 0.3, 1.0])
    for call in (lambda: model.kin_decouple(x, [1, 1], eps),
                 lambda: model.kin_decouple_rate(x, [1, 1], [0, 0], eps),
                 lambda: model.torque_decouple(np.r_[x, 0.2], 0.1, [1, 1], eps)):
        with pytest.raises(ValueError, match="^epsilon: expected a finite number >= 0"):
            call()


def test_decouple_epsilon_zero_is_exact_away_from_rest_and_refused_at_rest():
    x = np.array([0, 0, 0.3, 0.5])
    delta = np.array([0.2, -0.1])
    u = model.kin_decouple(x, delta, 0.0)
    # eq 38: F'' = u_bar h + v omega n
    h, n = np.array([np.cos(0.3), np.sin(0.3)]), np.array([-np.sin(0.3), np.cos(0.3)])
    np.testing.assert_allclose(u[0] * h + 0.5 * u[1] * n, delta, atol=1e-15)
    x[3] = 0.0
    with pytest.raises(ValueError, match="^epsilon: 0 leaves 1/v unregularised"):
        model.kin_decouple(x, delta, 0.0)
    with pytest.raises(ValueError, match="^epsilon: 0 leaves 1/v unregularised"):
        model.torque_decouple(np.r_[x, 0.0], 0.0, delta, 0.0)
    u = model.kin_decouple(x, delta, 0.05)  # regularised at rest: omega = 0, u_bar = h . delta
    np.testing.assert_allclose(u, [h @ delta, 0.0], atol=1e-15)


@pytest.mark.parametrize("t", [[], [np.nan], [[0.0, 1.0]], ["a"]])
def test_trajectory_times_are_validated(t):
    traj = pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 15.0)
    for call in (traj.states, traj.eval, traj.gear_at):
        with pytest.raises(ValueError, match="t must be"):
            call(t)
    with pytest.raises(ValueError, match=r"t must lie in \[0, 15.0\]"):
        traj.states([16.0])


def test_shape_mismatches_name_the_arguments():
    with pytest.raises(ValueError, match=r"^state and torque and params: batch shapes do not broadcast"):
        model.dynamics(np.zeros((3, 5)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="^state and rates and params"):
        model.inverse_dynamics(np.zeros((3, 5)), np.zeros((3, 2)), np.tile(TABLE3.as_array(), (2, 1)))
    with pytest.raises(ValueError, match="^v and omega"):
        model.wheel_speeds(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="^leader_pose and follower_position"):
        model.formation_measure(np.zeros((2, 3)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"^state: expected shape \(\.\.\., 5\)"):
        model.dynamics(np.zeros(4), np.zeros(2))


def test_params_is_positional_or_keyword_everywhere():
    """Issue 13 item 7: one convention, ``params`` positional-or-keyword after the data arguments."""
    functions = [getattr(model, name) for name in ("dynamics", "inverse_dynamics", "constraint_force",
                                                   "wheel_speeds", "flat_to_state", "state_to_flat")]
    functions += [pl.rest_to_rest, pl.check_limits, pl.min_duration, pl.reverse_branch, pl.FlatTrajectory.states,
                  optimal.plan, optimal.solve]
    for f in functions:
        param = inspect.signature(f).parameters["params"]
        assert param.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD, f.__qualname__
        assert param.default is None, f.__qualname__
    # and a positional call means the same as a keyword one
    a = pl.rest_to_rest((0, 0, 0), (1, 0.5, 0), None, RobotParams(m=20.0), limits={"torque": 0.01})
    b = pl.rest_to_rest((0, 0, 0), (1, 0.5, 0), None, params=RobotParams(m=20.0), limits={"torque": 0.01})
    assert a.duration == b.duration


def test_near_rest_instants_keep_the_direction_of_motion():
    # 1 us from either end of Table 4 |F'| ~ 1e-13 < REST_TOL: the limit is used, and it must be on the
    # side the robot actually is (arriving at T, leaving at 0): heading within ~1e-6 of 0, never pi
    traj = pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 15.0)
    t = np.array([1e-6, 15.0 - 1e-6])
    state, _ = traj.states(t)
    assert np.all(np.abs(state[:, 2]) < 1e-5)
    x, _ = interop.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 15.0).eval(t)
    np.testing.assert_allclose(x[2], state[:, 2], atol=1e-12)
