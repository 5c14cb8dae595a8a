"""Model-aware planning (issue 16, item 3 follow-up): exact states at rest, limits inside the optimal planner.

Facts from outside the code: a straight move keeps its direction; at a rest the curvature of a
polynomial path is ``kappa0 = 2 (c_m x c_2m) / |c_m|^3`` in its Taylor coefficients (derived in
the docstrings below from ``F' x F'' / |F'|^3``), the steering angle ``atan(L kappa0)``, the hitch
angle ``atan(d1 kappa0)``; a constrained optimum never costs less than the unconstrained one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from flatsim import models
from flatsim.angles import wrap_angle
from flatsim.planning.models import check_model_limits, model_states, plan_rest_to_rest
from flatsim.planning.trajectory import FlatTrajectory

MODELS = ["car", "trailer", "diffdrive"]


def _rotation(alpha: float) -> np.ndarray:
    return np.array([[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]])


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("alpha", [0.3, 2.0, -2.8, 3.1])
def test_straight_rest_to_rest_move_has_its_direction_at_both_rests(name: str, alpha: float) -> None:
    """Along a straight line every derivative of F is along it, so the heading at both rests is
    the line's direction alpha, the curvature 0 (steering and hitch angles 0), the speed 0."""
    m = models.get(name)
    start = (0.4, -0.2, alpha)
    goal = (0.4 + 1.5 * math.cos(alpha), -0.2 + 1.5 * math.sin(alpha), alpha)
    traj = plan_rest_to_rest(name, start, goal, 4.0)
    state, inputs = model_states(m, traj, [0.0, 4.0])
    assert np.all(np.abs(wrap_angle(state[:, 2] - alpha)) <= 1e-12)
    assert state[:, :2] == pytest.approx(np.array([start[:2], goal[:2]]), abs=1e-12)
    assert np.all(np.isfinite(inputs))
    if name != "trailer":
        assert state[:, 3] == pytest.approx([0.0, 0.0], abs=1e-15)  # v
    if name == "car":
        assert state[:, 4] == pytest.approx([0.0, 0.0], abs=1e-12)  # delta
    if name == "trailer":
        assert state[:, 3] == pytest.approx([0.0, 0.0], abs=1e-12)  # phi


def _quintic(alpha: float, p0: tuple[float, float], A: float, B: float, C: float, D: float, G: float
             ) -> list[Polynomial]:
    """``F(s) = p0 + R(alpha) (A s^2 + B s^3 + C s^4, D s^4 + G s^5)``: at rest at ``s = 0`` with
    ``c2 = R (A, 0)`` first, ``c3 = R (B, 0)`` parallel to it, ``c4 = R (C, D)``."""
    x = Polynomial([0, 0, A, B, C, 0])
    y = Polynomial([0, 0, 0, 0, D, G])
    rot = _rotation(alpha)
    return [p0[i] + rot[i, 0] * x + rot[i, 1] * y for i in range(2)]


def _trajectory(polys: list[Polynomial], T: float) -> FlatTrajectory:
    coeffs = np.zeros((1, 2, 6))
    for i, p in enumerate(polys):
        coeffs[0, i, :len(p.coef)] = p.coef
    return FlatTrajectory([0.0, T], coeffs)


# A = 0.3, B = -0.02, C = 0.01 along; D = A^2 / (2 R) makes the start tangent to a circle of radius R
A, B, C, R, G = 0.3, -0.02, 0.01, 0.8, 0.004
D = A**2 / (2 * R)
#: kappa(s) by hand (s > 0): with F' = (2As + 3Bs^2 + 4Cs^3, 4Ds^3 + 5Gs^4) and F'' its derivative,
#: F' x F'' = 16 A D s^3 + (30 A G + 12 B D) s^4 + O(s^5) and |F'|^3 = 8 A^3 s^3 (1 + 9B/(2A) s + O(s^2)),
#: so kappa = 2D/A^2 + (15 G / (4 A^2) - 15 B D / (2 A^3)) s + O(s^2)
KAPPA0 = 2 * D / A**2
KAPPA1 = 15 * G / (4 * A**2) - 15 * B * D / (2 * A**3)


