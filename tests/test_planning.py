"""Planning: heading-aware rest-to-rest plans, exact rest limits, limits and time scaling.

Every check is an independent fact (boundary conditions, finite differences, brute-force
dense grids, scaling laws), not a value recorded from the code's own output.
"""

from __future__ import annotations

import ast
import pathlib

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import flatsim.optimal
from flatsim import RobotParams, angles, model
from flatsim import planning as pl

from conftest import random_flat


def wrap(a):
    """Independent reference wrap to (-pi, pi]: the argument of the unit complex number."""
    return np.angle(np.exp(1j * np.asarray(a, dtype=float)))


coord = st.floats(-5, 5, allow_nan=False)
angle = st.floats(-np.pi, np.pi, allow_nan=False)
pose = st.tuples(coord, coord, angle)


def endpoint_facts(traj, start, goal, params=None):
    """Heading, speed, acceleration, omega and torque at both ends, independently of the rest limit."""
    T = traj.duration
    state, torque = traj.states(np.array([0.0, T]), params)
    rates = model.dynamics(state, torque, params)
    jet = traj.eval(np.array([0.0, T]), order=2)
    size = max(1.0, np.max(np.abs(start[:2])), np.max(np.abs(goal[:2])))
    for i, want in enumerate((start, goal)):
        np.testing.assert_allclose(jet[i, 0], want[:2], atol=1e-9 * size)
        assert abs(wrap(state[i, 2] - want[2])) < 1e-9
        assert abs(state[i, 3]) < 1e-9 and abs(rates[i, 3]) < 1e-9  # v and v_dot
        np.testing.assert_allclose(jet[i, 1:], 0, atol=1e-9 * size)  # F' and F''
        assert np.all(np.isfinite(torque[i]))
    # the heading is the direction the robot actually moves in (times the gear): chords
    # just after the start and just before the end, by finite differences of F
    h = 1e-3 * T
    near = traj.eval(np.array([0.0, h, T - h, T]), order=0)[:, 0]
    gear = traj.gear_at(np.array([0.0, T]))
    d0, d1 = gear[0] * (near[1] - near[0]), gear[1] * (near[3] - near[2])
    assert abs(wrap(np.arctan2(d0[1], d0[0]) - start[2])) < 1e-4
    assert abs(wrap(np.arctan2(d1[1], d1[0]) - goal[2])) < 1e-4


@settings(max_examples=60, deadline=None)
@given(start=pose, goal=pose, duration=st.floats(0.5, 40))
def test_rest_to_rest_meets_headings_speeds_and_accelerations(start, goal, duration):
    start, goal = np.array(start), np.array(goal)
    assume(np.linalg.norm(goal[:2] - start[:2]) > 1e-3)
    try:
        traj = pl.rest_to_rest(start, goal, duration)
    except ValueError as err:  # only the documented refusal: a U-turn along the start-goal line
        assert "U-turn" in str(err)
        chord = np.arctan2(*(goal[1::-1] - start[1::-1]))
        assert abs(np.sin(start[2] - chord)) < 0.2 and abs(np.sin(goal[2] - chord)) < 0.2
        return
    assert traj.duration == pytest.approx(duration)
    endpoint_facts(traj, start, goal)
    # the whole plan is regular: finite, one gear, speed sign = gear, heading continuous
    t = np.linspace(0, traj.duration, 801)
    state, torque = traj.states(t)
    assert np.all(np.isfinite(state)) and np.all(np.isfinite(torque))
    assert np.all(traj.gear[0] * state[:, 3] >= -1e-12)
    jumps = np.abs(wrap(np.diff(state[:, 2])))
    assert np.max(jumps) < 0.5


def test_dissertation_plan_misses_the_table4_heading_and_rest_to_rest_meets_it():
    quint = pl.thesis_plan()
    state, _ = quint.states(np.array([0.0, 15.0]))
    # independent quintics with rest at both ends are a straight line: heading = its direction
    np.testing.assert_allclose(state[:, 2], np.arctan2(0.5, 1.5), atol=1e-12)
    traj = pl.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 15.0)
    endpoint_facts(traj, np.array([0, 0, 0.0]), np.array([1.5, 0.5, 0.0]))
    state, torque = traj.states(np.array([0.0, 15.0]))
    np.testing.assert_allclose(state[:, 4], 0, atol=1e-12)  # omega = 0 at rest (Table 4)
    np.testing.assert_allclose(torque, 0, atol=1e-12)  # starts and ends with zero torque


