"""derive/models: the generic derivation proves a spec or refuses it, naming the residual.

Quick (seconds): wrong specs are variants of the differential drive that fail at the first
residual; the null spaces of the car and the trailer are held against the textbook bicycle
and one-trailer kinematics, the differential drive's against eq 9; the cheap exact passes of
the proofs (Pythagoras, tan = sin / cos) against hand-made identities and non-identities.
"""

from __future__ import annotations

import dataclasses

import pytest
import sympy as sp

from derive import flatness as fl
from derive.models import NAMES, car, diffdrive, pipeline, specs, trailer
from derive.models.pipeline import SpecError, derive, null_space, state_equation
from derive.models.spec import curvature, heading_speed, jet_symbols
from derive.symbols import omega, theta, v


def _zero(m: sp.Matrix) -> bool:
    return all(sp.simplify(e) == 0 for e in m)


def test_registry_lists_every_spec_file_sorted():
    assert list(NAMES) == sorted(NAMES) == ["car", "diffdrive", "trailer"]
    assert [s.name for s in specs()] == list(NAMES)


def test_diffdrive_spec_reproduces_the_dissertation_kinematic_model():
    d = derive(diffdrive.SPEC)
    assert _zero(d.dynamics - fl.kinematic_dynamics())  # eq 37
    assert d.relative_degree == 2
    assert _zero(d.gain - fl.decoupling_matrix())  # eq 38
    w = sp.Matrix(sp.symbols("w_1 w_2", real=True))
    assert _zero(d.decouple - fl.decouple_inverse().subs(dict(zip(fl.delta, w, strict=True))))
    assert any("round trip" in p for p in d.proofs)


def test_car_null_space_is_the_kinematic_bicycle():
    S = car.SPEC
    f = state_equation(S, null_space(S))
    L, delta, a, delta_dot = car.L, car.delta, car.a, car.delta_dot
    textbook = sp.Matrix([v * sp.cos(theta), v * sp.sin(theta), v * sp.tan(delta) / L, a, delta_dot])
    assert _zero(f - textbook.subs({v: car.v, theta: car.theta}))


def test_trailer_null_space_is_the_one_trailer_kinematics():
    S = trailer.SPEC
    f = state_equation(S, null_space(S))
    th, phi, d1, vt, om = trailer.theta, trailer.phi, trailer.d1, trailer.v, trailer.omega
    # trailer axle speed v cos(phi) along theta; theta' = v sin(phi) / d1; phi' = omega - theta'
    textbook = sp.Matrix([vt * sp.cos(phi) * sp.cos(th), vt * sp.cos(phi) * sp.sin(th), vt * sp.sin(phi) / d1,
                          om - vt * sp.sin(phi) / d1])
    assert _zero(f - textbook)


def _wrong(**changes):
    return dataclasses.replace(diffdrive.SPEC, name="diffdrive-wrong", **changes)


def test_wrong_yaw_rate_is_refused_naming_the_input_residual():
    F = jet_symbols(2)
    _, speed = heading_speed(F)
    spec = _wrong(flat_input=(diffdrive.SPEC.flat_input[0], 2 * curvature(F) * speed))
    with pytest.raises(SpecError, match=r"^model diffdrive-wrong: input residual d/dt theta - f_theta \[0\] is not "
                                        r"identically zero"):
        derive(spec)


def test_wrong_acceleration_is_refused_naming_the_input_residual():
    spec = _wrong(flat_input=(sp.Integer(0), diffdrive.SPEC.flat_input[1]))
    with pytest.raises(SpecError, match=r"^model diffdrive-wrong: input residual d/dt v - f_v"):
        derive(spec)


def test_wrong_heading_is_refused_naming_the_state_residual():
    F = jet_symbols(2)
    spec = _wrong(flat_state=(F[0][0], F[0][1], sp.atan2(F[1][0], F[1][1]), diffdrive.SPEC.flat_state[3]))
    with pytest.raises(SpecError, match=r"^model diffdrive-wrong: state residual d/dt x - f_x"):
        derive(spec)


def test_wrong_tracking_state_is_refused():
    F = jet_symbols(2)
    heading, speed = heading_speed(F)
    spec = _wrong(tracking_from_flat=(F[0][0], F[0][1], heading, 2 * speed))
    with pytest.raises(SpecError, match=r"^model diffdrive-wrong: round trip flat -> tracking state -> flat"):
        derive(spec)