@pytest.mark.parametrize("alpha", [0.0, 0.7, -2.5])
def test_car_starting_on_a_circle_tangent_quintic(alpha: float) -> None:
    """Start: heading alpha, v = 0, delta = atan(L kappa0) = atan(L / R), a = v' = 2A (v = 2As + ...),
    delta_dot = L kappa' / (1 + (L kappa0)^2). The same path driven backwards (F(T - t)) arrives at
    rest with heading alpha + pi, the curvature's sign reversed, v' = -2A and the same delta_dot."""
    car = models.get("car")
    L = car.default_params["L"]
    polys = _quintic(alpha, (1.0, -2.0), A, B, C, D, G)
    T = 2.0
    state, inputs = model_states(car, _trajectory(polys, T), [0.0])
    assert KAPPA0 == pytest.approx(1 / R, rel=1e-15)
    assert state[0, :2] == pytest.approx([1.0, -2.0], abs=1e-15)
    assert abs(wrap_angle(state[0, 2] - alpha)) <= 1e-12
    assert state[0, 3] == 0.0
    assert state[0, 4] == pytest.approx(math.atan(L / R), abs=1e-12)
    delta_dot = L * KAPPA1 / (1 + (L * KAPPA0) ** 2)
    assert inputs[0] == pytest.approx([2 * A, delta_dot], abs=1e-12)
    back = [p(Polynomial([T, -1.0])) for p in polys]  # F(T - t): arrives at rest at t = T
    state_b, inputs_b = model_states(car, _trajectory(back, T), [T])
    assert abs(wrap_angle(state_b[0, 2] - alpha - math.pi)) <= 1e-12
    assert state_b[0, 4] == pytest.approx(-math.atan(L / R), abs=1e-12)
    assert inputs_b[0] == pytest.approx([-2 * A, delta_dot], abs=1e-12)


def test_car_just_after_the_rest_of_the_quintic() -> None:
    """At s = 1e-9 .. 1e-6 after the rest, delta = atan(L (kappa0 + kappa1 s)) + O(s^2) and
    delta_dot = L kappa1 / (1 + (L kappa0)^2) + O(s), where the bicycle's formulas lose
    eps / s^2 to cancellation (F' x F'' ~ s^3 of terms ~ s): the maps near a rest are summed
    from their series about it, and check_model_limits' peaks of delta_dot stay the hand value."""
    car = models.get("car")
    L = car.default_params["L"]
    traj = _trajectory(_quintic(-2.5, (0.0, 0.0), A, B, C, D, G), 2.0)
    s = np.array([1e-9, 1e-7, 1e-6])
    state, inputs = model_states(car, traj, s)
    assert state[:, 4] == pytest.approx(np.arctan(L * (KAPPA0 + KAPPA1 * s)), abs=1e-12)
    assert inputs[:, 1] == pytest.approx(L * KAPPA1 / (1 + (L * KAPPA0) ** 2), abs=1e-6)
    assert inputs[:, 0] == pytest.approx(2 * A + 6 * B * s, abs=1e-9)  # v = 2As + 3Bs^2 + O(s^5): v' = 2A + 6Bs


def test_trailer_and_diffdrive_at_the_start_of_the_quintic() -> None:
    """Trailer: hitch angle atan(d1 kappa0), tractor speed 0, yaw rate theta' + phi' =
    kappa v1 + d1 kappa' / (1 + (d1 kappa0)^2) -> the second term. Differential drive: heading,
    v = 0, v' = 2A, omega = kappa v -> 0."""
    polys = _quintic(0.4, (0.0, 0.0), A, B, C, D, G)
    traj = _trajectory(polys, 2.0)
    trailer = models.get("trailer")
    d1 = trailer.default_params["d1"]
    state, inputs = model_states(trailer, traj, [0.0])
    assert state[0] == pytest.approx([0.0, 0.0, 0.4, math.atan(d1 * KAPPA0)], abs=1e-12)
    assert inputs[0] == pytest.approx([0.0, d1 * KAPPA1 / (1 + (d1 * KAPPA0) ** 2)], abs=1e-12)
    assert check_model_limits(trailer, traj).peaks["jackknife_max"].value >= math.atan(d1 * KAPPA0) - 1e-12
    state, inputs = model_states(models.get("diffdrive"), traj, [0.0])
    assert state[0] == pytest.approx([0.0, 0.0, 0.4, 0.0], abs=1e-12)
    assert inputs[0] == pytest.approx([2 * A, 0.0], abs=1e-12)