def test_thesis_plan_is_eq48():
    coeffs = pl.polynomial_coefficients(pl.thesis_plan())
    np.testing.assert_allclose(coeffs[0, :3], [0.00001185, -0.0004444, 0.004444], rtol=2e-3)
    np.testing.assert_allclose(coeffs[1, :3], [0.000003951, -0.0001481, 0.001481], rtol=2e-3)
    np.testing.assert_allclose(coeffs[:, 3:], 0, atol=1e-15)


def test_reversing_goal_behind_the_start_reverses_with_the_right_headings():
    start, goal = np.array([1.0, 2.0, 0.3]), np.array([1.0 - 2 * np.cos(0.3), 2.0 - 2 * np.sin(0.3) + 0.4, 0.1])
    traj = pl.rest_to_rest(start, goal, 8.0)
    assert traj.gear[0] == -1
    endpoint_facts(traj, start, goal)
    state, _ = traj.states(np.linspace(0, 8, 401))
    assert np.all(state[:, 3] <= 1e-12) and np.min(state[:, 3]) < -0.1
    # the kinematics hold on the reverse branch: F' = v (cos theta, sin theta)
    jet = traj.eval(np.linspace(0, 8, 401), 1)
    np.testing.assert_allclose(jet[:, 1], state[:, 3:4] * np.column_stack([np.cos(state[:, 2]), np.sin(state[:, 2])]),
                               atol=1e-12)


def test_reverse_branch_torques_satisfy_the_dynamics():
    # drive the reverse plan's torques through the generated dynamics: rates match d/dt of the state
    traj = pl.rest_to_rest((0, 0, 0), (-1.0, 0.3, -0.4), 6.0)
    p = RobotParams(m=5.0, I=0.2, b=0.15, d=0.05, r=0.04)
    t = np.linspace(0.5, 5.5, 101)
    h = 1e-5
    state, torque = traj.states(t, p)
    sp, _ = traj.states(t + h, p)
    sm, _ = traj.states(t - h, p)
    fd = (sp - sm) / (2 * h)
    fd[:, 2] = wrap(sp[:, 2] - sm[:, 2]) / (2 * h)
    np.testing.assert_allclose(model.dynamics(state, torque, p), fd, atol=1e-6)


def test_parallel_parking_goal_meets_its_heading_and_a_chained_manoeuvre_changes_gear_at_rest():
    start, goal = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.6, 0.0])
    traj = pl.rest_to_rest(start, goal, 10.0)
    endpoint_facts(traj, start, goal)
    # forward past the slot, then reverse into it
    via = np.array([1.2, 0.3, 0.0])
    fwd = pl.rest_to_rest(start, via, 5.0, direction="forward")
    rev = pl.rest_to_rest(via, (0.2, 0.6, 0.0), 5.0, direction="reverse")
    both = pl.chain([fwd, rev])
    assert both.duration == 10.0 and list(both.gear) == [1, -1]
    state, _ = both.states(np.array([0.0, 5.0 - 1e-9, 5.0, 5.0 + 1e-9, 10.0]))
    np.testing.assert_allclose(wrap(state[:, 2]), 0, atol=1e-6)
    np.testing.assert_allclose(state[:, 3], 0, atol=1e-6)
    t = np.linspace(0, 10, 2001)
    s, q = both.states(t)
    assert np.all(np.isfinite(s)) and np.all(np.isfinite(q))
    assert np.all(s[t < 5, 3] >= -1e-12) and np.all(s[t > 5, 3] <= 1e-12)


def test_pure_rotation_is_refused_and_standing_still_keeps_the_heading():
    with pytest.raises(ValueError, match="pure rotation"):
        pl.rest_to_rest((1, 1, 0), (1, 1, 1.0), 5.0)
    still = pl.rest_to_rest((1, 1, 0.7), (1, 1, 0.7), 5.0)
    state, torque = still.states(np.array([0.0, 2.5, 5.0]))
    np.testing.assert_allclose(state, [[1, 1, 0.7, 0, 0]] * 3, atol=1e-15)
    np.testing.assert_allclose(torque, 0, atol=1e-15)


