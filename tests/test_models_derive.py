"""derive/models: the generic derivation proves a spec or refuses it, naming the residual.

Quick (seconds): wrong specs are variants of the differential drive that fail at the first
residual; the null spaces of the car and the trailer are held against the textbook bicycle
and one-trailer kinematics.
"""

from __future__ import annotations

import dataclasses

import pytest
import sympy as sp

from derive import flatness as fl
from derive.models import NAMES, car, diffdrive, specs, trailer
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
