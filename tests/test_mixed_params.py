"""Per-follower model parameters in mixed teams (issue 16, item 3 follow-up, gap 1).

Facts: (1) under exact decoupling the flat-output error obeys ``e''' + k2 e'' + k1 e' + k0 e = 0``
whatever the car's wheelbase ``L``, so a car with another ``L`` has the same position error at
every instant, while its steering differs; (2) a kinematic bicycle whose rear axle runs on a
circle of radius ``R`` steers ``delta = atan(L / R)``. The leader drives a circle of radius
``R_l`` at heading ``theta``; a follower at ``(l, phi = 0)`` has the reference
``p_ref - c = e^(i theta) (-i R_l - l)``, a circle of radius ``sqrt(R_l^2 + l^2)`` about the
same centre ``c``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatsim import models, scenarios
from flatsim.planning import FlatTrajectory
from flatsim.sim.mixed import Follower, run_scenario, simulate_team

SPEED = 0.4


def _circle(radius: float, duration: float, piece: float = 0.5, degree: int = 12) -> FlatTrajectory:
    """``F = (R sin wt, R - R cos wt)``, ``w = SPEED / R``: Taylor pieces of ``degree`` (error below 1e-15 m)."""
    w = SPEED / radius
    breaks = np.arange(0.0, duration + piece / 2, piece)
    coeffs = np.zeros((len(breaks) - 1, 2, degree + 1))
    for k, t0 in enumerate(breaks[:-1]):
        for n in range(degree + 1):
            phase = w * t0 + n * math.pi / 2
            coeffs[k, 0, n] = radius * w**n * math.sin(phase) / math.factorial(n)
            coeffs[k, 1, n] = -radius * w**n * math.cos(phase) / math.factorial(n)
        coeffs[k, 1, 0] += radius
    return FlatTrajectory(breaks, coeffs)


def _straight(duration: float) -> FlatTrajectory:
    coeffs = np.zeros((1, 2, 6))
    coeffs[0, 0, 1] = SPEED
    return FlatTrajectory([0.0, duration], coeffs)


def _car_started_off(l_des: float, dy: float) -> tuple[float, ...]:
    jet = np.array([[-l_des, dy], [SPEED, 0.0], [0.0, 0.0]])  # behind the leader at its speed, dy aside
    return tuple(models.get("car").flat_to_tracking_state(jet))


@pytest.mark.slow
def test_a_car_with_another_wheelbase_has_the_same_position_error_on_a_straight_line() -> None:
    runs = {}
    for L in (0.25, 0.4):
        f = Follower("car1", "car", (0.8, 0.0), (-1.0, -1.5, -2.0), _car_started_off(0.8, 0.05))
        runs[L] = simulate_team(_straight(6.0), [f], leader_x0=[0, 0, 0, SPEED], dt=0.01,
                                params={"car1": {"L": L}})
    err = {L: r.references["car1"] - r.positions["car1"] for L, r in runs.items()}
    assert np.max(np.abs(err[0.25])) > 0.04  # a real transient (started 5 cm off)
    assert np.max(np.abs(err[0.4] - err[0.25])) < 1e-9
    delta = {L: r.states["car1"][:, 4] for L, r in runs.items()}
    assert np.max(np.abs(delta[0.4] - delta[0.25])) > 1e-3  # the wheelbase reached the plant


@pytest.mark.slow
@pytest.mark.parametrize("L", [0.25, 0.4])
def test_on_a_circle_the_car_steers_atan_of_its_wheelbase_over_the_radius(L: float) -> None:
    R_l, l_des = 1.5, 0.6
    R_f = math.hypot(R_l, l_des)
    f = Follower("car1", "car", (l_des, 0.0), (-2.0, -2.5, -3.0), _car_started_off(l_des, 0.03))
    run = simulate_team(_circle(R_l, 12.0), [f], leader_x0=[0, 0, 0, SPEED], dt=0.01, epsilon=1e-6,
                        params={"car1": {"L": L}})
    x, y, _, v, delta, _ = run.states["car1"][-1]
    assert math.hypot(x, y - R_l) == pytest.approx(R_f, abs=1e-6)  # on the reference circle
    assert v == pytest.approx(SPEED * R_f / R_l, abs=1e-6)
    assert delta == pytest.approx(math.atan(L / R_f), abs=1e-6)


def _mixed(duration: float = 2.0, **car_params: float) -> scenarios.Scenario:
    m = scenarios.shipped_mapping("mixed")
    m["duration"] = duration
    if car_params:
        m["followers"][0]["params"] = dict(car_params)
    return scenarios.from_mapping(m)


def test_scenario_params_reach_the_mixed_run() -> None:
    """``[[followers]] params = { L = 0.4 }``: other steering rates than the default wheelbase (fact 1
    holds only where the decoupling is exact: from rest its epsilon regularisation of ``1/v`` lets
    ``L`` into the flat motion), robots that do not depend on the car unchanged, and the
    parameters used in the metrics and the report."""
    from flatsim import report

    base, longer = run_scenario(_mixed()), run_scenario(_mixed(L=0.4))
    assert longer.metrics["mixed"]["params"] == {"car1": {"L": 0.4}, "trailer1": {"d1": 0.5}}
    assert base.metrics["mixed"]["params"]["car1"] == {"L": 0.25}
    for robot in ("leader", "trailer1"):  # they do not depend on the car: the same numbers
        assert np.array_equal(longer.states[robot], base.states[robot]), robot
    steer = [r.inputs["flatness"]["car1"][:, 1] for r in (base, longer)]  # delta_dot
    assert np.max(np.abs(steer[1] - steer[0])) > 1e-4
    assert "| car1 | car | L = 0.4 |" in report.render(longer, [])


def test_follower_params_round_trip_through_the_scenario_file() -> None:
    import tomllib

    sc = _mixed(L=0.3)
    assert sc.followers[0].params == {"L": 0.3} and sc.followers[1].params == {}
    text = sc.to_toml()
    assert "params = { L = 0.3 }" in text
    assert scenarios.from_mapping(tomllib.loads(text)) == sc
    assert _mixed() != sc


@pytest.mark.parametrize("params, message", [
    ({"Q": 1.0}, "scenario.followers.car1.params.Q: unknown parameter of model 'car' (known: L)"),
    ({"L": "long"}, "scenario.followers.car1.params.L: expected a finite number, got 'long'"),
    ({"L": -0.3}, "scenario.followers.car1.params.L: must be > 0, got -0.3"),
    ({"L": 0}, "scenario.followers.car1.params.L: must be > 0, got 0"),
    ({"L": math.inf}, "scenario.followers.car1.params.L: expected a finite number, got inf"),
    ({"L": True}, "scenario.followers.car1.params.L: expected a finite number, got True"),
    (0.3, "scenario.followers.car1.params: expected a table, got 0.3"),
])
def test_bad_follower_params_name_the_field(params, message) -> None:
    m = scenarios.shipped_mapping("mixed")
    m["followers"][0]["params"] = params
    with pytest.raises(scenarios.ScenarioError) as info:
        scenarios.from_mapping(m)
    assert str(info.value) == message


def test_a_diffdrive_follower_takes_no_model_params() -> None:
    m = scenarios.shipped_mapping("thesis")
    m["followers"][0]["params"] = {"m": 12.0}
    with pytest.raises(scenarios.ScenarioError, match=r"^scenario\.followers\.follower1\.params\.m: unknown "
                                                     r"parameter of model 'diffdrive'.*\[params\]"):
        scenarios.from_mapping(m)


def test_bad_params_exit_2_with_one_line(tmp_path, capsys) -> None:
    from flatsim.__main__ import main

    text = scenarios.load("mixed").to_toml().replace('model = "car"', 'model = "car"\nparams = { L = -1.0 }')
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["simulate", "--scenario", str(path), "--out", str(tmp_path / "out"), "--quick"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "followers.car1.params.L: must be > 0, got -1.0" in err[0]
    assert not (tmp_path / "out").exists()


def test_formation_model_params_by_model_or_per_follower() -> None:
    by_model = scenarios.formation(3, models=["car", "trailer", "car"], model_params={"car": {"L": 0.3}},
                                   controller="flatness")
    assert [f.params for f in by_model.followers] == [{"L": 0.3}, {}, {"L": 0.3}]
    each = scenarios.formation(2, models=["car", "trailer"], model_params=[{}, {"d1": 0.7}], controller="flatness")
    assert [f.params for f in each.followers] == [{}, {"d1": 0.7}]
    for bad, message in [
        ({"bus": {"L": 1.0}}, "scenario.formation.model_params.bus: no follower has this model (models: car, trailer)"),
        ({"car": {"d1": 1.0}}, "scenario.formation.model_params.car.d1: unknown parameter of model 'car'"),
        ([{"L": 0.3}], "scenario.formation.model_params: expected 2 tables (one per follower), got 1"),
        ([{}, {"d1": -1.0}], "scenario.formation.model_params[1].d1: must be > 0, got -1.0"),
    ]:
        with pytest.raises(scenarios.ScenarioError) as info:
            scenarios.formation(2, models=["car", "trailer"], model_params=bad, controller="flatness")
        assert str(info.value).startswith(message)
