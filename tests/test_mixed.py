"""A mixed team (issue 16, item 3): a differential-drive leader, followers of other models.

Fact: for a leader driving a straight line at constant speed and heading 0, the formation
reference of eqs 28-30 is the leader's position moved by ``-l (cos phi, sin phi)``, so a
follower that tracks it ends at separation ``l`` and bearing ``phi`` (eq 27 as the toolkit
measures it) and its position error decays like the slowest chosen pole. The followers are
the hand-written kinematic car of tests/test_model_runtime.py (relative degree 3) and the
extended kinematic unicycle of eq 37 through the generated maps (relative degree 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from flatsim import model
from flatsim.planning import FlatTrajectory
from flatsim.sim.mixed import Follower, simulate_team
from tests.test_model_runtime import HandCar


@dataclass(frozen=True)
class Unicycle:
    """The extended kinematic model of eq 37 through the generated maps (``kin_*``)."""

    name: str = "unicycle"
    state_names: tuple[str, ...] = ("x", "y", "theta", "v")
    input_names: tuple[str, ...] = ("u_bar", "omega")
    flat_order: int = 2
    relative_degree: int = 2
    limits: dict[str, float] = field(default_factory=dict)

    def dynamics(self, s, u, params=None):
        return model.kin_dynamics(s, u)

    def flat_to_state(self, jet, params=None):
        return model.kin_flat_to_state(jet)[0]

    def flat_to_input(self, jet, params=None):
        return model.kin_flat_to_state(jet)[1]

    def state_to_flat(self, s, params=None):
        return np.asarray(s, float)[..., :2]

    def limit_values(self, jet, params=None):
        return {}

    def state_to_jet(self, s, params=None):
        s = np.asarray(s, float)
        h = np.stack([np.cos(s[..., 2]), np.sin(s[..., 2])], -1)
        return np.stack([s[..., :2], s[..., 3:4] * h], -2)

    def decouple(self, s, w, params=None):
        return model.kin_decouple(s, w, 0.01)  # the scenario's epsilon (eq 38 regularised)


SPEED = 0.4


def _straight_line(duration: float) -> FlatTrajectory:
    coeffs = np.zeros((1, 2, 6))
    coeffs[0, 0, 1] = SPEED  # x = 0.4 t, y = 0
    return FlatTrajectory([0.0, duration], coeffs)


@pytest.fixture(scope="module")
def run():
    followers = [
        Follower("car1", HandCar(), (1.0, math.radians(30)), (-1.0, -1.5, -2.0),
                 x0=(-0.9, -0.45, 0.05, SPEED, 0.0, 0.0)),
        Follower("uni1", Unicycle(), (1.2, -math.radians(40)), (-1.0, -1.5),
                 x0=(-0.85, 0.85, -0.1, 0.3)),
    ]
    return simulate_team(_straight_line(14.0), followers, leader_x0=[0.0, 0.0, 0.0, SPEED], dt=0.01), followers


def test_mixed_team_keeps_its_formation(run) -> None:
    result, followers = run
    assert result.models == {"leader": "diffdrive", "car1": "hand_car", "uni1": "unicycle"}
    assert result.leader_pose[-1] == pytest.approx([SPEED * 14.0, 0.0, 0.0], abs=1e-9)  # on its plan
    for f in followers:
        l_des, phi_des = f.l_phi
        final = result.l_phi[f.name][-1]
        assert l_des - 1e-4 < final[0] < l_des + 1e-4
        assert phi_des - 1e-4 < final[1] < phi_des + 1e-4
        want = result.leader_pose[-1, :2] - l_des * np.array([math.cos(phi_des), math.sin(phi_des)])
        assert np.linalg.norm(result.positions[f.name][-1] - want) < 1e-4
        # the initial error is not small: the formation is restored, not merely kept
        assert abs(result.l_phi[f.name][0, 0] - l_des) + abs(result.l_phi[f.name][0, 1] - phi_des) > 0.02


def test_position_errors_decay_at_the_slowest_pole(run) -> None:
    """With exact decoupling the error is a sum of e^(p t): beyond the transient, over 2 s the
    error shrinks by e^(-1 * 2) (slowest pole -1) to within the faster modes' share."""
    result, followers = run
    t = result.time
    for f in followers:
        err = np.linalg.norm(result.references[f.name] - result.positions[f.name], axis=1)
        i, j = np.searchsorted(t, 6.0), np.searchsorted(t, 8.0)
        ratio = err[j] / err[i]
        assert math.exp(-2.0) * 0.9 < ratio < math.exp(-2.0) * 1.1