def test_u_turn_on_a_line_and_cusped_forced_direction_are_refused():
    with pytest.raises(ValueError, match="U-turn"):
        pl.rest_to_rest((0, 0, 0), (1, 0, np.pi), 5.0)
    with pytest.raises(ValueError, match="cusp"):
        pl.rest_to_rest((0, 0, 0), (-1, 0, 0), 5.0, direction="forward")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(start=(0, 0), goal=(1, 0, 0), duration=1.0), "start"),
        (dict(start=(0, 0, 0), goal=(1, np.nan, 0), duration=1.0), "goal"),
        (dict(start=(0, 0, 0), goal=(1, 0, 0), duration=0.0), "duration"),
        (dict(start=(0, 0, 0), goal=(1, 0, 0), duration=-2.0), "duration"),
        (dict(start=(0, 0, 0), goal=(1, 0, 0), duration=None), "duration"),
        (dict(start=(0, 0, 0), goal=(1, 0, 0), duration=1.0, direction="sideways"), "direction"),
    ],
)
def test_bad_input_names_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        pl.rest_to_rest(**kwargs)


def test_rest_limits_are_the_limits_of_the_neighbouring_states():
    p = RobotParams()
    for traj in (pl.rest_to_rest((0, 0, 0.2), (1.0, -0.5, -1.0), 4.0), pl.thesis_plan(),
                 pl.rest_to_rest((0, 0, 0.2), (-1.0, -0.5, 0.5), 4.0)):
        T = traj.duration
        exact, tau = traj.states(np.array([0.0, T]), p)
        near, tau_near = traj.states(np.array([1e-4 * T, T * (1 - 1e-4)]), p)
        np.testing.assert_allclose(wrap(near[:, 2] - exact[:, 2]), 0, atol=1e-3)
        np.testing.assert_allclose(near[:, 3:], exact[:, 3:], atol=1e-3)
        peak = np.max(np.abs(traj.states(np.linspace(0, T, 51), p)[1]))
        np.testing.assert_allclose(tau_near, tau, atol=1e-3 * max(1, peak))


def test_rest_limit_with_first_order_rest_has_the_acceleration_along_the_heading():
    # F'(0) = 0 but F''(0) != 0: heading along F''(0), v_dot = |F''(0)|
    traj = pl.hermite([[0, 0], [0, 0], [0.3, 0.4]], [[2, 1], [0.5, 0], [0, 0]], 3.0)
    state, torque = traj.states(np.array([0.0]))
    rates = model.dynamics(state, torque)
    assert state[0, 2] == pytest.approx(np.arctan2(0.4, 0.3), abs=1e-12)
    assert rates[0, 3] == pytest.approx(0.5, abs=1e-12)


def test_hermite_meets_all_boundary_rows_and_k2_is_eq47(rng):
    for rows in (2, 3, 4, 5):
        a, b = rng.uniform(-2, 2, (rows, 2)), rng.uniform(-2, 2, (rows, 2))
        traj = pl.hermite(a, b, 2.5)
        jet = traj.eval(np.array([0.0, 2.5]), order=rows - 1)
        np.testing.assert_allclose(jet[0], a, atol=1e-11)
        np.testing.assert_allclose(jet[1], b, atol=1e-11)
        assert traj.degree == 2 * rows - 1
    a, b = rng.uniform(-2, 2, (3, 2)), rng.uniform(-2, 2, (3, 2))
    t = np.linspace(0, 7, 50)
    np.testing.assert_allclose(pl.hermite(a, b, 7.0).eval(t), pl.quintic(a, b, 7.0).eval(t), atol=1e-10)


def test_time_scaling_is_exact_in_flat_space():
    traj = pl.rest_to_rest((0, 0, 0), (1.0, 0.8, 1.2), 5.0)
    p = RobotParams()
    a = 1.7
    slow = traj.scaled(5.0 * a)
    t = np.linspace(0.1, 4.9, 41)
    x, tau = traj.states(t, p)
    xs, taus = slow.states(a * t, p)
    np.testing.assert_allclose(xs[:, :3], x[:, :3], atol=1e-12)
    np.testing.assert_allclose(xs[:, 3:], x[:, 3:] / a, atol=1e-12)
    np.testing.assert_allclose(taus, tau / a**2, atol=1e-12)


def brute_force_peaks(traj, p, n=40001):
    """Maxima on a uniform dense grid, straight from states (no refinement)."""
    t = np.linspace(0, traj.duration, n)
    state, torque = traj.states(t, p)
    wheels = np.abs(model.wheel_speeds(state[:, 3], state[:, 4], p))
    return {"v": np.abs(state[:, 3]).max(), "omega": np.abs(state[:, 4]).max(),
            "wheel_speed": wheels.max(), "torque": np.abs(torque).max()}