@pytest.mark.parametrize("name", ["car", "trailer"])
def test_steering_and_hitch_at_the_rests_of_a_plan_from_its_coefficients(name: str) -> None:
    """The heading-aware plan (0, 0, 0.3) -> (2, 1, pi/2) in 10 s is one polynomial with
    F' = F'' = 0 at both ends; about either end F(t0 + s) = sum c_j s^j with c3, c4, c5 parallel.
    F' = 3 c3 s^2 + 6 c6 s^5 + ..., F'' = 6 c3 s + 30 c6 s^4 + ... (lateral terms shown) give
    F' x F'' = (3 * 30 - 6 * 6) (c3 x c6) s^6 + O(s^7) and |F'|^3 = 27 |c3|^3 s^6 + ...: kappa0 = 2 (c3 x c6) / |c3|^3
    on both sides. Richardson's samples near the start lost 1e-2 rad of this to round-off."""
    m = models.get(name)
    length = m.default_params["L" if name == "car" else "d1"]
    traj = plan_rest_to_rest(name, (0.0, 0.0, 0.3), (2.0, 1.0, math.pi / 2), 10.0)
    state, _ = model_states(m, traj, [0.0, 10.0])
    for row, c in enumerate((traj.coeffs[0], traj.right_coeffs[0])):  # the plan about t = 0 and about t = T
        assert np.abs(c[:, 1:3]).max() < 1e-12 * np.abs(c[:, 3]).max()  # at rest, m = 3
        for j in (4, 5):  # parallel to c3
            assert abs(c[0, 3] * c[1, j] - c[1, 3] * c[0, j]) < 1e-12 * np.abs(c[:, 3]).max() * np.abs(c[:, j]).max()
        kappa0 = 2 * (c[0, 3] * c[1, 6] - c[1, 3] * c[0, 6]) / np.linalg.norm(c[:, 3]) ** 3
        assert state[row, -1] == pytest.approx(math.atan(length * kappa0), abs=1e-12)
    assert state[:, 2] == pytest.approx([0.3, math.pi / 2], abs=1e-12)


def test_a_limit_without_a_casadi_twin_falls_back_to_richardson() -> None:
    """A model whose CasADi maps lack ``limit_values`` (a hand-written model may have only the
    NumPy one) still gets the limit at rest, by Richardson extrapolation: within 1e-6 of the
    exact atan(L kappa0) of the quintic, where the exact state is right to 1e-12."""

    class NoLimitTwin:
        def __init__(self) -> None:
            self._car = models.get("car")

        def __getattr__(self, key: str):  # everything else is the car's
            return getattr(self._car, key)

        def casadi_functions(self):
            return {k: v for k, v in self._car.casadi_functions().items() if not k.endswith("limit_values")}

    hidden = NoLimitTwin()
    L = hidden.default_params["L"]
    traj = _trajectory(_quintic(0.7, (0.0, 0.0), A, B, C, D, -0.02), 0.5)  # kappa' < 0: |delta| peaks at the start
    peak = check_model_limits(hidden, traj).peaks["delta_max"]
    assert peak.time == 0.0 and peak.value == pytest.approx(math.atan(L / R), abs=1e-6)
    assert model_states(hidden, traj, [0.0])[0][0, 4] == pytest.approx(math.atan(L / R), abs=1e-12)


def _jerk_cost(traj: FlatTrajectory) -> float:
    """``int_0^T |F'''|^2 dt`` by 40-point Gauss-Legendre (exact for these degree-15 polynomials)."""
    x, w = np.polynomial.legendre.leggauss(40)
    T = traj.duration
    jerk = traj.eval(T * (x + 1) / 2, order=3)[:, 3]
    return float(T / 2 * np.sum(w * np.sum(jerk**2, axis=-1)))


