"""The eq 47 quintic and its Hermite generalisation against closed forms (issue 18, mutation shard).

Rest to rest, eq 47 has the closed form ``F = F0 + (FT - F0)(10 tau^3 - 15 tau^4 + 6 tau^5)``,
``tau = t / T`` (the minimum-jerk polynomial); with ``k = 0`` and ``k = 1`` the two-point
Hermite interpolant is the straight line and the cubic ``3 tau^2 - 2 tau^3``. Every expected
number below comes from these formulas or from the boundary conditions themselves.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatsim import planning as pl
from flatsim.planning import polynomial as poly


def test_eq47_matrix_by_hand():
    T = 2.0
    expected = [[0, 0, 0, 0, 0, 1], [32, 16, 8, 4, 2, 1], [0, 0, 0, 0, 1, 0], [80, 32, 12, 4, 1, 0],
                [0, 0, 0, 2, 0, 0], [160, 48, 12, 2, 0, 0]]
    np.testing.assert_array_equal(poly.eq47_matrix(T), expected)


def _min_jerk(d: np.ndarray, T: float, t: np.ndarray) -> np.ndarray:
    """Rows F - F0, F', F'', F''' of the rest-to-rest quintic with displacement ``d``."""
    tau = t / T
    s = [10 * tau**3 - 15 * tau**4 + 6 * tau**5, (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T,
         (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2, (60 - 360 * tau + 360 * tau**2) / T**3]
    return np.stack([np.outer(r, d) for r in s], axis=1)


def test_thesis_plan_is_the_minimum_jerk_quintic_of_table4():
    traj = poly.thesis_plan()
    d = np.array([1.5, 0.5])
    np.testing.assert_allclose(poly.polynomial_coefficients(traj),
                               np.outer(d, [6 / 15**5, -15 / 15**4, 10 / 15**3, 0, 0, 0]), atol=1e-15)
    t = np.linspace(0, 15, 31)
    np.testing.assert_allclose(traj.eval(t, 3), _min_jerk(d, 15.0, t), atol=1e-13)
    np.testing.assert_allclose(traj.eval([7.5], 1)[0], [[0.75, 0.25], 15 / 8 / 15 * d], rtol=1e-13)


def test_quintic_with_moving_ends_meets_every_boundary_row():
    start = np.array([[1.0, -2.0], [0.3, 0.1], [-0.2, 0.05]])
    goal = np.array([[4.0, 1.0], [0.0, 0.5], [0.1, 0.0]])
    traj = poly.quintic(start, goal, 3.0)
    np.testing.assert_allclose(traj.eval([0.0], 2)[0], start, atol=1e-12)
    np.testing.assert_allclose(traj.eval([3.0], 2)[0], goal, atol=1e-12)
    np.testing.assert_allclose(traj.right_coeffs[0].T[:3], goal / [[1], [1], [2]], atol=1e-12)  # F^(j)/j! about T
    np.testing.assert_allclose(traj.eval([1.4, 1.6], 5), poly.hermite(start, goal, 3.0).eval([1.4, 1.6], 5),
                               atol=1e-11)  # k = 2 Hermite is eq 47, on both halves


def test_quintic_position_goal_means_rest_and_bad_rows_are_refused():
    traj = poly.quintic((0.0, 0.0), [[2.0, 0.0], [0.0, 0.0], [0.0, 0.0]], 4.0)
    np.testing.assert_allclose(traj.eval([1.0], 3), _min_jerk(np.array([2.0, 0.0]), 4.0, np.array([1.0])),
                               atol=1e-13)
    for name, start, goal in (("start", [[0, 0], [0, 0]], (1, 1)), ("goal", (0, 0), (1, np.inf))):
        with pytest.raises(ValueError) as err:
            poly.quintic(start, goal, 1.0)
        assert str(err.value) == f"{name}: expected finite rows F, F', F'' of shape (3, 2) or a position (2,)"
    with pytest.raises(ValueError, match="^duration must be a finite positive number, got 0$"):
        poly.quintic((0, 0), (1, 1), 0)


def test_polynomial_coefficients_refuses_a_plan_of_two_pieces():
    two = pl.chain([poly.thesis_plan(), poly.quintic((1.5, 0.5), (2.0, 0.5), 5.0)])
    with pytest.raises(ValueError) as err:
        poly.polynomial_coefficients(two)
    assert str(err.value) == "polynomial_coefficients: trajectory has more than one piece"


@pytest.mark.parametrize("T", [0.5, 2.0, 40.0])
def test_hermite_low_orders_are_the_line_and_the_cubic(T):
    a, b = np.array([[1.0, 2.0]]), np.array([[3.0, -2.0]])
    t = np.linspace(0, T, 9)
    tau = t / T
    np.testing.assert_allclose(poly.hermite(a, b, T).eval(t, 1)[:, 0], a + np.outer(tau, b - a), atol=1e-13)
    np.testing.assert_allclose(poly.hermite(a, b, T).eval(t, 1)[:, 1], np.tile((b - a) / T, (9, 1)), atol=1e-13)
    rest = np.zeros((1, 2))
    cubic = poly.hermite(np.vstack([a, rest]), np.vstack([b, rest]), T).eval(t, 2)
    np.testing.assert_allclose(cubic[:, 0], a + np.outer(3 * tau**2 - 2 * tau**3, b - a), atol=1e-13)
    np.testing.assert_allclose(cubic[:, 2], np.outer((6 - 12 * tau) / T**2, b - a), atol=1e-12)


def test_hermite_k3_meets_the_jerk_at_both_ends_and_keeps_the_gear():
    rng = np.random.default_rng(3)
    start, goal = rng.uniform(-1, 1, (4, 2)), rng.uniform(-1, 1, (4, 2))
    traj = poly.hermite(start, goal, 2.5, gear=-1)
    assert traj.degree == 7
    np.testing.assert_allclose(traj.eval([0.0], 3)[0], start, atol=1e-12)
    np.testing.assert_allclose(traj.eval([2.5], 3)[0], goal, atol=1e-12)
    np.testing.assert_allclose(traj.coeffs[0].T[:4], start / np.array([[1], [1], [2], [6]]), rtol=1e-15)
    np.testing.assert_allclose(traj.right_coeffs[0].T[:4], goal / np.array([[1], [1], [2], [6]]), rtol=1e-15)
    assert traj.gear_at([1.0]).tolist() == [-1.0]
    assert poly.hermite(start, goal, 2.5).gear_at([1.0]).tolist() == [1.0]
    # both expansions are one polynomial: they agree at the middle to all orders
    left = np.polynomial.polynomial.polyval(1.25, traj.coeffs[0].T)
    right = np.polynomial.polynomial.polyval(-1.25, traj.right_coeffs[0].T)
    np.testing.assert_allclose(left, right, atol=1e-12)


def test_hermite_one_sided_about_the_far_end_by_hand():
    # line from 0 to 2 over T = 2, about t = T in s = t - T: F = 2 + s
    c = poly.hermite_one_sided(np.array([[2.0, 0.0]]), np.array([[0.0, 0.0]]), 2.0, sign=-1.0)
    np.testing.assert_allclose(c, [[2.0, 0.0], [1.0, 0.0]], atol=1e-15)
    # cubic rest to rest 0 -> 1 over T = 1 about t = 0: 3 t^2 - 2 t^3
    c = poly.hermite_one_sided(np.array([[0.0, 0.0], [0.0, 0.0]]), np.array([[1.0, 1.0], [0.0, 0.0]]), 1.0, 1.0)
    np.testing.assert_allclose(c[:, 0], [0, 0, 3, -2], atol=1e-14)


@pytest.mark.parametrize(("start", "goal", "gear", "message"), [
    ([1.0, 2.0], [[1.0, 2.0]], 1, "start: expected finite rows F, F', ... of shape (k+1, 2), got (2,)"),
    ([[1.0, 2.0, 3.0]], [[1.0, 2.0, 3.0]], 1, "start: expected finite rows F, F', ... of shape (k+1, 2), got (1, 3)"),
    (np.zeros((0, 2)), np.zeros((0, 2)), 1, "start: expected finite rows F, F', ... of shape (k+1, 2), got (0, 2)"),
    ([[math.nan, 0.0]], [[1.0, 0.0]], 1, "start: expected finite rows F, F', ... of shape (k+1, 2), got (1, 2)"),
    ([[0.0, 0.0]], [[1.0, 0.0], [0.0, 0.0]], 1,
     "goal: expected finite rows of the same shape as start (1, 2), got (2, 2)"),
    ([[0.0, 0.0]], [[math.inf, 0.0]], 1, "goal: expected finite rows of the same shape as start (1, 2), got (1, 2)"),
    ([[0.0, 0.0]], [[1.0, 0.0]], 0, "gear must be +1 or -1, got 0"),
])
def test_hermite_input_errors(start, goal, gear, message):
    with pytest.raises(ValueError) as err:
        poly.hermite(start, goal, 1.0, gear=gear)
    assert str(err.value) == message


def test_rest_at_the_goal_is_exact_in_the_expansion_about_the_goal():
    # the low coefficients about t = T are the goal rows themselves: a rest gives exact zeros, not rounding
    traj = poly.quintic((0.1, 0.2), (1.5, 0.5), 15.0)
    np.testing.assert_array_equal(traj.right_coeffs[0][:, :3], [[1.5, 0.0, 0.0], [0.5, 0.0, 0.0]])
    np.testing.assert_array_equal(traj.coeffs[0][:, :3], [[0.1, 0.0, 0.0], [0.2, 0.0, 0.0]])
    np.testing.assert_array_equal(traj.eval([15.0], 2)[0], [[1.5, 0.5], [0.0, 0.0], [0.0, 0.0]])
