"""Heading-aware rest-to-rest plans against their construction (issue 18, mutation shard of heading_aware.py).

Facts by hand: the cubic Hermite path with aligned headings is the straight line; the arc
length of ``(s, s^2)`` is ``sqrt 5 / 2 + asinh 2 / 4``; ``F = p(sigma(t/T))`` starts with
``F' = F'' = 0`` and ``F''' = p'(0) sigma'''(0) / T^3 = 60 g k L (cos theta0, sin theta0) / T^3``;
mirror-image paths have equal length (forward wins the tie); a goal straight behind is
reached in reverse along the line.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatsim import RobotParams
from flatsim import planning as pl
from flatsim.planning import heading_aware as ha
from flatsim.planning.limits import check_limits


def test_hermite_path_with_aligned_headings_is_the_line():
    np.testing.assert_allclose(ha._hermite_path(np.array([0.0, 0.0]), np.array([2.0, 0.0]), 0.0, 0.0, 2.0),
                               [[0, 0], [2, 0], [0, 0], [0, 0]], atol=1e-15)
    # end tangents m (cos th, sin th): p'(0) = m0, p'(1) = c1 + 2 c2 + 3 c3 = m1
    path = ha._hermite_path(np.array([1.0, 2.0]), np.array([3.0, 1.0]), 0.5, -1.0, 1.5)
    np.testing.assert_allclose(path[0], [1, 2]) and np.testing.assert_allclose(path.sum(axis=0), [3, 1])
    np.testing.assert_allclose(path[1], 1.5 * np.array([math.cos(0.5), math.sin(0.5)]), rtol=1e-15)
    np.testing.assert_allclose(path[1] + 2 * path[2] + 3 * path[3], 1.5 * np.array([math.cos(-1.0), math.sin(-1.0)]),
                               rtol=1e-14)


@pytest.mark.parametrize(("path", "expected"), [
    ([[0, 0], [1, 0], [0, 0], [0, 0]], 1.0),             # p' = (1, 0)
    ([[0, 0], [1, 0], [-1, 0], [0, 0]], 0.0),            # p' = (1 - 2 s, 0): zero at s = 1/2
    ([[0, 0], [1, 0.5], [-1, 0], [0, 0]], 0.5),          # p' = (1 - 2 s, 0.5)
    ([[0, 0], [2, 0], [0, 0], [-0.5, 0]], 0.5),          # p' = 2 - 1.5 s^2: smallest at the end s = 1
    ([[0, 0], [-1, 0.3], [0, 0], [1, 0]], None),         # p' = (-1 + 3 s^2, 0.3): inside, by dense sampling
])
def test_min_tangent_is_the_smallest_speed_of_the_path(path, expected):
    path = np.array(path, dtype=float)
    if expected is None:
        s = np.linspace(0, 1, 200001)
        d = np.polynomial.polynomial.polyval(s, np.polynomial.polynomial.polyder(path, axis=0)).T
        expected = np.linalg.norm(d, axis=1).min()
    assert ha._min_tangent(path) == pytest.approx(expected, abs=1e-9)


def test_arc_length_by_hand():
    assert ha._arc_length(np.array([[0.0, 0.0], [3.0, 4.0], [0, 0], [0, 0]])) == pytest.approx(5.0, rel=1e-14)
    assert ha._arc_length(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0, 0]])) == pytest.approx(
        math.sqrt(5) / 2 + math.asinh(2) / 4, rel=1e-12)


def test_compose_substitutes_the_time_law():
    path = np.array([[1.0, 0.0], [2.0, 1.0], [3.0, -1.0]])  # a + b s + c s^2
    law = np.array([0.0, 0.0, 1.0])  # s = tau^2
    np.testing.assert_array_equal(ha._compose(path, law), [[1, 0], [0, 0], [2, 1], [0, 0], [3, -1]])
    law = np.array([1.0, 1.0])  # s = 1 + tau: a + b + c + (b + 2c) tau + c tau^2
    np.testing.assert_array_equal(ha._compose(path, law), [[6, 0], [8, -1], [3, -1]])


@pytest.mark.parametrize(("start", "goal", "k"), [
    ((0.0, 0.0, 0.3), (1.5, 0.5, 0.0), 1.0),
    ((1.0, -1.0, 2.0), (0.0, 1.0, 1.0), 1.0),
    ((0.0, 0.0, 0.3), (1.5, 0.5, 0.0), 2.0),
])
def test_rest_to_rest_meets_the_poses_at_rest_with_the_jerk_along_the_heading(start, goal, k):
    T = 4.0
    traj = pl.rest_to_rest(start, goal, T, tangent_scale=k)
    L = math.hypot(goal[0] - start[0], goal[1] - start[1])
    a, b = traj.eval([0.0], 3)[0], traj.eval([T], 3)[0]
    np.testing.assert_allclose(a[:3], [start[:2], [0, 0], [0, 0]], atol=1e-12)
    np.testing.assert_allclose(b[:3], [goal[:2], [0, 0], [0, 0]], atol=1e-12)
    g = float(traj.gear[0])
    np.testing.assert_allclose(a[3], 60 * g * k * L * np.array([math.cos(start[2]), math.sin(start[2])]) / T**3,
                               rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(b[3], 60 * g * k * L * np.array([math.cos(goal[2]), math.sin(goal[2])]) / T**3,
                               rtol=1e-10, atol=1e-14)  # sigma'''(1) = 60 too
    s0, _ = traj.states([0.0, T])
    assert s0[0, 2] == pytest.approx(start[2], abs=1e-12) and s0[1, 2] == pytest.approx(goal[2], abs=1e-12)
    assert traj.degree == 15 and traj.duration == T


def test_a_goal_straight_behind_is_reached_in_reverse_along_the_line():
    traj = pl.rest_to_rest((0.0, 0.0, 0.0), (-1.0, 0.0, 0.0), 3.0)
    assert traj.gear.tolist() == [-1.0]
    rows = traj.eval(np.linspace(0, 3, 13), 1)
    np.testing.assert_allclose(rows[:, 0, 1], 0.0, atol=1e-14)  # y stays 0
    assert np.all(rows[1:-1, 1, 0] < 0)  # moving towards -x all the way
    with pytest.raises(ValueError) as err:
        pl.rest_to_rest((0.0, 0.0, 0.0), (-1.0, 0.0, 0.0), 3.0, direction="forward")
    assert str(err.value) == ("goal: the forward path to it with these headings has a (near-)cusp (the robot would "
                              "all but stop and flip its heading); use direction='auto' or the other direction, or "
                              "chain two segments")
    assert pl.rest_to_rest((0.0, 0.0, 0.0), (-1.0, 0.0, 0.0), 3.0, direction="reverse").gear.tolist() == [-1.0]
    assert pl.rest_to_rest((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 3.0, direction="auto").gear.tolist() == [1.0]


def test_mirror_image_paths_tie_and_forward_wins():
    # headings +y at both ends, goal to the right: forward and reverse paths are mirror images (equal length)
    traj = pl.rest_to_rest((0.0, 0.0, math.pi / 2), (1.0, 0.0, math.pi / 2), 2.0)
    assert traj.gear.tolist() == [1.0]
    fwd = ha._hermite_path(np.zeros(2), np.array([1.0, 0.0]), math.pi / 2, math.pi / 2, 1.0)
    rev = ha._hermite_path(np.zeros(2), np.array([1.0, 0.0]), math.pi / 2, math.pi / 2, -1.0)
    assert ha._arc_length(fwd) == pytest.approx(ha._arc_length(rev), rel=1e-14)


def test_the_shorter_direction_wins():
    # heading -x at the start and +x at the goal 1 m ahead: reversing first is shorter than turning around
    traj = pl.rest_to_rest((0.0, 0.0, math.pi), (1.0, 0.3, math.pi), 2.0)
    assert traj.gear.tolist() == [-1.0]
    assert pl.rest_to_rest((0.0, 0.0, 0.0), (1.0, 0.3, 0.0), 2.0).gear.tolist() == [1.0]


def test_duration_none_is_the_minimum_duration_meeting_the_limits():
    traj = pl.rest_to_rest((0.0, 0.0, 0.0), (1.0, 0.5, 0.5), None, limits={"v": 0.2})
    assert check_limits(traj).peaks["v"].value == pytest.approx(0.2, rel=1e-8)
    fixed = pl.rest_to_rest((0.0, 0.0, 0.0), (1.0, 0.5, 0.5), 1.0)
    v1 = check_limits(fixed).peaks["v"].value
    assert traj.duration == pytest.approx(v1 / 0.2, rel=1e-8)  # speeds scale as 1 / T


def test_standing_still_keeps_the_wrapped_heading():
    traj = pl.rest_to_rest((1.0, 2.0, 3 * math.pi), (1.0, 2.0, math.pi), 5.0)
    np.testing.assert_array_equal(traj.eval([0.0, 2.5, 5.0], 3), np.tile([[1, 2], [0, 0], [0, 0], [0, 0]], (3, 1, 1)))
    state, _ = traj.states([2.5])
    assert state[0, 2] == pytest.approx(math.pi) and traj.duration == 5.0
    # a chord far below the poses' scale counts as no move (1e-12 relative)
    still = pl.rest_to_rest((1e6, 0.0, 0.0), (1e6 + 1e-7, 0.0, 0.0), 5.0)
    assert np.all(still.coeffs[..., 1:] == 0)
    moving = pl.rest_to_rest((0.0, 0.0, 0.0), (1e-6, 0.0, 0.0), 5.0)
    assert not np.all(moving.coeffs[..., 1:] == 0)


@pytest.mark.parametrize(("args", "kwargs", "message"), [
    (((0, 0, 0), (1, 0, 0), None), {}, "duration: None needs limits to compute the minimum duration"),
    (((0, 0, 0), (1, 0, 0), 1.0), {"direction": "sideways"},
     "direction must be 'auto', 'forward' or 'reverse', got 'sideways'"),
    (((0, 0, 0), (1, 0, 0), 1.0), {"tangent_scale": 0.0}, "tangent_scale must be a finite positive number, got 0.0"),
    (((0, 0, 0), (1, 0, 0), 1.0), {"tangent_scale": True}, "tangent_scale must be a finite positive number, got True"),
    (((0, 0, 0), (1, 0, 0), 1.0), {"tangent_scale": math.inf},
     "tangent_scale must be a finite positive number, got inf"),
    (((0, 0, 0), (1, 0, 0), 1.0), {"tangent_scale": "1"}, "tangent_scale must be a finite positive number, got '1'"),
    (((0, 0, 0), (0, 0, 1), 1.0), {}, "goal: pure rotation (same position as start, different heading) cannot be "
     "planned in flat outputs: the axle midpoint F stays put, so F does not determine the heading; plan a manoeuvre "
     "through other poses instead"),
    (((0, 0, 0), (0, 0, 0), None), {"limits": {"v": 1.0}},
     "duration: a trajectory that stands still has no minimum duration"),
    (((0, 0, 0), (1, 0, math.pi), 1.0), {}, "goal: start and goal headings (nearly) reverse along the line joining "
     "them (a U-turn on a line); every single-gear path has a (near-)cusp, where the heading would swing by ~pi at "
     "almost zero speed: chain two rest_to_rest segments through an off-line pose"),
])
def test_rest_to_rest_errors(args, kwargs, message):
    with pytest.raises(ValueError) as err:
        pl.rest_to_rest(*args, **kwargs)
    assert str(err.value) == message


def test_pure_rotation_threshold_and_cusp_tolerance():
    pl.rest_to_rest((0, 0, 0), (0, 0, 2 * math.pi), 1.0)  # a full turn is the same heading: stands still
    # a U-turn whose headings are 0.2 rad off the line is a wide loop, not a near-cusp: planned
    assert pl.rest_to_rest((0, 0, 0.2), (1, 0, math.pi - 0.2), 1.0).duration == 1.0


def test_chain_joins_segments_and_keeps_their_gears():
    a = pl.rest_to_rest((0, 0, 0), (1, 0.5, 0.5), 2.0)
    b = pl.rest_to_rest((1, 0.5, 0.5), (0.5, 0.5, 0.0), 3.0)
    c = pl.chain([a, b])
    np.testing.assert_array_equal(c.breaks, [0.0, 2.0, 5.0])
    assert c.gear.tolist() == [1.0, -1.0]
    np.testing.assert_allclose(c.eval([1.0, 3.5], 3), np.concatenate([a.eval([1.0], 3), b.eval([1.5], 3)]), atol=1e-12)
    np.testing.assert_allclose(c.eval([2.0], 0)[0, 0], [1, 0.5], atol=1e-12)
    # a lower-degree segment is padded to the common degree
    q = pl.quintic((0.5, 0.5), (1.0, 1.0), 1.0)
    d = pl.chain([a, b, q])
    assert d.degree == 15 and d.duration == 6.0
    np.testing.assert_allclose(d.eval([5.5], 2), q.eval([0.5], 2), atol=1e-12)


def test_chain_errors():
    a = pl.rest_to_rest((0, 0, 0), (1, 0, 0), 1.0)
    for bad in ([], [a, "b"]):
        with pytest.raises(ValueError) as err:
            pl.chain(bad)
        assert str(err.value) == "segments: expected a non-empty sequence of FlatTrajectory"
    still = pl.rest_to_rest((1, 0, 0), (1, 0, 0), 1.0)
    with pytest.raises(ValueError) as err:
        pl.chain([a, still])
    assert str(err.value) == "segments[1]: a segment that stands still cannot be chained"
    far = pl.rest_to_rest((2, 0, 0), (3, 0, 0), 1.0)
    with pytest.raises(ValueError, match=r"^segments\[1\]: starts at \[2\.? 0\.?\], not where segment 0 ends"):
        pl.chain([a, far])
    near = pl.rest_to_rest((1 + 1e-10, 0, 0), (2, 0, 0), 1.0)  # within 1e-9: joined
    assert pl.chain([a, near]).duration == 2.0


def test_min_tangent_at_the_start_and_arc_length_of_an_accelerating_path():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.0], [0.0, 0.0]])  # p' = (1 + s, 0): slowest at s = 0
    assert ha._min_tangent(path) == pytest.approx(1.0, abs=1e-12)
    assert ha._arc_length(path) == pytest.approx(1.5, rel=1e-14)  # integral of 1 + s over [0, 1]


@pytest.mark.parametrize(("args", "message"), [
    (((0, 0), (1, 0, 0)), "start: expected a finite pose (x, y, theta), got (0, 0)"),
    (((0, 0, 0), (1, 0)), "goal: expected a finite pose (x, y, theta), got (1, 0)"),
])
def test_bad_poses_name_start_or_goal(args, message):
    with pytest.raises(ValueError) as err:
        pl.rest_to_rest(*args, 1.0)
    assert str(err.value) == message


def test_no_move_thresholds_use_positions_only_and_a_floor_of_one_metre():
    assert np.all(pl.rest_to_rest((0, 0, 0), (5e-13, 0, 0), 1.0).coeffs[..., 1:] == 0)  # below 1e-12 x 1 m
    big_heading = pl.rest_to_rest((0, 0, 5e6), (1e-7, 0, 5e6), 1.0)  # a large heading does not scale the test
    assert not np.all(big_heading.coeffs[..., 1:] == 0)
    with pytest.raises(ValueError, match="^goal: pure rotation"):
        pl.rest_to_rest((0, 0, 1.0), (0, 0, -1.0), 1.0)  # headings differ by 2 rad
    assert pl.rest_to_rest((1, 1, 0.5), (1, 1, 0.5), 2.0).degree == 5
    assert pl.rest_to_rest((0, 0, 0), (1, 0, 0), 1.0, direction="forward").gear.tolist() == [1.0]


def test_minimum_duration_uses_the_robot_parameters():
    light = pl.rest_to_rest((0, 0, 0), (1, 0.5, 0.5), None, limits={"torque": 0.01})
    heavy = pl.rest_to_rest((0, 0, 0), (1, 0.5, 0.5), None, RobotParams(m=22.0, I=0.8272), limits={"torque": 0.01})
    # torques scale with m and I (both doubled, d^2 m I-ratio kept): the duration with sqrt(2)
    assert heavy.duration == pytest.approx(math.sqrt(2) * light.duration, rel=1e-8)


def test_chain_tolerance_is_relative_and_keeps_exact_rests():
    a = pl.rest_to_rest((0, 0, 0), (1, 0, 0), 1.0)
    line = pl.hermite([[1.0, 0.0]], [[2.0, 0.0]], 1.0)  # moves with constant velocity: not standing still
    assert pl.chain([a, line]).duration == 2.0
    far = pl.rest_to_rest((1000, 0, 0), (1001, 0, 0), 1.0)
    near_far = pl.rest_to_rest((1001 + 1e-8, 0, 0), (1002, 0, 0), 1.0)  # 1e-8 at 1 km: within 1e-9 relative
    assert pl.chain([far, near_far]).duration == 2.0
    gap = pl.rest_to_rest((1 + 1.5e-9, 0, 0), (2, 0, 0), 1.0)  # 1.5e-9 at 1 m: beyond the 1e-9 floor
    with pytest.raises(ValueError, match=r"^segments\[1\]: starts at"):
        pl.chain([a, gap])
    b = pl.rest_to_rest((1, 0, 0), (2, 1, 0.5), 1.0)
    c = pl.chain([a, b])
    np.testing.assert_array_equal(c.right_coeffs[0][:, 1:3], 0.0)  # the rest at the joint is exact