@pytest.mark.parametrize(("name", "goal", "T", "key", "bound"), [
    ("car", (3.0, 0.5, 0.0), 8.0, "delta_max", 0.2),          # a short lateral move, steering at most 0.2 rad
    ("trailer", (3.0, 1.0, 0.0), 10.0, "jackknife_max", 0.3),  # hitch angle at most 0.3 rad
])
def test_optimal_plan_imposes_the_geometric_limit(name: str, goal: tuple[float, float, float], T: float,
                                                  key: str, bound: float) -> None:
    """The jerk optimum with the limit relaxed (1.5 rad, curvature 1e3 1/m) exceeds ``bound``: the
    limit is active. With it imposed in the optimisation the plan meets it on a dense grid (and its
    exact values at the two rests), reaches the rest poses, and costs no less than the relaxed
    optimum (a constrained minimum over a subset of the same decision space)."""
    from flatsim.planning.optimal_models import plan_model

    m = models.get(name)
    loose = {k: (1.5 if k != "curvature_max" else 1e3) for k in m.limits}
    free = plan_model(name, (0, 0, 0), goal, T, limits=loose)
    tight = plan_model(name, (0, 0, 0), goal, T, limits={key: bound})
    t = np.linspace(0.0, T, 4001)
    column = 4 if name == "car" else 3  # delta of the car's state, phi of the trailer's
    assert np.max(np.abs(model_states(m, free, t)[0][:, column])) > 1.2 * bound
    state, _ = model_states(m, tight, t)
    assert np.max(np.abs(state[:, column])) <= bound
    assert np.max(np.abs(m.limit_values(tight.eval(t[1:-1], order=3))[key])) <= bound
    assert state[[0, -1], :3] == pytest.approx(np.array([[0, 0, 0], goal]), abs=1e-9)
    assert check_model_limits(m, tight, limits={key: bound}).ok
    assert _jerk_cost(tight) >= _jerk_cost(free) * (1 - 1e-9)


def test_random_heading_aware_plans_at_rest_against_the_hermite_curvature() -> None:
    """40 random plans (start up to 50 m from the origin, moves up to 4 m, 0.5-40 s): the path is the
    cubic Hermite p with p'(0) = m0, p''(0) = 2 (3 d - 2 m0 - m1), p'(1) = m1, p''(1) = 2 (-3 d + m0 + 2 m1)
    (|m| = |d|, along the headings), so the steering and hitch angles at the rests are atan(L kappa)
    and atan(d1 kappa) with kappa = p' x p'' / |p'|^3 there, and the headings the requested ones."""
    rng = np.random.default_rng(5)
    checked = 0
    while checked < 40:
        p0, d = rng.uniform(-50, 50, 2), rng.uniform(-3, 3, 2)
        th0, th1 = rng.uniform(-math.pi, math.pi, 2)
        T = float(rng.uniform(0.5, 40))
        n = float(np.linalg.norm(d))
        if n < 0.2:
            continue
        m0, m1 = n * np.array([math.cos(th0), math.sin(th0)]), n * np.array([math.cos(th1), math.sin(th1)])
        ends = [(m0, 2 * (3 * d - 2 * m0 - m1)), (m1, 2 * (-3 * d + m0 + 2 * m1))]
        kappa = np.array([(a[0] * b[1] - a[1] * b[0]) / n**3 for a, b in ends])
        try:
            traj = plan_rest_to_rest("car", (*p0, th0), (*(p0 + d), th1), T)
        except ValueError:  # a near-cusp path the planner refuses
            continue
        for name, length in (("car", 0.25), ("trailer", 0.5)):
            m = models.get(name)
            assert m.default_params["L" if name == "car" else "d1"] == length
            state, _ = model_states(m, traj, [0.0, T])
            assert state[:, -1] == pytest.approx(np.arctan(length * kappa), abs=1e-12)
            assert np.all(np.abs(wrap_angle(state[:, 2] - [th0, th1])) <= 1e-12)
        checked += 1
