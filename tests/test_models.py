"""flatsim.models: every platform's generated maps against independent facts.

Facts used: the flat output of a polynomial trajectory and its exact derivatives; the
identity F^(r) = w that decoupling promises (checked by finite differences and by
integration); the steady circle of radius R (curvature 1/R, steering atan(L / R), the
trailer's hitch angle atan(d1 / R) and the tractor on the circle of radius sqrt(R^2 + d1^2));
the dissertation's own kinematic maps (generated/numpy_model.py) for the differential drive.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.polynomial.polynomial as P
import pytest

from flatsim import models
from flatsim._generated import numpy_model
from flatsim.angles import wrap_angle
from flatsim.integrate import rk4

NAMES = ["car", "diffdrive", "trailer"]


def poly_jet(coeffs: np.ndarray, t: np.ndarray, rows: int) -> np.ndarray:
    """Flat jet ``(len(t), rows, 2)`` of ``F(t) = sum_k coeffs[k] t^k`` (coeffs ``(deg + 1, 2)``)."""
    derivs = [P.polyder(coeffs, k) if k else coeffs for k in range(rows)]
    return np.stack([P.polyval(np.asarray(t), d).T for d in derivs], axis=-2)


def smooth_coeffs(rng: np.random.Generator) -> np.ndarray:
    """A cubic that moves forward along x at about 1 m/s and bends gently (|curvature| well below 1/m)."""
    c = np.zeros((4, 2))
    c[0] = rng.uniform(-1, 1, 2)
    c[1] = [1.0 + 0.2 * rng.uniform(), 0.2 * rng.uniform(-1, 1)]
    c[2] = 0.05 * rng.uniform(-1, 1, 2)
    c[3] = 0.01 * rng.uniform(-1, 1, 2)
    return c


def random_jets(rng: np.random.Generator, n: int, rows: int) -> np.ndarray:
    """Random flat jets on the forward branch (|F'| >= 0.5) with moderate curvature."""
    jet = rng.normal(scale=0.3, size=(n, rows, 2))
    jet[:, 0] = rng.uniform(-3, 3, (n, 2))
    heading = rng.uniform(-math.pi, math.pi, n)
    speed = rng.uniform(0.5, 2.0, n)
    jet[:, 1] = np.stack([speed * np.cos(heading), speed * np.sin(heading)], axis=-1)
    return jet


def test_names_and_unknown_name():
    assert models.names() == NAMES
    with pytest.raises(ValueError) as err:
        models.get("boat")
    assert str(err.value) == "model: unknown 'boat'; known: car, diffdrive, trailer"


def test_interface_names_and_defaults():
    car = models.get("car")
    assert car.state_names == ("x", "y", "theta", "v", "delta")
    assert car.input_names == ("a", "delta_dot")
    assert car.param_names == ("L",) and car.param_units == {"L": "m"}
    assert car.flat_names == ("x", "y") and car.flat_order == 3 and car.relative_degree == 3
    assert set(car.limits) == {"delta_max", "curvature_max"}
    trailer = models.get("trailer")
    assert trailer.input_names == ("v", "omega") and trailer.param_names == ("d1",)
    assert set(trailer.limits) == {"jackknife_max"}
    dd = models.get("diffdrive")
    assert dd.state_names == ("x", "y", "theta", "v") and dd.input_names == ("u_bar", "omega")
    assert dd.relative_degree == 2 and dd.tracking_state_names == dd.state_names


def test_bad_params_name_the_field():
    car = models.get("car")
    with pytest.raises(ValueError, match="^params: unknown 'wheelbase' for model car; known: L$"):
        car.dynamics(np.zeros(5), np.zeros(2), {"wheelbase": 1.0})
    with pytest.raises(ValueError, match="^params: model car takes 1 values"):
        car.dynamics(np.zeros(5), np.zeros(2), [1.0, 2.0])
    with pytest.raises(ValueError, match=r"^jet: model car needs a flat jet of shape \(\.\.\., 4, 2\)"):
        car.flat_to_state(np.zeros((3, 2)))


@pytest.mark.parametrize("name", NAMES)
def test_flat_state_flat_round_trips(name):
    m = models.get(name)
    rng = np.random.default_rng(16)
    jet = random_jets(rng, 200, m.flat_order + 1)
    assert np.allclose(m.state_to_flat(m.flat_to_state(jet)), jet[:, 0], atol=1e-9, rtol=0)
    r = m.relative_degree
    xi = m.flat_to_tracking_state(jet[:, :r])
    assert np.allclose(m.state_to_jet(xi), jet[:, :r], atol=1e-9, rtol=0)
    # state -> flat -> state, angles compared modulo 2 pi
    back = m.flat_to_tracking_state(m.state_to_jet(xi))
    diff = back - xi
    for i, s in enumerate(m.tracking_state_names):
        if m.units[s] == "rad":
            diff[:, i] = wrap_angle(diff[:, i])
    assert np.abs(diff).max() < 1e-9
    # the tracking state starts with the state
    assert np.allclose(xi[:, : len(m.state_names)], m.flat_to_state(jet), atol=1e-12, rtol=0)


@pytest.mark.parametrize("name", NAMES)
def test_integrating_flat_inputs_reproduces_the_flat_output(name):
    m = models.get(name)
    coeffs = smooth_coeffs(np.random.default_rng(7))
    t = np.linspace(0.0, 3.0, 1501)  # RK4 at h = 2 ms
    K = m.flat_order
    derivs = [P.polyder(coeffs, k) if k else coeffs for k in range(K + 1)]

    def rate(tk: float, x: np.ndarray) -> np.ndarray:
        u = m.flat_to_input(np.array([P.polyval(tk, d) for d in derivs]))
        return m.dynamics(x, u)

    x0 = m.flat_to_state(poly_jet(coeffs, t[:1], K + 1)[0])
    traj = rk4(rate, x0, t)
    err = np.abs(m.state_to_flat(traj) - poly_jet(coeffs, t, 1)[:, 0]).max()
    assert err < 1e-6


@pytest.mark.parametrize("name", NAMES)
def test_decouple_realises_the_rth_derivative(name):
    """d/dt of the last jet row along the tracking dynamics equals w (central differences)."""
    m = models.get(name)
    rng = np.random.default_rng(3)
    r = m.relative_degree
    xi = m.flat_to_tracking_state(random_jets(rng, 50, r))
    w = rng.normal(size=(50, 2))
    mu = m.decouple(xi, w)
    xi_dot = m.tracking_dynamics(xi, mu)
    h = 1e-6
    fd = (m.state_to_jet(xi + h * xi_dot)[:, r - 1] - m.state_to_jet(xi - h * xi_dot)[:, r - 1]) / (2 * h)
    assert np.allclose(fd, w, atol=1e-6, rtol=0)
    # the lower rows are the derivatives of each other (the jet is a jet)
    fd_low = (m.state_to_jet(xi + h * xi_dot)[:, : r - 1] - m.state_to_jet(xi - h * xi_dot)[:, : r - 1]) / (2 * h)
    assert np.allclose(fd_low, m.state_to_jet(xi)[:, 1:], atol=1e-6, rtol=0)
    # the plant driven by plant_input moves as the tracking state's first n entries
    n = len(m.state_names)
    plant = m.dynamics(xi[:, :n], m.plant_input(xi, mu))
    assert np.allclose(plant, xi_dot[:, :n], atol=1e-12, rtol=0)


@pytest.mark.parametrize("name", NAMES)
def test_feedforward_decoupling_tracks_a_polynomial(name):
    """Integrating the tracking dynamics with decouple(xi, F_ref^(r)) reproduces F_ref."""
    m = models.get(name)
    coeffs = smooth_coeffs(np.random.default_rng(11))
    r = m.relative_degree
    t = np.linspace(0.0, 3.0, 1501)  # RK4 at h = 2 ms
    d_r = P.polyder(coeffs, r)

    def rate(tk: float, xi: np.ndarray) -> np.ndarray:
        return m.tracking_dynamics(xi, m.decouple(xi, P.polyval(tk, d_r)))

    xi0 = m.flat_to_tracking_state(poly_jet(coeffs, t[:1], r)[0])
    traj = rk4(rate, xi0, t)
    assert np.abs(m.state_to_jet(traj)[:, 0] - poly_jet(coeffs, t, 1)[:, 0]).max() < 1e-6


def circle_jet(R: float, speed: float, rows: int, phase: float = 0.3) -> np.ndarray:
    """Flat jet at one instant of uniform motion on a circle of radius R (counter-clockwise)."""
    w = speed / R
    k = np.arange(rows)
    # F = R (sin(w t), -cos(w t)); k-th derivative: R w^k (sin, -cos)(w t + k pi / 2)
    ang = phase + k * math.pi / 2
    return np.stack([R * w**k * np.sin(ang), -R * w**k * np.cos(ang)], axis=-1)


def test_car_on_a_circle():
    car = models.get("car")
    R, speed = 1.0, 0.8
    jet = circle_jet(R, speed, 4)
    x, y, theta, v, delta = car.flat_to_state(jet)
    assert math.isclose(v, speed, abs_tol=1e-12)
    assert math.isclose(delta, math.atan(0.25 / R), abs_tol=1e-12)  # atan(L / R), L = 0.25 m
    assert math.isclose(car.flat_to_state(jet, {"L": 0.5})[4], math.atan(0.5), abs_tol=1e-12)
    assert np.allclose(car.flat_to_input(jet), [0.0, 0.0], atol=1e-12)  # constant speed and steering
    lim = car.limit_values(jet)
    assert math.isclose(lim["delta_max"], math.atan(0.25), abs_tol=1e-12)
    assert math.isclose(lim["curvature_max"], 1.0 / R, abs_tol=1e-12)


def test_trailer_on_a_circle():
    trailer = models.get("trailer")
    R, speed, d1 = 2.0, 0.6, 0.5
    jet = circle_jet(R, speed, 4)
    x, y, theta, phi = trailer.flat_to_state(jet)
    assert math.isclose(phi, math.atan(d1 / R), abs_tol=1e-12)
    v, omega = trailer.flat_to_input(jet)
    # the hitch runs on the circle of radius sqrt(R^2 + d1^2) at the same angular rate
    assert math.isclose(omega, speed / R, abs_tol=1e-12)
    assert math.isclose(v, speed / R * math.hypot(R, d1), abs_tol=1e-12)
    assert math.isclose(math.hypot(x + d1 * math.cos(theta), y + d1 * math.sin(theta)), math.hypot(R, d1),
                        abs_tol=1e-12)
    assert math.isclose(trailer.limit_values(jet)["jackknife_max"], math.atan(d1 / R), abs_tol=1e-12)


def test_diffdrive_equals_the_dissertation_kinematic_maps():
    dd = models.get("diffdrive")
    rng = np.random.default_rng(5)
    jet = random_jets(rng, 100, 3)
    state, inputs = numpy_model.kin_flat_to_state(jet)
    assert np.allclose(dd.flat_to_state(jet), state, atol=1e-12, rtol=0)
    assert np.allclose(dd.flat_to_input(jet), inputs, atol=1e-12, rtol=0)
    assert np.allclose(dd.dynamics(state, inputs), numpy_model.kin_dynamics(state, inputs), atol=1e-12, rtol=0)
    w = rng.normal(size=(100, 2))
    eps = 0.05
    assert np.allclose(dd.decouple(state, w, epsilon=eps), numpy_model.kin_decouple(state, w, [eps]),
                       atol=1e-12, rtol=0)


@pytest.mark.parametrize("name", NAMES)
def test_casadi_functions_agree_with_numpy(name):
    m = models.get(name)
    fns = m.casadi_functions()
    rng = np.random.default_rng(9)
    K, r = m.flat_order, m.relative_degree
    jet = random_jets(rng, 1, K + 1)[0]
    p = m.params_array()
    xi = m.flat_to_tracking_state(jet[:r])
    x, u = m.flat_to_state(jet), m.flat_to_input(jet)
    mu = rng.normal(size=2)
    cases = {
        "dynamics": ((x, u, p), m.dynamics(x, u)),
        "flat_to_state": ((jet, p), x),
        "flat_to_input": ((jet, p), u),
        "state_to_flat": ((x, p), m.state_to_flat(x)),
        "state_to_jet": ((xi, p), m.state_to_jet(xi)),
        "decouple": ((xi, mu, [0.1], p), m.decouple(xi, mu, epsilon=0.1)),
        "tracking_dynamics": ((xi, mu, p), m.tracking_dynamics(xi, mu)),
        "plant_input": ((xi, mu, p), m.plant_input(xi, mu)),
    }
    assert {f"{name}_{k}" for k in cases} <= set(fns)
    for key, (args, expected) in cases.items():
        got = np.array(fns[f"{name}_{key}"](*args)).reshape(np.shape(expected))
        assert np.allclose(got, expected, atol=1e-12, rtol=0), key