def test_check_limits_finds_the_maxima_between_samples():
    p = RobotParams()
    traj = pl.rest_to_rest((0, 0, 0), (1.0, 1.0, 2.5), 4.0)
    rep = pl.check_limits(traj, p, samples_per_piece=40)  # coarse on purpose
    dense = brute_force_peaks(traj, p)
    for name, value in dense.items():
        peak = rep.peaks[name]
        assert peak.value >= value * (1 - 1e-9)  # at least the dense-grid maximum
        assert peak.value <= value * (1 + 1e-5)  # and a real value of the trajectory
        # the reported instant carries the reported value
        state, torque = traj.states(np.array([peak.time]), p)
        got = {"v": abs(state[0, 3]), "omega": abs(state[0, 4]),
               "wheel_speed": np.abs(model.wheel_speeds(state[0, 3], state[0, 4], p)).max(),
               "torque": np.abs(torque).max()}[name]
        assert got == pytest.approx(peak.value, rel=1e-12)
    assert rep.ok  # no limits given


@settings(max_examples=24, deadline=None)  # each example runs check_limits on refined grids (about 1 s)
@given(start=pose, goal=pose, which=st.sampled_from(["v", "omega", "wheel_speed", "torque", "all"]))
def test_min_duration_meets_the_binding_limit_with_equality(start, goal, which):
    start, goal = np.array(start), np.array(goal)
    assume(np.linalg.norm(goal[:2] - start[:2]) > 0.2)
    try:
        traj = pl.rest_to_rest(start, goal, 10.0)
    except ValueError:
        assume(False)
    p = RobotParams()
    base = brute_force_peaks(traj, p, n=4001)
    # limits a given fraction of the base maxima, so each case is binding somewhere
    fractions = {"v": 0.5, "omega": 0.7, "wheel_speed": 0.6, "torque": 0.4}
    names = list(fractions) if which == "all" else [which]
    limits = {n: fractions[n] * base[n] for n in names}
    T = pl.min_duration(traj, p, limits)
    assert T > traj.duration
    fast = traj.scaled(T)
    dense = brute_force_peaks(fast, p)
    ratios = {n: dense[n] / limits[n] for n in names}
    assert max(ratios.values()) <= 1 + 1e-7  # meets every limit
    assert max(ratios.values()) >= 1 - 2e-4  # with equality at the binding one (grid resolution)
    shorter = brute_force_peaks(traj.scaled(0.99 * T), p)
    assert max(shorter[n] / limits[n] for n in names) > 1.005  # 1 % shorter violates


def test_rest_to_rest_without_duration_uses_the_minimum_duration():
    limits = pl.Limits(v=0.3, torque=0.2)
    traj = pl.rest_to_rest((0, 0, 0), (2.0, 1.0, 0.5), None, limits=limits)
    rep = pl.check_limits(traj, None, limits)
    assert rep.ok and rep.worst[1] == pytest.approx(1.0, abs=1e-8)


def test_limits_validation_names_the_field():
    with pytest.raises(ValueError, match="limits.torque"):
        pl.Limits(torque=-1.0)
    with pytest.raises(ValueError, match="limits.speed"):
        pl.Limits.coerce({"speed": 1.0})
    traj = pl.rest_to_rest((0, 0, 0), (1, 0, 0), 2.0)
    with pytest.raises(ValueError, match="limits"):
        pl.min_duration(traj, None, {})


def test_flat_trajectory_validation_and_random_jets(rng):
    with pytest.raises(ValueError, match="gear"):
        pl.FlatTrajectory(np.array([0.0, 1.0]), np.zeros((1, 2, 3)), gear=np.array([2.0]))
    with pytest.raises(ValueError, match="right_coeffs"):
        pl.FlatTrajectory(np.array([0.0, 1.0]), np.zeros((1, 2, 3)), right_coeffs=np.ones((1, 2, 3)))
    # Hermite plans between random moving jets: states agree with the generated map directly
    for jet_a, jet_b in zip(random_flat(rng, 5, 4), random_flat(rng, 5, 4), strict=True):
        traj = pl.hermite(jet_a, jet_b, 2.0)
        x, tau = traj.states(np.array([0.0, 2.0]))
        want_x, want_tau = model.flat_to_state(np.stack([jet_a, jet_b]))
        np.testing.assert_allclose(x, want_x, atol=1e-9)
        np.testing.assert_allclose(tau, want_tau, atol=1e-9)


# ---------------------------------------------------------------------------------------
# the one angle convention, (-pi, pi]


