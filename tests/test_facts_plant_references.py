"""The plant cascade and the references against independent facts (issue 18, shards of plant.py, references.py).

Plant: the inner loop's torques, fed to the model (eqs 20-24), give back the accelerations
it asked for (eq 19 inverted); saturation, the speed limit, disturbances and friction act
in that order with their hand values. References: eq 39 on a circle (``v = R w``,
``omega = w``) and, on any path, ``omega`` and ``omega'`` equal to the numerical
derivatives of the heading ``atan2(F'_y, F'_x)``; a follower behind a leader on a straight
plan has the leader's speed and the offset position of eq 28.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flatsim import model, scenarios
from flatsim.backend import NumpyBackend
from flatsim.sim import plant as pl
from flatsim.sim import references as rf
from flatsim.sim.layout import BC, NOMINAL, N
from flatsim.sim.team import build_team

B = NumpyBackend()
TABLE3 = (11.0, 0.4136, 0.1, 0.04, 0.025)


def _cols(*v: float) -> list[np.ndarray]:
    return [np.array([x]) for x in v]


# ---------------------------------------------------------------- plant

def test_plant_for_applies_the_mismatch_to_the_robot_only():
    sc = scenarios.load("thesis")
    pert = dataclasses.replace(sc.perturbations, mismatch=(1.1, 0.9, 1.0, 2.0, 0.5), torque_limit=0.3,
                               wheel_speed_limit=20.0, viscous=0.01, coulomb=0.002)
    p = pl.plant_for(dataclasses.replace(sc, perturbations=pert))
    assert p.nominal == pytest.approx(TABLE3) and p.actual == pytest.approx((12.1, 0.37224, 0.1, 0.08, 0.0125))
    assert (p.torque_limit, p.wheel_speed_limit, p.viscous, p.coulomb) == (0.3, 20.0, 0.01, 0.002)
    assert p.kind == sc.plant and p.inner_gains == sc.inner_gains and p.noisy is False
    for noise in ({"noise_pose": (0.0, 0.0, 0.01)}, {"noise_speed": 0.001}):
        noisy = pl.plant_for(dataclasses.replace(sc, perturbations=dataclasses.replace(sc.perturbations, **noise)))
        assert noisy.noisy is True


def test_inner_loop_torques_give_the_requested_accelerations():
    state = _cols(0.3, -0.2, 0.5, 0.4, 0.1)
    gains = (5.0, 7.0)
    tau = pl.inner_loop_torques(B, _cols(*TABLE3), state, np.array([0.6]), np.array([0.3]), np.array([0.05]),
                                np.array([-0.02]), gains)
    rates = model.dynamics(np.array([s[0] for s in state]), np.array([t[0] for t in tau]))
    # v_dot = u_bar + k_v (v_cmd - v), omega_dot = omega_dot_ff + k_omega (omega_cmd - omega)
    np.testing.assert_allclose(rates[3:], [0.05 + 5.0 * (0.6 - 0.4), -0.02 + 7.0 * (0.3 - 0.1)], rtol=1e-12)


def _plant(**kw) -> pl.Plant:
    base = {"kind": "torque", "nominal": TABLE3, "actual": TABLE3, "inner_gains": (1.0, 1.0), "torque_limit": None,
            "wheel_speed_limit": None, "viscous": 0.0, "coulomb": 0.0}
    return pl.Plant(**{**base, **kw})


def _tau(plant: pl.Plant, v: float, w: float, command: tuple[float, float], exo=(0.0, 0.0)) -> list[float]:
    out = pl.wheel_torques(B, plant, _cols(0, 0, 0, v, w), _cols(*command), _cols(*exo, 0, 0, 0, 0))
    return [float(t[0]) for t in out]


def test_wheel_torques_pass_through_plus_disturbance():
    assert _tau(_plant(), 0.5, 0.1, (0.2, -0.1), (0.01, 0.02)) == pytest.approx([0.21, -0.08], abs=1e-15)


def test_saturation_comes_before_the_disturbance():
    assert _tau(_plant(torque_limit=0.5), 0.0, 0.0, (1.0, -2.0), (0.2, 0.0)) == pytest.approx([0.7, -0.5])
    assert _tau(_plant(torque_limit=0.5), 0.0, 0.0, (0.3, -0.4)) == pytest.approx([0.3, -0.4])


def test_speed_limit_cuts_only_torque_that_pushes_a_wheel_faster():
    # v = 1 m/s: each wheel at 1 / r = 40 rad/s, above a limit of 30
    lim = _plant(wheel_speed_limit=30.0)
    assert _tau(lim, 1.0, 0.0, (0.2, -0.3)) == pytest.approx([0.0, -0.3])  # braking torque still acts
    assert _tau(lim, -1.0, 0.0, (0.2, -0.3)) == pytest.approx([0.2, 0.0])  # reversing at -40 rad/s
    assert _tau(lim, 0.5, 0.0, (0.2, 0.2)) == pytest.approx([0.2, 0.2])  # 20 rad/s: below the limit
    # turning on the spot: omega = 100 rad/s gives wheels at +-b omega / r = +-400 rad/s
    assert _tau(_plant(wheel_speed_limit=30.0), 0.0, 100.0, (0.1, 0.1)) == pytest.approx([0.0, 0.1])
    # the limit acts on the robot's actual radius: r = 0.05 halves the wheel speed to 20 rad/s
    actual = (11.0, 0.4136, 0.1, 0.04, 0.05)
    assert _tau(_plant(wheel_speed_limit=30.0, actual=actual), 1.0, 0.0, (0.2, 0.2)) == pytest.approx([0.2, 0.2])


def test_friction_is_viscous_plus_smoothed_coulomb_after_the_disturbance():
    w = 1.0 / 0.025  # both wheels at 40 rad/s
    got = _tau(_plant(viscous=0.001, coulomb=0.002), 1.0, 0.0, (0.1, 0.1), (0.05, 0.0))
    assert got == pytest.approx([0.15 - 0.001 * w - 0.002, 0.1 - 0.001 * w - 0.002], rel=1e-12)  # tanh(4000) = 1
    slow = 0.005 * 0.025  # wheels at 0.005 rad/s: the smooth sign is tanh(0.5)
    got = _tau(_plant(coulomb=0.002), slow, 0.0, (0.0, 0.0))
    assert got == pytest.approx([-0.002 * math.tanh(0.5)] * 2, rel=1e-12)
    assert _tau(_plant(viscous=0.01), -1.0, 0.0, (0.0, 0.0)) == pytest.approx([0.4, 0.4])


# ---------------------------------------------------------------- references

def test_heading_jet_columns():
    state = np.array([[0, 0, 0.3, 1.0, 0.2], [0, 0, 0.4, 1.0, 0.25]])
    rate = np.array([[0, 0, 0, 0, 0.7], [0, 0, 0, 0, 0.8]])
    np.testing.assert_array_equal(rf.heading_jet(state, rate), [[0.3, 0.2, 0.7, 0.0], [0.4, 0.25, 0.8, 0.0]])


def test_fill_rest_continues_from_the_nearest_moving_instant():
    v = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    np.testing.assert_array_equal(rf._fill_rest(v, np.array([0, 1, 0, 0, 1], bool)), [2, 2, 2, 5, 5])
    np.testing.assert_array_equal(rf._fill_rest(v, np.array([1, 0, 0, 0, 1], bool)), [1, 1, 5, 5, 5])  # tie: after
    np.testing.assert_array_equal(rf._fill_rest(v, np.array([0, 0, 0, 1, 0], bool)), [4, 4, 4, 4, 4])
    np.testing.assert_array_equal(rf._fill_rest(v, np.ones(5, bool)), v)
    np.testing.assert_array_equal(rf._fill_rest(v, np.zeros(5, bool)), np.zeros(5))
    # a gap after two moving instants: the nearer one before it, not the one before that
    np.testing.assert_array_equal(rf._fill_rest(np.arange(1.0, 7.0), np.array([1, 1, 0, 0, 0, 1], bool)),
                                  [1, 2, 2, 6, 6, 6])


def test_nominal_inputs_on_a_circle():
    R, w = 2.0, 0.5
    t = np.linspace(0, 3, 7)
    c, s = np.cos(w * t), np.sin(w * t)
    rows = np.stack([np.column_stack([R * c, R * s]), np.column_stack([-R * w * s, R * w * c]),
                     np.column_stack([-R * w**2 * c, -R * w**2 * s]), np.column_stack([R * w**3 * s, -R * w**3 * c])],
                    axis=1)
    np.testing.assert_allclose(rf.nominal_inputs(rows), np.tile([R * w, w, 0.0, 0.0], (7, 1)), atol=1e-14)


def _poly_rows(t: np.ndarray) -> np.ndarray:
    """F = (t + t^2, 0.5 t^2 - 0.2 t^3) and three derivatives."""
    return np.stack([np.column_stack([t + t**2, 0.5 * t**2 - 0.2 * t**3]), np.column_stack([1 + 2 * t, t - 0.6 * t**2]),
                     np.column_stack([2 + 0 * t, 1 - 1.2 * t]), np.column_stack([0 * t, -1.2 + 0 * t])], axis=1)


def test_nominal_inputs_are_the_heading_derivatives_on_any_path():
    t, h = np.array([0.3, 1.0, 2.0]), 1e-4
    got = rf.nominal_inputs(_poly_rows(t))

    def heading(tt):
        r = _poly_rows(tt)
        return np.arctan2(r[:, 1, 1], r[:, 1, 0])

    def speed(tt):
        return np.linalg.norm(_poly_rows(tt)[:, 1], axis=1)

    np.testing.assert_allclose(got[:, 0], speed(t), rtol=1e-14)
    np.testing.assert_allclose(got[:, 1], (heading(t + h) - heading(t - h)) / (2 * h), rtol=1e-7)
    np.testing.assert_allclose(got[:, 2], (speed(t + h) - speed(t - h)) / (2 * h), rtol=1e-7)
    np.testing.assert_allclose(got[:, 3], (heading(t + h) - 2 * heading(t) + heading(t - h)) / h**2, rtol=1e-5)


def test_nominal_inputs_at_rest_instants():
    # F' = 0 at t = 0 (a start from rest), moving after: v = 0, the rest continued from the next instant
    t = np.array([0.0, 0.1, 0.2])
    rows = np.stack([np.column_stack([t**2, t**3]), np.column_stack([2 * t, 3 * t**2]),
                     np.column_stack([2 + 0 * t, 6 * t]), np.column_stack([0 * t, 6 + 0 * t])], axis=1)
    got = rf.nominal_inputs(rows)
    assert got[0, 0] == 0.0 and np.all(np.isfinite(got))
    np.testing.assert_array_equal(got[0, 1:], got[1, 1:])
    # a speed of 5e-7 m/s is at rest (below 1e-6 m/s) even when the top speed is 1 m/s
    slow = rows.copy()
    slow[0, 1] = [5e-7, 0.0]
    got = rf.nominal_inputs(slow)
    np.testing.assert_array_equal(got[0, 1:], got[1, 1:])
    assert got[0, 0] == 5e-7
    # relative: with a top speed of 4177 m/s, 3e-6 m/s is at rest too (below 1e-9 of it, above 1e-6)
    fast = slow * np.array([1, 1e4, 1e4, 1e4])[:, None]
    fast[0, 1] = [3e-6, 0.0]
    got = rf.nominal_inputs(fast)
    np.testing.assert_array_equal(got[0, 1:], got[1, 1:])
    # and 2e-6 m/s with a top speed of 1 m/s is moving: its own heading rate (eq 39), not the next one's
    moving = rows.copy()
    moving[0, 1] = [2e-6, 0.0]
    got = rf.nominal_inputs(moving)
    assert got[0, 1] == 0.0  # (F' x F'') / |F'|^2 with F' = (2e-6, 0), F'' = (2, 0)
    assert got[1, 1] == pytest.approx((0.2 * 0.6 - 0.03 * 2) / (0.2**2 + 0.03**2), rel=1e-12)


@pytest.mark.parametrize("mass", [11.0, 22.0])
def test_open_loop_follower_on_a_straight_plan_keeps_the_leader_speed_at_its_offset(mass):
    sc = scenarios.load("thesis")
    sc = dataclasses.replace(sc, controllers=("open_loop",), params=dataclasses.replace(sc.params, m=mass))
    team = build_team(sc)
    traj = rf.plan_for(sc)
    t = np.array([0.0, 3.0, 7.5, 15.0])
    out = rf.open_loop_signals(team, traj, t, sc.params)
    assert out.shape == (4, len(team.open_loop), len(NOMINAL))
    d, T = np.array([1.5, 0.5]), 15.0
    tau = t / T
    speed = np.linalg.norm(d) * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
    accel = np.linalg.norm(d) * (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2
    snap = np.outer((-360 + 720 * tau) / T**4, d)
    heading = math.atan2(0.5, 1.5)
    for j, i in enumerate(team.open_loop):
        np.testing.assert_allclose(out[:, j, N.plan_snap], snap, atol=1e-15)
        np.testing.assert_allclose(out[:, j, 1], 0.0, atol=1e-12)     # a straight line: no turn
        np.testing.assert_allclose(out[:, j, 3], 0.0, atol=1e-12)
        if team.parent[i] < 0:
            np.testing.assert_allclose(out[:, j, 2], accel, atol=1e-12)  # the plan's own rates, rests included
            np.testing.assert_allclose(out[:, j, 0], speed, atol=1e-12)
            lead = traj.eval(t, 0)[:, 0]
            np.testing.assert_allclose(out[:, j, 4:6], lead, atol=1e-12)
        else:
            l, phi = team.l_phi[i]  # noqa: E741
            np.testing.assert_allclose(out[:, j, 0], speed, atol=1e-12)  # at rest (t = 0, T) v = 0
            np.testing.assert_allclose(out[1:3, j, 2], accel[1:3], atol=1e-12)  # rests: continued (eq 39 is 0/0)
            lead = traj.eval(t, 0)[:, 0]
            offset = l * np.array([math.cos(phi + heading), math.sin(phi + heading)])
            np.testing.assert_allclose(out[:, j, 4:6], lead - offset, atol=1e-12)  # eq 28, leader's heading


def test_follower_reference_builds_on_own_motion_or_on_the_relayed_reference():
    bc = [np.zeros(2) for _ in range(BC.size)]
    own = [1.0, 2.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]      # at (1, 2) moving along +x at 0.5 m/s
    relayed = [3.0, 4.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0]  # its reference at (3, 4) moving along +y
    for k in range(8):
        bc[BC.flat.start + k] = np.array([own[k], own[k]])
        bc[BC.ref_flat.start + k] = np.array([relayed[k], relayed[k]])
    bc[BC.heading.start] = np.array([0.3, 0.3])
    bc[BC.ref_heading.start] = np.array([math.pi / 2, math.pi / 2])
    ref, frame = rf.follower_reference(B, bc, np.array([1.0, 1.0]), np.array([0.0, 0.0]), np.array([0.0, 1.0]))
    # pose: 1 m behind (1, 2) along heading 0.3; reference: 1 m behind (3, 4) along pi/2
    np.testing.assert_allclose([ref[0][0][0], ref[0][1][0]], [1 - math.cos(0.3), 2 - math.sin(0.3)], atol=1e-15)
    np.testing.assert_allclose([ref[0][0][1], ref[0][1][1]], [3.0, 3.0], atol=1e-15)
    np.testing.assert_allclose([ref[1][0][0], ref[1][1][0]], [0.5, 0.0], atol=1e-15)
    np.testing.assert_allclose([ref[1][0][1], ref[1][1][1]], [0.0, 0.5], atol=1e-15)
    assert len(ref) == 4 and [f[1] for f in frame] == pytest.approx([math.pi / 2, 0, 0, 0])
    assert [f[0] for f in frame] == pytest.approx([0.3, 0, 0, 0])
