"""Plant-side perturbations and the torque plant (issue 7, item 1)."""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np
import pytest

from flatsim import simulate
from flatsim.scenarios import ScenarioError, formation, from_mapping


def thesis(**changes) -> dict:
    base = tomllib.loads(resources.files("flatsim.scenarios").joinpath("thesis.toml").read_text())
    base.update(changes)
    return base


ZERO = {"disturbance": {"kind": "constant", "amplitude": [0.0, 0.0]}, "friction": {"viscous": 0.0, "coulomb": 0.0},
        "mismatch": {"m": 1.0, "I": 1.0, "b": 1.0, "d": 1.0, "r": 1.0}, "noise": {"pose": [0.0, 0.0, 0.0]}}


def test_perturbations_off_reproduce_the_nominal_run_exactly():
    a = simulate.run(from_mapping(thesis(duration=3.0)))
    b = simulate.run(from_mapping(thesis(duration=3.0, perturbations=ZERO)))
    for variant in a.scenario.controllers:
        for robot, st in a.states[variant].items():
            np.testing.assert_array_equal(st, b.states[variant][robot])


def test_constant_disturbance_is_rejected_by_the_measured_speed_law():
    """Leader held at the origin, equal wheel torques d pushing forward: no standing error.

    The disturbance is an acceleration a = 2 d / (m r) along the heading. The flatness law
    feeds back the measured speed v (u_bar = -rho1 v - rho0 x), and the inner loop drives
    v_dot = u_bar + k_v (v_c - v) + a with the compensator v_c' = u_bar. So w = v_c - v obeys
    w' = -k_v w - a, and x'' + rho1 x' + rho0 x = k_v w + a = a exp(-k_v t) from rest. For
    rho0 = 2, rho1 = 3, k_v = 20 the solution is
    x(t) = a / 342 (18 exp(-t) - 19 exp(-2 t) + exp(-20 t)) -> 0: the compensator integrates
    the disturbance away (the compensator-speed variant of the law kept rho1 a / (rho0 k_v)).
    """
    d, rho0, rho1, k_v = 0.01, 2.0, 3.0, 20.0
    sc = from_mapping({
        "duration": 20.0, "dt": 0.005, "plant": "torque", "controllers": ["flatness"], "control": {"inner_k_v": k_v},
        "leader": {"start": [0.0, 0.0, 0.0], "goal": [0.0, 0.0, 0.0],
                   "flatness": {"rho0_x": rho0, "rho1_x": rho1, "rho0_y": rho0, "rho1_y": rho1}},
        "perturbations": {"disturbance": {"kind": "constant", "amplitude": [d, d]}},
    })
    r = simulate.run(sc)
    p = sc.params
    a = 2 * d / (p.m * p.r)
    t = r.time
    x = a / 342 * (18 * np.exp(-t) - 19 * np.exp(-2 * t) + np.exp(-20 * t))
    st = r.states["leader"]
    assert np.max(np.abs(x)) > 1e-4  # the disturbance does push the robot
    np.testing.assert_allclose(st[:, 0], x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(st[:, 1:3], 0.0, atol=1e-12)
    assert abs(st[-1, 0]) < 1e-9


def test_seeded_perturbations_are_reproducible_across_backends():
    pert = {"disturbance": {"kind": "random", "amplitude": [0.01, 0.02]}, "seed": 7,
            "noise": {"pose": [0.001, 0.001, 0.002], "speed": 0.001}, "friction": {"viscous": 1e-3, "coulomb": 2e-3},
            "torque_limit": 0.05, "wheel_speed_limit": 30.0, "mismatch": {"m": 1.2, "d": 0.5}}
    sc = from_mapping(thesis(duration=1.0, plant="torque", perturbations=pert, controllers=["flatness", "pid"]))
    a, b, c = simulate.run(sc), simulate.run(sc, backend="numpy"), simulate.run(sc)
    for variant in sc.controllers:
        for robot in a.states[variant]:
            np.testing.assert_allclose(a.states[variant][robot], b.states[variant][robot], rtol=0, atol=1e-9)
            np.testing.assert_array_equal(a.states[variant][robot], c.states[variant][robot])
    other = simulate.run(from_mapping(thesis(duration=1.0, plant="torque", perturbations={**pert, "seed": 8},
                                             controllers=["flatness", "pid"])))
    assert not np.array_equal(other.states["flatness"]["follower1"], a.states["flatness"]["follower1"])


def test_torque_limit_is_respected_and_reported():
    """The saturated time is the time the recorded torque sits at the limit, and it is bounded by
    the run without the limit: there the controller asks for more than 0.02 N m for 1.97 s, so
    the limited follower, which falls further behind, is saturated at least that long, and at most
    for every recorded interval but the first (the torques start at rest)."""
    sc = from_mapping(thesis(duration=2.0, plant="torque", perturbations={"torque_limit": 0.02}))
    r = simulate.run(sc)
    for variant in sc.controllers:
        for tau in r.torques[variant].values():
            assert np.max(np.abs(tau)) <= 0.02 + 1e-15
    m = r.metrics["controllers"]["flatness"]["follower2"]["torque"]
    tau = np.abs(r.torques["flatness"]["follower2"]).max(axis=1)
    at_limit = float(np.sum(np.diff(r.time)[tau[:-1] >= 0.02 * (1 - 1e-9)]))
    assert m["max_abs"] == pytest.approx(0.02) and m["saturated_time"] == pytest.approx(at_limit, abs=1e-12)
    free = simulate.run(from_mapping(thesis(duration=2.0, plant="torque", controllers=["flatness"])))
    tau_free = np.abs(free.torques["flatness"]["follower2"]).max(axis=1)
    asked = float(np.sum(np.diff(free.time)[tau_free[:-1] > 0.02]))
    assert 1.0 < asked <= m["saturated_time"] <= 2.0 - (r.time[1] - r.time[0]) + 1e-12


def test_torque_plant_without_perturbations_tracks_exactly_from_exact_start():
    heading = float(np.arctan2(0.5, 1.5))
    sc = from_mapping({"duration": 15.0, "plant": "torque", "controllers": ["flatness"],
                       "leader": {"start": [0.0, 0.0, heading], "goal": [1.5, 0.5, 0.0],
                                  "flatness": {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0}}})
    r = simulate.run(sc)
    assert r.metrics["controllers"]["flatness"]["leader"]["position_error"]["max"] < 1e-9


@pytest.mark.parametrize("pert, field", [
    ({"disturbance": {"kind": "gust", "amplitude": [1, 1]}}, "scenario.perturbations.disturbance.kind"),
    ({"disturbance": {"kind": "sinusoid", "amplitude": [1, 1]}}, "scenario.perturbations.disturbance.frequency"),
    ({"friction": {"viscous": -1.0}}, "scenario.perturbations.friction.viscous"),
    ({"mismatch": {"mass": 1.1}}, "scenario.perturbations.mismatch.mass"),
    ({"torque_limit": 0.0}, "scenario.perturbations.torque_limit"),
    ({"noise": {"pose": [0.1, -0.1, 0.0]}}, "scenario.perturbations.noise.pose"),
])
def test_bad_perturbations_name_the_field(pert, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        from_mapping(thesis(plant="torque", perturbations=pert))


def test_torque_perturbations_need_the_torque_plant():
    with pytest.raises(ScenarioError, match="plant"):
        from_mapping(thesis(perturbations={"torque_limit": 0.1}))


def test_followers_receive_the_leader_state_delay_seconds_late():
    """With leader_delay = 0.25 s, each follower's eq 28 reference at t is built on the
    leader's pose at t - 0.25 s (before that, on its initial pose)."""
    delay = 0.25
    r = simulate.run(from_mapping(thesis(duration=3.0, perturbations={"leader_delay": delay})))
    d = int(round(delay / r.scenario.dt))
    for f in r.scenario.followers:
        for variant in ("flatness", "pid"):
            lead = r.states[variant]["leader"]
            past = np.vstack([np.repeat(lead[:1], d, axis=0), lead[:-d]])
            want = past[:, :2] - f.l * np.column_stack([np.cos(f.phi + past[:, 2]), np.sin(f.phi + past[:, 2])])
            np.testing.assert_allclose(r.references[variant][f.name], want, atol=1e-12)


def test_delay_and_noise_agree_across_backends():
    """A team started in formation on its plan (the thesis start spins the followers, and a
    spinning robot amplifies rounding differences beyond 1e-9). 1e-8: the followers wait
    0.1 s at rest for the delayed broadcast while pose noise drives the eq 38 inverse at
    v ~ eps, whose yaw command is 1/eps^2 sensitive to the measured speed (2.3e-9 measured)."""
    leader = {"start": [0.0, 0.0, float(np.arctan2(0.5, 1.5))], "goal": [1.5, 0.5, 0.0],
              "flatness": {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0}}
    sc = formation(2, "wedge", controller=["flatness", "pid"], duration=2.0, leader=leader, plant="torque",
                   perturbations={"leader_delay": 0.1, "noise": {"pose": [0.001, 0.001, 0.001]}, "seed": 3})
    a, b = simulate.run(sc), simulate.run(sc, backend="numpy")
    for variant in sc.controllers:
        for robot in a.states[variant]:
            np.testing.assert_allclose(a.states[variant][robot], b.states[variant][robot], rtol=0, atol=1e-8)