def test_a_scenario_naming_another_model_runs_through_the_mixed_runtime(monkeypatch, tmp_path) -> None:
    """``scenarios.formation(..., models=[...])`` with a model other than diffdrive goes to
    flatsim.sim.mixed from ``simulate.run``. With the eq 37 unicycle as that model and the
    default poles (-1, -1.5), i.e. rho0 = 1.5 and rho1 = 2.5, the followers move as the
    established team simulation moves differential-drive followers with those gains."""
    from flatsim import planning, scenarios, simulate
    from flatsim.sim import mixed

    uni = Unicycle()
    monkeypatch.setattr(planning.models, "model_names", lambda: ["diffdrive", "unicycle"])
    monkeypatch.setattr(mixed, "resolve", lambda m: uni if m == "unicycle" else m)
    gains = {"rho0_x": 1.5, "rho1_x": 2.5, "rho0_y": 1.5, "rho1_y": 2.5}
    common = {"duration": 6.0, "dt": 0.005, "flatness": gains}
    sc = scenarios.formation(2, controller="flatness", models=["unicycle", "unicycle"], **common)
    assert [f.model for f in sc.followers] == ["unicycle", "unicycle"]
    assert 'model = "unicycle"' in sc.to_toml()
    mixed_run = simulate.run(sc)
    assert mixed_run.metrics["mixed"]["models"]["follower1"] == "unicycle"
    plain = simulate.run(scenarios.formation(2, controller="flatness", **common), backend="numpy", check_step=False)
    for robot in ("leader", "follower1", "follower2"):
        got, want = mixed_run.states[robot], plain.states[robot]
        assert got.shape == want.shape
        assert np.max(np.abs(got[:, :2] - want[:, :2])) < 1e-4, robot
    from flatsim import report, results

    results.save(mixed_run, tmp_path / "mixed", figures=False, animation=False)  # the result folder as any run's
    assert sorted(p.name for p in (tmp_path / "mixed").iterdir()) == ["REPORT.md", "metrics.json", "timeseries.npz"]
    assert mixed_run.inputs["flatness"]["follower1"].shape == (len(mixed_run.time), 2)
    text = report.render(mixed_run, [])
    assert "## Mixed team" in text and "| follower1 | unicycle |" in text
    assert "## Mixed team" not in report.render(plain, [])
    err = mixed_run.metrics["controllers"]["flatness"]["follower2"]["distance_error"]["max"]
    assert err == pytest.approx(plain.metrics["controllers"]["flatness"]["follower2"]["distance_error"]["max"],
                                abs=1e-4)


def test_a_car_and_a_trailer_keep_the_formation_of_a_straight_line_leader() -> None:
    """The generated car and trailer (flatsim.models) behind a leader driving along x at 0.4 m/s:
    started 2-4 cm off, each ends at the analytic separation and bearing, its error decaying
    at the slowest pole (-1: e^-2 over 2 s)."""
    from flatsim import models

    car, trailer = models.get("car"), models.get("trailer")
    goal = {"car1": (0.8, math.radians(25)), "trailer1": (1.1, -math.radians(30))}
    followers = []
    for (name, mod), dy in zip((("car1", car), ("trailer1", trailer)), (0.03, -0.02), strict=True):
        l_des, phi_des = goal[name]
        pos = np.array([-l_des * math.cos(phi_des), -l_des * math.sin(phi_des) + dy])
        jet = np.array([pos, [SPEED, 0.0], [0.0, 0.0]])  # moving along x at the leader's speed, dy aside
        followers.append(Follower(name, mod, goal[name], (-1.0, -1.5, -2.0), tuple(mod.flat_to_tracking_state(jet))))
    run = simulate_team(_straight_line(12.0), followers, leader_x0=[0.0, 0.0, 0.0, SPEED], dt=0.01)
    assert run.models == {"leader": "diffdrive", "car1": "car", "trailer1": "trailer"}
    for name, (l_des, phi_des) in goal.items():
        final = run.l_phi[name][-1]
        assert l_des - 1e-4 < final[0] < l_des + 1e-4
        assert phi_des - 1e-4 < final[1] < phi_des + 1e-4
        start = run.l_phi[name][0]
        assert abs(start[0] - l_des) + abs(start[1] - phi_des) > 0.01  # it had to restore the formation
        err = np.linalg.norm(run.references[name] - run.positions[name], axis=1)
        i, j = np.searchsorted(run.time, 6.0), np.searchsorted(run.time, 8.0)
        assert math.exp(-2.0) * 0.9 < err[j] / err[i] < math.exp(-2.0) * 1.1


def test_the_shipped_mixed_scenario_names_a_car_and_a_trailer() -> None:
    from flatsim import scenarios

    sc = scenarios.load("mixed")
    assert [(f.name, f.model, f.poles) for f in sc.followers] == [("car1", "car", (-2.0, -2.5, -3.0)),
                                                                   ("trailer1", "trailer", (-2.0, -2.5, -3.0))]
    assert sc.controllers == ("flatness",) and sc.leader.planner == "rest_to_rest"
    assert scenarios.from_mapping(__import__("tomllib").loads(sc.to_toml())) == sc
    with pytest.raises(scenarios.ScenarioError, match=r"followers\[0\]\.poles: model 'car' has relative degree 3"):
        m = scenarios.shipped_mapping("mixed")
        m["followers"][0]["poles"] = [-1.0, -2.0]
        scenarios.from_mapping(m)