def test_wrap_angle_convention_at_the_edges():
    w = angles.wrap_angle
    assert pl.wrap_angle is w  # planning re-exports the one wrap, it has none of its own
    assert w(np.pi) == np.pi and w(-np.pi) == np.pi and w(3 * np.pi) == np.pi and w(-3 * np.pi) == np.pi
    assert w(1e-3 - np.pi) == 1e-3 - np.pi  # inside the interval: unchanged, bit for bit
    above = np.nextafter(np.pi, 4.0)  # (pi - above) mod 2 pi rounds up to 2 pi here
    assert -np.pi < w(above) <= np.pi and abs(np.sin(w(above)) - np.sin(above)) < 1e-15
    assert w(2 * np.pi) == 0.0 and w(0.0) == 0.0
    assert isinstance(w(0.5), np.floating) and w(np.zeros((2, 3))).shape == (2, 3)
    assert np.isnan(w(np.nan))


@settings(max_examples=200, deadline=None)
@given(a=st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_angle_lies_in_the_half_open_interval_and_keeps_the_direction(a):
    got = angles.wrap_angle(a)
    assert -np.pi < got <= np.pi
    # same direction: cos and sin agree (to the rounding of a at this magnitude)
    assert abs(np.cos(got) - np.cos(a)) < 1e-12 * max(1.0, abs(a))
    assert abs(np.sin(got) - np.sin(a)) < 1e-12 * max(1.0, abs(a))


def test_wrap_angle_on_random_arrays(rng):
    a = rng.uniform(-50, 50, 10000)
    got = angles.wrap_angle(a)
    assert np.all(got > -np.pi) and np.all(got <= np.pi)
    np.testing.assert_allclose(got, wrap(a), atol=1e-12)
    inside = np.abs(a) < np.pi
    np.testing.assert_array_equal(got[inside], a[inside])


def test_reversing_along_plus_x_reports_heading_pi_not_minus_pi():
    # the robot faces -x while it backs up towards +x: its heading is pi in (-pi, pi]
    traj = pl.rest_to_rest((1.0, 1.0, np.pi), (3.0, 1.0, np.pi), 5.0)
    assert traj.gear[0] == -1
    state, _ = traj.states(np.linspace(0, 5, 51))
    np.testing.assert_allclose(state[:, 2], np.pi, atol=1e-12)
    assert np.all(state[:, 2] > -np.pi) and np.all(state[:, 2] <= np.pi)


# ---------------------------------------------------------------------------------------
# the planner registry and the package's public surface


def test_plan_between_uses_the_registry_and_the_plan_start():
    start, goal = (0.0, 0.0, 0.0), (1.5, 0.5, 0.0)
    assert set(pl.PLANNERS) == {"quintic", "rest_to_rest"}
    quint = pl.plan_between("quintic", start, goal, 15.0, plan_start=(0.2, -0.1))
    # eq 47 between rest positions: F(0) = plan_start, F(T) = goal, heading of the chord
    jet = quint.eval(np.array([0.0, 15.0]), 2)
    np.testing.assert_allclose(jet[:, 0], [[0.2, -0.1], [1.5, 0.5]], atol=1e-12)
    np.testing.assert_allclose(jet[:, 1:], 0, atol=1e-12)
    heading = quint.states(np.array([7.5]))[0][0, 2]
    assert heading == pytest.approx(np.arctan2(0.6, 1.3), abs=1e-12)
    r2r = pl.plan_between("rest_to_rest", np.array([0.0, 0.0, 0.4]), goal, 10.0)
    endpoint_facts(r2r, np.array([0.0, 0.0, 0.4]), np.array(goal))
    with pytest.raises(ValueError, match="^planner: unknown planner 'spline'"):
        pl.plan_between("spline", start, goal, 10.0)


def test_optimal_is_one_module_reached_two_ways():
    assert flatsim.optimal.plan is pl.optimal.plan and flatsim.optimal.solve is pl.optimal.solve
    assert set(flatsim.optimal.__all__) <= set(dir(pl.optimal))
    assert set(pl.__all__) <= set(dir(pl))
    # no public name shadows a submodule (``import flatsim.planning.X as m`` would bind the name)
    for path in pathlib.Path(pl.__file__).parent.glob("[a-z]*.py"):
        assert path.stem not in set(pl.__all__) - {"optimal"}, path.stem


def test_no_private_name_crosses_a_planning_module():
    """Modules of flatsim.planning import only public names from each other (the package's
    own helpers live in ``_common``), and nothing outside the package imports ``_common``."""
    root = pathlib.Path(pl.__file__).parent
    for path in root.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("flatsim"):
                private = [a.name for a in node.names if a.name.startswith("_")]
                assert not private, f"{path.name} imports {private} from {node.module}"
    for path in root.parent.rglob("*.py"):
        if root not in path.parents:
            assert "planning._common" not in path.read_text(), path