def test_quasi_velocities_that_do_not_complete_the_constraints_are_refused():
    spec = _wrong(quasi=((v, (sp.cos(theta), sp.sin(theta), 0)), (omega, (sp.cos(theta), sp.sin(theta), 0))))
    with pytest.raises(SpecError, match=r"^model diffdrive-wrong: constraints and quasi-velocities do not determine"):
        null_space(spec)


def test_parametrisation_beyond_the_flat_order_is_refused():
    with pytest.raises(SpecError, match=r"^model diffdrive-wrong: flat parametrisation uses \['F1_d2', 'F2_d2'\] "
                                        r"beyond the flat jet rows 0..1"):
        derive(_wrong(flat_order=1))


def test_diffdrive_null_space_is_eq_9():
    # eq 9: q' = S(q) [v, omega] with S = [[cos theta, 0], [sin theta, 0], [0, 1]]
    assert null_space(diffdrive.SPEC) == sp.Matrix([[sp.cos(theta), 0], [sp.sin(theta), 0], [0, 1]])


def test_too_few_quasi_velocities_are_refused_naming_the_shape():
    spec = _wrong(quasi=((v, (sp.cos(theta), sp.sin(theta), 0)),))
    with pytest.raises(SpecError, match=r"^model diffdrive-wrong: .*\[A; Phi\] is 2 x 3 or singular"):
        null_space(spec)


def test_pythagoras_rewrites_every_power_of_a_sine_exactly():
    a, b, y = sp.symbols("a b y", real=True)
    s, c = sp.sin(a), sp.cos(a)
    assert pipeline._pythagoras(s**2 * y) == (1 - c**2) * y
    assert pipeline._pythagoras(s**3) == s * (1 - c**2)
    assert pipeline._pythagoras(s**4 + sp.sin(b) ** 5) == (1 - c**2) ** 2 + sp.sin(b) * (1 - sp.cos(b) ** 2) ** 2
    assert pipeline._pythagoras(y / s**3) == y / (s * (1 - c**2))
    assert pipeline._pythagoras(s * c + s**2 / 2) == s * c + (1 - c**2) / 2  # odd first powers stay
    assert pipeline._pythagoras(sp.tan(a) ** 2) == sp.tan(a) ** 2  # tangents only when asked
    assert pipeline._pythagoras(sp.tan(a) ** 2, tangents=True) == (1 - c**2) / c**2


def _no_simplify(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("simplify reached: the cheap passes did not prove it")

    monkeypatch.setattr(sp, "simplify", refuse)


def test_zero_proves_pythagorean_residuals_without_simplify(monkeypatch):
    # the residuals the specs' round trips leave: sin^2 + cos^2 = 1 under a root, tan = sin / cos
    t, d = sp.symbols("t d", real=True)
    s = sp.Symbol("s", positive=True)
    _no_simplify(monkeypatch)
    assert pipeline._zero(sp.sqrt(s**2 * sp.sin(t) ** 2 + s**2 * sp.cos(t) ** 2) - s)
    assert pipeline._zero(sp.cos(d) * sp.tan(d) * (sp.sin(t) ** 2 + sp.cos(t) ** 2) - sp.sin(d))
    # (s^2 - c^2)(s^2 + c^2 - 1)
    assert pipeline._zero(sp.sin(t) ** 4 - sp.cos(t) ** 4 - sp.sin(t) ** 2 + sp.cos(t) ** 2)
    assert pipeline._zero(sp.sin(t + d) - sp.sin(t) * sp.cos(d) - sp.cos(t) * sp.sin(d))


def test_zero_refuses_what_is_not_identically_zero():
    t = sp.Symbol("t", real=True)
    assert not pipeline._zero(sp.sin(t) ** 2 - sp.cos(t) ** 2)  # -cos(2t)
    assert not pipeline._zero(sp.sin(t) ** 2 + sp.cos(t) ** 2 - 2)
    assert not pipeline._zero(sp.tan(t) * sp.cos(t) - sp.cos(t))


def test_tidy_collects_pythagoras_in_the_emitted_form():
    # the trailer's null space before collection: v cos(phi) cos(theta) / ((s_p^2 + c_p^2)(s_t^2 + c_t^2))
    p, t, v_ = sp.symbols("p t v", real=True)
    unit = (sp.sin(p) ** 2 + sp.cos(p) ** 2) * (sp.sin(t) ** 2 + sp.cos(t) ** 2)
    assert pipeline._tidy(v_ * sp.cos(p) * sp.cos(t) / sp.expand(unit)) == v_ * sp.cos(p) * sp.cos(t)
    assert pipeline._tidy(v_ * sp.sin(p) / sp.cos(p)) == v_ * sp.tan(p)
