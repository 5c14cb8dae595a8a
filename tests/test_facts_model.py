"""The model's doors to ``generated/`` against hand-computed values (issue 18, mutation shard of model.py).

Hand values from the equations: eq 11 wheel rates ``(v +- b omega) / r``; eqs 20-24 at zero
torque ``v_dot = d omega^2``, ``omega_dot = -m d v omega / (I + m d^2)``; eq 19 at ``v = 0``,
``omega_dot = 0``: each wheel torque ``r m (v_dot - d omega^2) / 2``; the rest limit from
flat paths whose heading is known in closed form (``F'(s) = s (1, u(s))`` moves along
``atan u``). Table 3: m = 11, I = 0.4136, b = 0.1, d = 0.04, r = 0.025.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatsim import RobotParams, model

M, I_, B, D, R = 11.0, 0.4136, 0.1, 0.04, 0.025


# ---------------------------------------------------------------- parameters and shapes

def test_params_array_defaults_to_table3_and_accepts_batches():
    np.testing.assert_array_equal(model.params_array(None), [M, I_, B, D, R])
    np.testing.assert_array_equal(model.params_array(RobotParams(m=2.0)), [2.0, I_, B, D, R])
    batch = [[1, 1, 1, 0, 1], [2, 2, 2, 2, 2]]  # d = 0 is allowed
    np.testing.assert_array_equal(model.params_array(batch), batch)


@pytest.mark.parametrize(("params", "message"), [
    ("abc", "params: expected RobotParams or numbers [m, I, b, d, r], got 'abc'"),
    ([1, 2, 3], "params: expected shape (..., 5) [m, I, b, d, r], got (3,)"),
    ([1, math.nan, 1, 0, 1], "params.I must be finite, got nan"),
    ([[1, 1, 1, 0, 1], [1, 1, 1, 0, math.inf]], "params.r must be finite, got [ 1. inf]"),
    ([0, 1, 1, 0, 1], "params.m must be > 0, got 0.0"),
    ([[1, 1, 1, 0, 1], [1, 1, -2, 0, 1]], "params.b must be > 0, got -2.0"),
    ([1, 1, 1, -0.1, 1], "params.d must be >= 0, got -0.1"),
    ([1, 0, 1, 0, 1], "params.I must be > 0, got 0.0"),
    ([1, 1, 1, 0, 0], "params.r must be > 0, got 0.0"),
])
def test_params_array_errors_name_the_parameter(params, message):
    with pytest.raises(ValueError) as err:
        model.params_array(params)
    assert str(err.value) == message


def test_shape_and_batch_errors_name_the_argument():
    cases = [
        (lambda: model.dynamics([0, 0, 0, 0], [0, 0]), "state: expected shape (..., 5), got (4,)"),
        (lambda: model.dynamics(np.float64(1.0), [0, 0]), "state: expected shape (..., 5), got ()"),
        (lambda: model.dynamics([["a"] * 5], [0, 0]), "state: expected numbers of shape (..., 5), got [['a', 'a', "
                                                      "'a', 'a', 'a']]"),
        (lambda: model.dynamics(np.zeros((3, 5)), np.zeros((2, 2))),
         "state and torque and params: batch shapes do not broadcast (state (3, 5), torque (2, 2), params (5,))"),
        (lambda: model.flat_to_state(np.zeros((3, 2))),
         "flat: expected shape (..., 4, 2) (rows F, F', ...), got (3, 2)"),
        (lambda: model.flat_to_state(np.zeros((4, 3))),
         "flat: expected shape (..., 4, 2) (rows F, F', ...), got (4, 3)"),
        (lambda: model.flat_to_state(np.zeros(2)), "flat: expected shape (..., 4, 2) (rows F, F', ...), got (2,)"),
        (lambda: model.flat_to_state([["x", "y"]] * 4), "flat: expected numbers of shape (..., 4, 2), got "
                                                        "[['x', 'y'], ['x', 'y'], ['x', 'y'], ['x', 'y']]"),
        (lambda: model.wheel_speeds([1, 2, 3], [1, 2]),
         "v and omega: batch shapes do not broadcast (v (3,), omega (2,))"),
        (lambda: model.kin_flat_to_state(np.zeros((2, 2))), "flat: expected shape (..., 3, 2) (rows F, F', ...), got "
                                                            "(2, 2)"),
        (lambda: model.formation_reference_flat(np.zeros((4, 2)), [1, 0]),
         "leader_flat: expected shape (..., 5, 2) (rows F, F', ...), got (4, 2)"),
        (lambda: model.formation_measure([0, 0], [1, 1]), "leader_pose: expected shape (..., 3), got (2,)"),
        (lambda: model.formation_measure(np.zeros((2, 3)), np.zeros((3, 2))),
         "leader_pose and follower_position: batch shapes do not broadcast (leader_pose (2, 3), "
         "follower_position (3, 2))"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError) as err:
            call()
        assert str(err.value) == message


@pytest.mark.parametrize(("epsilon", "v", "message"), [
    ("x", 1.0, "epsilon: expected a finite number >= 0, got 'x'"),
    (-0.1, 1.0, "epsilon: expected a finite number >= 0 (the regularisation of 1/v), got -0.1"),
    (math.nan, 1.0, "epsilon: expected a finite number >= 0 (the regularisation of 1/v), got nan"),
    (0.0, 0.0, "epsilon: 0 leaves 1/v unregularised, and the state has v = 0; pass epsilon > 0"),
])
def test_epsilon_checks(epsilon, v, message):
    with pytest.raises(ValueError) as err:
        model.kin_decouple([0, 0, 0, v], [1, 0], epsilon)
    assert str(err.value) == message


# ---------------------------------------------------------------- the maps, by hand

def test_wheel_speeds_eq11_and_broadcast():
    np.testing.assert_allclose(model.wheel_speeds([1.0, 0.0], [0.0, 1.0]), [[1 / R, 1 / R], [B / R, -B / R]])
    np.testing.assert_allclose(model.wheel_speeds([0.5, 1.0], 0.2), [[(0.5 + B * 0.2) / R, (0.5 - B * 0.2) / R],
                                                                     [(1 + B * 0.2) / R, (1 - B * 0.2) / R]])
    np.testing.assert_allclose(model.wheel_speeds(1.0, 1.0, [1, 1, 0.5, 0, 2]), [0.75, 0.25])


def test_dynamics_at_zero_torque_and_inverse_dynamics_at_rest_by_hand():
    th, v, w = 0.3, 0.5, 0.2
    got = model.dynamics([[0, 0, th, v, w]], [[0, 0]])
    np.testing.assert_allclose(got, [[v * math.cos(th), v * math.sin(th), w, D * w**2,
                                      -M * D * v * w / (I_ + M * D**2)]], rtol=1e-12)
    each = R * M * (0.5 - D * 0.1**2) / 2
    np.testing.assert_allclose(model.inverse_dynamics([[1, 2, 0, 0, 0.1]], [[0.5, 0.0]]), [[each, each]], rtol=1e-12)
    rates = model.dynamics([1, 2, 0, 0, 0.1], [each, each])[3:]
    np.testing.assert_allclose(rates, [0.5, 0.0], atol=1e-12)
    # a straight run at constant speed needs no torque and no lateral force
    assert model.constraint_force([0, 0, 1.0, 0.7, 0.0], [0, 0]) == pytest.approx(0.0, abs=1e-15)
    assert model.constraint_force(np.zeros((3, 5)), np.zeros((3, 2))).shape == (3,)


def test_constraint_force_is_the_centripetal_force_without_offset():
    # d = 0: the lateral force keeps the robot on its circle, m v omega (v^2 / radius)
    got = model.constraint_force([0, 0, 0, 2.0, 0.5], [0, 0], [3.0, 1.0, 0.2, 0.0, 0.05])
    assert abs(got) == pytest.approx(3.0 * 2.0 * 0.5, rel=1e-12)


def test_kinematic_maps_of_a_straight_line_and_decoupling_identities():
    state, inputs = model.kin_flat_to_state([[[3, 4], [1, 0], [0.5, 0]]])
    np.testing.assert_allclose(state, [[3, 4, 0, 1]]) and np.testing.assert_allclose(inputs, [[0.5, 0]])
    np.testing.assert_allclose(model.kin_state_to_flat(state, inputs), [[[3, 4], [1, 0], [0.5, 0]]], atol=1e-15)
    np.testing.assert_allclose(model.kin_dynamics([0, 0, math.pi / 2, 2.0], [0.3, 0.1]), [0, 2.0, 0.1, 0.3],
                               atol=1e-15)
    x = np.array([0.0, 0.0, 0.4, 1.5])
    u = model.kin_decouple(x, [0.2, -0.3], 0.0)  # exact inverse: F'' is delta
    np.testing.assert_allclose(model.kin_state_to_flat(x, u)[2], [0.2, -0.3], atol=1e-14)
    # at rest the regularised inverse accelerates along the heading and does not turn (v / (v^2 + eps^2) = 0)
    np.testing.assert_allclose(model.kin_decouple([0, 0, 0, 0.0], [0.2, 0.5], 0.01), [0.2, 0.0], atol=1e-15)
    np.testing.assert_allclose(model.kin_decouple([[0, 0, 0, 2.0]], [[0.0, 1.0]], [0.01]),
                               [[0.0, 2.0 / (4 + 1e-4)]], rtol=1e-12)


def test_kin_decouple_rate_is_the_derivative_along_a_motion():
    # u(t) = decouple(x(t), delta(t)) on the kinematic model: compare with a central difference
    x0, d0, dd = np.array([0.0, 0.0, 0.4, 1.5]), np.array([0.2, -0.3]), np.array([0.1, 0.05])
    u0 = model.kin_decouple(x0, d0, 0.01)
    h = 1e-6
    xdot = model.kin_dynamics(x0, u0)
    up = model.kin_decouple(x0 + h * xdot, d0 + h * dd, 0.01)
    um = model.kin_decouple(x0 - h * xdot, d0 - h * dd, 0.01)
    np.testing.assert_allclose(model.kin_decouple_rate(x0, d0, dd, 0.01), (up - um) / (2 * h), rtol=1e-6)


def test_torque_decouple_realises_the_jerk():
    x, a, mu = np.array([0.0, 0.0, 0.4, 1.5, 0.3]), 0.2, np.array([0.1, -0.2])
    a_dot, w_dot = model.torque_decouple(x, a, mu, 0.0)
    # F''' of the torque model: d/dt [a c - v w s, a s + v w c] with c, s of theta
    th, v, w = x[2], x[3], x[4]
    c, s = math.cos(th), math.sin(th)
    jerk = [a_dot * c - 2 * a * w * s - v * w_dot * s - v * w**2 * c, a_dot * s + 2 * a * w * c + v * w_dot * c
            - v * w**2 * s]
    np.testing.assert_allclose(jerk, mu, atol=1e-12)
    with pytest.raises(ValueError, match="^mu: expected shape"):
        model.torque_decouple(x, a, [1, 2, 3], 0.1)


def test_formation_measure_and_reference_conventions():
    np.testing.assert_allclose(model.formation_measure([0, 0, 0], [-1, 0]), [1, 0], atol=1e-15)
    np.testing.assert_allclose(model.formation_measure([0, 0, 0], [0, -1]), [1, math.pi / 2], atol=1e-15)
    np.testing.assert_allclose(model.formation_measure([1, 1, math.pi / 2], [1, 0]), [1, 0], atol=1e-15)
    # a leader at rest at (2, 1) heading pi/2; l = 0.5, phi = 0: the follower 0.5 m behind, i.e. at (2, 0.5)
    flat = np.array([[2.0, 1.0], [0, 0], [0, 0], [0, 0]])
    ref4 = model.formation_reference(flat, [math.pi / 2, 0, 0, 0], [0.5, 0.0])
    np.testing.assert_allclose(ref4, [[2, 0.5], [0, 0], [0, 0], [0, 0]], atol=1e-15)
    ref3 = model.formation_reference(flat[:3], [math.pi / 2, 0, 0], [0.5, 0.0])
    assert ref3.shape == (3, 2)
    np.testing.assert_allclose(ref3, ref4[:3], atol=1e-15)
    # a leader turning on the spot at 1 rad/s: the follower at l = 1 moves at 1 m/s, perpendicular to l
    spin = model.formation_reference(flat, [0.0, 1.0, 0.0, 0.0], [1.0, 0.0])
    np.testing.assert_allclose(spin[:2], [[1, 1], [0, -1]], atol=1e-15)
    with pytest.raises(ValueError) as err:
        model.formation_reference(np.zeros((5, 2)), np.zeros(5), [1, 0])
    assert str(err.value) == "leader_flat: expected shape (..., 3 or 4, 2), got (5, 2)"
    with pytest.raises(ValueError) as err:
        model.formation_reference(np.zeros(2), np.zeros(1), [1, 0])
    assert str(err.value) == "leader_flat: expected shape (..., 3 or 4, 2), got (2,)"
    with pytest.raises(ValueError) as err:
        model.formation_reference(np.zeros((3, 3)), np.zeros(3), [1, 0])
    assert str(err.value) == "leader_flat: expected shape (..., 3 or 4, 2), got (3, 3)"
    with pytest.raises(ValueError) as err:
        model.formation_reference(np.zeros((4, 2)), np.zeros(3), [1, 0])
    assert str(err.value) == "leader_heading: expected shape (..., 4) to match leader_flat, got (3,)"
    five = np.array([[2.0, 1.0], [1.0, 0], [0, 0], [0, 0], [0, 0]])  # moving along +x at 1 m/s: heading 0
    np.testing.assert_allclose(model.formation_reference_flat(five, [0.5, 0.0]), [[1.5, 1.0], [1, 0], [0, 0], [0, 0]],
                               atol=1e-15)


# ---------------------------------------------------------------- rest

@pytest.mark.parametrize(("taylor", "kw", "expected"), [
    # F'(s) = s (2, 0) + s^2 (0, 1): heading atan(s / 2): omega 1/2, omega_dot 0; v = s sqrt(4 + s^2)
    ([[0, 0], [2, 0], [0, 1], [0, 0]], {}, [0, 0.5, 0, 2, 0]),
    # F'(s) = s (1, s + s^2): heading atan(s + s^2): omega 1, omega_dot 2; v = s + O(s^3)
    ([[0, 0], [1, 0], [0, 1], [0, 1]], {}, [0, 1, 2, 1, 0]),
    # F'(s) = s (1 + s)(1, s): heading atan s: omega 1, omega_dot 0; v = s + s^2 + ...: v_ddot 2
    ([[0, 0], [1, 0], [1, 1], [0, 1]], {}, [0, 1, 0, 1, 2]),
    # arriving (s < 0) along +x: F'(s) = s (1, 0) points to -x, so the heading is pi and v falls
    ([[0, 0], [1, 0], [0, 0], [0, 0]], {"side": -1.0}, [math.pi, 0, 0, -1, 0]),
    # reversing: heading opposite to the motion, v = -|F'|
    ([[0, 0], [1, 0], [0, 0], [0, 0]], {"gear": -1.0}, [math.pi, 0, 0, -1, 0]),
    # F'(s) = 3 s^2 (0, 1): along +y on both sides, v = 3 s^2
    ([[0, 0], [0, 0], [0, 3]], {"complete": True}, [math.pi / 2, 0, 0, 0, 6]),
    ([[0, 0], [0, 0], [0, 3]], {"complete": True, "side": -1.0}, [math.pi / 2, 0, 0, 0, 6]),
    # near rest, F' tiny and pointing back: arriving, whatever side says
    ([[-1e-12, 0], [1, 0], [0, 0], [0, 0]], {"side": 1.0}, [math.pi, 0, 0, -1, 0]),
    # F'' = 1e-10 is below REST_TOL relative to F''' / 2 = 1e3: the first non-zero one is F'''
    ([[0, 0], [1e-10, 0], [1e3, 0]], {"complete": True}, [0, 0, 0, 0, 2e3]),
])
def test_rest_limit_of_paths_with_known_heading(taylor, kw, expected):
    np.testing.assert_allclose(model.rest_limit(taylor, 3, **kw), expected, atol=1e-12)


def test_rest_limit_levels_and_errors():
    # level 1 needs only G(0): two rows suffice when F'' != 0
    np.testing.assert_allclose(model.rest_limit([[0, 0], [0, 2]], 1)[[0, 3]], [math.pi / 2, 2])
    with pytest.raises(ValueError) as err:
        model.rest_limit([[0, 0], [0, 0], [0, 0]], 1, name="goal")
    assert str(err.value) == ("goal: at rest (F' = 0) every higher derivative given is zero, so the heading "
                              "theta is undetermined by the flat outputs; give the first non-zero derivative of F "
                              "(more rows)")
    with pytest.raises(ValueError) as err:
        model.rest_limit([[0, 0], [1, 0], [0, 1]], 3)
    assert str(err.value) == ("flat: at this rest F^(2) is the first non-zero derivative, so omega_dot depends on "
                              "F^(4); pass rows F..F^(4) (5 rows), got 4")
    with pytest.raises(ValueError) as err:
        model.rest_limit([[0, 0], [1, 0]], 2)
    assert str(err.value) == ("flat: at this rest F^(2) is the first non-zero derivative, so omega depends on "
                              "F^(3); pass rows F..F^(3) (4 rows), got 3")
    with pytest.raises(ValueError, match="undetermined"):
        model.rest_limit(np.zeros((0, 2)), 1)


def test_taylor_of_rows_divides_by_factorials():
    rows = np.array([[9, 9], [1, 2], [3, 4], [6, 12], [24, 48]], dtype=float)
    np.testing.assert_array_equal(model.taylor_of_rows(rows), [[1, 2], [3, 4], [3, 6], [4, 8]])


def test_flat_to_state_at_rest_uses_the_limit_and_batches_with_moving_rows():
    rest = np.array([[1.0, 2.0], [0, 0], [0.5, 0], [0, 0.1], [0, 0]])  # F'' along +x, F''' turns left
    state, torque = model.flat_to_state(rest)
    # omega = (F'' x F'''/2) / |F''|^2 = 0.5 * 0.05 / 0.25 = 0.1; v_dot = |F''| = 0.5, omega_dot = 0
    np.testing.assert_allclose(state, [1, 2, 0, 0, 0.1], atol=1e-15)
    each = R * M * (0.5 - D * 0.1**2) / 2
    np.testing.assert_allclose(torque, [each, each], rtol=1e-12)
    moving = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.05], [-0.005, 0.0], [0, 0]])
    s_m, t_m = model.flat_to_state(moving)
    both_s, both_t = model.flat_to_state(np.stack([[moving, rest], [rest, moving]]))
    assert both_s.shape == (2, 2, 5) and both_t.shape == (2, 2, 2)
    np.testing.assert_allclose(both_s[0, 1], state, atol=1e-15) and np.testing.assert_allclose(both_s[1, 0], state,
                                                                                               atol=1e-15)
    np.testing.assert_allclose(both_s[0, 0], s_m) and np.testing.assert_allclose(both_t[1, 1], t_m)
    np.testing.assert_allclose(both_t[1, 0], torque, rtol=1e-12)
    # one rest jet, two parameter rows: the batch comes from the parameters
    p2 = np.array([[M, I_, B, D, R], [2 * M, I_, B, D, R]])
    s2, t2 = model.flat_to_state(rest, p2)
    assert s2.shape == (2, 5) and t2.shape == (2, 2)
    np.testing.assert_allclose(t2[1], 2 * t2[0], rtol=1e-12)  # torque proportional to m (I does not enter)
    # moving: v = |F'| and heading along F'
    np.testing.assert_allclose(s_m[2:4], [0.0, 0.5], atol=1e-15)


def test_function_tables_list_every_generated_map():
    names = {"constraint_force", "dynamics", "flat_to_state", "formation_measure", "formation_reference",
             "formation_reference_flat", "inverse_dynamics", "kin_decouple", "kin_decouple_rate", "kin_dynamics",
             "kin_flat_to_state", "kin_state_to_flat", "state_to_flat", "torque_decouple", "wheel_speeds"}
    assert set(model.numpy_functions()) == names
    table = model.casadi_functions()
    assert set(table) == names
    table.clear()  # a copy: the cached table is untouched
    assert set(model.casadi_functions()) == names
    x = np.array([0.1, 0.2, 0.3, 0.5, 0.1])
    np.testing.assert_allclose(np.asarray(model.casadi_functions()["dynamics"](x, [0.1, 0.05], [M, I_, B, D, R]))
                               .ravel(), model.dynamics(x, [0.1, 0.05]), rtol=1e-12)
    np.testing.assert_allclose(model.numpy_functions()["wheel_speeds"](np.array([[1.0, 0.0]]), np.array([M, I_, B, D,
                                                                                                          R])),
                               [[1 / R, 1 / R]])


P2 = np.array([[2.0, 0.5, 0.2, 0.1, 0.05], [3.0, 0.6, 0.3, 0.0, 0.04]])  # two parameter rows, not Table 3

#: every wrapper: its arguments (name, last-axis size, a valid value) in the order the errors name them
WRAPPERS = [
    (model.dynamics, [("state", 5), ("torque", 2), ("params", 5)]),
    (model.inverse_dynamics, [("state", 5), ("rates", 2), ("params", 5)]),
    (model.constraint_force, [("state", 5), ("torque", 2), ("params", 5)]),
    (model.state_to_flat, [("state", 5), ("torque", 2), ("params", 5)]),
    (model.kin_dynamics, [("state", 4), ("inputs", 2)]),
    (model.kin_state_to_flat, [("state", 4), ("inputs", 2)]),
    (model.formation_measure, [("leader_pose", 3), ("follower_position", 2)]),
]


def _valid(name: str, n: int, batch: tuple[int, ...]) -> np.ndarray:
    if name == "params":
        return np.broadcast_to(P2[0], batch + (5,)).copy()
    out = np.full(batch + (n,), 0.3)
    if name == "state":
        out[..., 3] = 0.7  # moving
    return out


@pytest.mark.parametrize(("fn", "args"), WRAPPERS, ids=[f.__name__ for f, _ in WRAPPERS])
def test_every_argument_is_named_in_shape_and_batch_errors(fn, args):
    for k, (name, n) in enumerate(args):
        values = [_valid(a, m, ()) for a, m in args]
        values[k] = np.zeros(n + 1)
        with pytest.raises(ValueError) as err:
            fn(*values)
        got = str(err.value)
        expected = (f"params: expected shape (..., 5) [m, I, b, d, r], got ({n + 1},)" if name == "params"
                    else f"{name}: expected shape (..., {n}), got ({n + 1},)")
        assert got == expected
        values = [_valid(a, m, (2,)) for a, m in args]
        values[k] = _valid(name, n, (3,))
        with pytest.raises(ValueError) as err:
            fn(*values)
        shapes = ", ".join(f"{a} {v.shape}" for (a, _), v in zip(args, values, strict=True))
        assert str(err.value) == f"{' and '.join(a for a, _ in args)}: batch shapes do not broadcast ({shapes})"


def test_decouplers_name_their_arguments():
    x4, x5 = np.array([[0, 0, 0.3, 0.7]] * 2), np.array([[0, 0, 0.3, 0.7, 0.1]] * 2)
    d2, d3 = np.ones((2, 2)), np.ones((3, 2))
    for call, message in [
        (lambda: model.kin_decouple(x4, d3, 0.1), "state and delta: batch shapes do not broadcast (state (2, 4), delta "
                                                  "(3, 2))"),
        (lambda: model.kin_decouple(x4, d2, [0.1, 0.1, 0.1]),
         "state and epsilon: batch shapes do not broadcast (state (2,), epsilon (3,))"),
        (lambda: model.kin_decouple_rate(x4, d2, d3, 0.1),
         "state and delta and delta_dot: batch shapes do not broadcast (state (2, 4), delta (2, 2), delta_dot (3, 2))"),
        (lambda: model.kin_decouple_rate(x4, d3, d2, 0.1),
         "state and delta and delta_dot: batch shapes do not broadcast (state (2, 4), delta (3, 2), delta_dot (2, 2))"),
        (lambda: model.kin_decouple_rate(x4, d2, np.ones(3), 0.1), "delta_dot: expected shape (..., 2), got (3,)"),
        (lambda: model.kin_decouple(np.ones(5), d2[0], 0.1), "state: expected shape (..., 4), got (5,)"),
        (lambda: model.kin_decouple(x4[0], np.ones(3), 0.1), "delta: expected shape (..., 2), got (3,)"),
        (lambda: model.torque_decouple(x5, np.ones(3), d2, 0.1),
         "state and a and mu: batch shapes do not broadcast (state (2, 5), a (3, 1), mu (2, 2))"),
        (lambda: model.torque_decouple(x5, np.ones(2), d3, 0.1),
         "state and a and mu: batch shapes do not broadcast (state (2, 5), a (2, 1), mu (3, 2))"),
        (lambda: model.torque_decouple(np.ones(4), 1.0, d2[0], 0.1), "state: expected shape (..., 5), got (4,)"),
        (lambda: model.formation_reference_flat(np.zeros((2, 5, 2)), np.ones((3, 2))),
         "leader_flat and l_phi: batch shapes do not broadcast (leader_flat (2, 5, 2), l_phi (3, 2))"),
        (lambda: model.formation_reference_flat(np.zeros((5, 2)), np.ones(3)),
         "l_phi: expected shape (..., 2), got (3,)"),
        (lambda: model.formation_reference(np.zeros((4, 2)), np.zeros(4), np.ones(3)),
         "l_phi: expected shape (..., 2), got (3,)"),
        (lambda: model.wheel_speeds(np.ones(2), np.ones(2), P2[[0, 0, 0]]),
         "v and params: batch shapes do not broadcast (v (2, 2), params (3, 5))"),
        (lambda: model.flat_to_state(np.zeros((2, 4, 2)), P2[[0, 0, 0]]),
         "flat and params: batch shapes do not broadcast (flat (2, 4, 2), params (3, 5))"),
    ]:
        with pytest.raises(ValueError) as err:
            call()
        assert str(err.value) == message


def test_the_parameters_reach_every_map():
    # two parameter rows give two different answers, each the one of its row alone
    x, u = np.array([0.1, 0.2, 0.3, 0.7, 0.4]), np.array([0.05, -0.02])
    for fn, second in [(model.dynamics, u), (model.inverse_dynamics, u), (model.constraint_force, u),
                       (model.state_to_flat, u)]:
        both = fn(x, second, P2)
        for row in range(2):
            np.testing.assert_allclose(both[row], fn(x, second, P2[row]), rtol=1e-14)
        assert not np.allclose(both[0], both[1])
        assert not np.allclose(both[0], fn(x, second))  # and neither is Table 3
    np.testing.assert_allclose(model.wheel_speeds(1.0, 1.0, P2), [[(1 + 0.2) / 0.05, (1 - 0.2) / 0.05],
                                                                  [(1 + 0.3) / 0.04, (1 - 0.3) / 0.04]])


def test_state_to_flat_inverts_flat_to_state():
    flat = np.array([[[0.0, 0.0], [0.5, 0.0], [0.0, 0.05], [-0.005, 0.0]], [[1, 2], [0.3, -0.4], [0.1, 0.2], [0, 0]]])
    for p in (None, P2[0]):
        state, torque = model.flat_to_state(flat, p)
        np.testing.assert_allclose(model.state_to_flat(state, torque, p), flat[:, :3], atol=1e-12)
    # by hand on a straight line at rest torque 0: F'' = (d omega^2, 0) with omega = 0: zero acceleration
    np.testing.assert_allclose(model.state_to_flat([1, 2, 0, 0.5, 0], [0, 0]), [[1, 2], [0.5, 0], [0, 0]],
                               atol=1e-15)


def _rot(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


@pytest.mark.parametrize("angle", [0.7, -2.0])
@pytest.mark.parametrize("scale", [1.0, 2.0])
@pytest.mark.parametrize(("taylor", "expected"), [
    ([[0, 0], [2, 0], [0, 1], [0, 0]], [0, 0.5, 0, 2, 0]),
    ([[0, 0], [1, 0], [0, 1], [0, 1]], [0, 1, 2, 1, 0]),
    ([[0, 0], [1, 0], [1, 1], [0, 1]], [0, 1, 0, 1, 2]),
])
def test_rest_limit_is_covariant_under_rotation_and_scaling(taylor, expected, angle, scale):
    # rotating the path turns the heading by the angle; scaling it scales v_dot, v_ddot only
    got = model.rest_limit(scale * np.asarray(taylor, float) @ _rot(angle).T, 3)
    heading = math.atan2(math.sin(expected[0] + angle), math.cos(expected[0] + angle))
    np.testing.assert_allclose(got, [heading, expected[1], expected[2], scale * expected[3], scale * expected[4]],
                               atol=1e-12)


def test_rest_limit_thresholds_and_a_third_order_rest():
    # F'' = 1e-8 is below REST_TOL relative to F'''/2 = 1e3 (1e-6): F''' is the first non-zero one, v_dot = 0
    np.testing.assert_allclose(model.rest_limit([[0, 0], [1e-8, 0], [1e3, 0]], 3, complete=True),
                               [0, 0, 0, 0, 2e3], atol=1e-12)
    # with every entry below 1 the threshold is REST_TOL itself: F'' = 1.5e-9 counts, v_dot = 1.5e-9
    got = model.rest_limit([[0, 0], [1.5e-9, 0], [0.5, 0]], 1, complete=True)
    assert got[3] == pytest.approx(1.5e-9, rel=1e-9)
    # F'(s) = s^3 (1, 0): first non-zero F'''' (k = 3, odd): leaving along +x, arriving along -x
    leaving = model.rest_limit([[0, 0], [0, 0], [0, 0], [1, 0]], 3, complete=True)
    np.testing.assert_allclose(leaving, [0, 0, 0, 0, 0], atol=1e-15)
    arriving = model.rest_limit([[-1e-12, 0], [0, 0], [0, 0], [1, 0]], 3, complete=True)  # F' points back
    np.testing.assert_allclose(arriving, [math.pi, 0, 0, 0, 0], atol=1e-15)


def test_formation_reference_batches_like_single_calls():
    rng = np.random.default_rng(5)
    for k in (3, 4):
        flat, heading = rng.uniform(-1, 1, (2, k, 2)), rng.uniform(-1, 1, (2, k))
        lp = np.array([[0.5, 0.2], [1.0, -0.3]])
        both = model.formation_reference(flat, heading, lp)
        assert both.shape == (2, k, 2)
        for i in range(2):
            np.testing.assert_allclose(both[i], model.formation_reference(flat[i], heading[i], lp[i]), rtol=1e-14)


def test_decouplers_check_epsilon_against_the_speed_and_batch_every_argument():
    with pytest.raises(ValueError, match="^epsilon: 0 leaves 1/v unregularised"):
        model.torque_decouple([0, 0, 0, 0.0, 0.5], 0.1, [0.1, 0.2], 0.0)  # v = 0, omega = 0.5
    model.torque_decouple([0, 0, 0, 0.5, 0.0], 0.1, [0.1, 0.2], 0.0)  # v != 0: exact inverse allowed
    x3 = np.array([[0, 0, 0.3, 0.7, 0.1]] * 3)
    with pytest.raises(ValueError) as err:
        model.torque_decouple(x3, np.ones(2), np.ones((2, 2)), 0.1)
    assert str(err.value) == "state and a and mu: batch shapes do not broadcast (state (3, 5), a (2, 1), mu (2, 2))"
    with pytest.raises(ValueError) as err:
        model.kin_decouple_rate(x3[:, :4], np.ones((2, 2)), np.ones((2, 2)), 0.1)
    assert str(err.value) == ("state and delta and delta_dot: batch shapes do not broadcast (state (3, 4), "
                              "delta (2, 2), delta_dot (2, 2))")
    for args, message in [((np.ones(5), np.ones(2), np.ones(2)), "state: expected shape (..., 4), got (5,)"),
                          ((x3[0, :4], np.ones(3), np.ones(2)), "delta: expected shape (..., 2), got (3,)")]:
        with pytest.raises(ValueError) as err:
            model.kin_decouple_rate(*args, 0.1)
        assert str(err.value) == message
