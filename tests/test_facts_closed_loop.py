"""The closed loop of a team, by hand (issue 18, mutation shard of ``flatsim/sim/closed_loop.py``).

Tiny inputs, one robot or a leader and one follower, no integration: the rates of a robot
exactly on its reference are the reference's feedforward (eq 9 driven by eqs 37-39 with
zero error: ``x' = v cos theta``, ``theta' = omega = (x' y'' - y' x'') / v^2``, ``v_c' =
u_bar = (x' x'' + y' y'') / v``); the PID law (eq 68) on a hand-placed error; the open-loop
robot runs its nominal signals; a follower's reference is its parent's position minus
``l (cos(theta + phi), sin(theta + phi))`` (eq 27); the divergence check flags exactly what
its bound says. Every expected value is worked out by hand in the test.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flatsim import scenarios
from flatsim.backend import NumpyBackend
from flatsim.sim.closed_loop import (
    RK4_STABLE,
    RUNAWAY,
    ClosedLoop,
    DivergenceError,
    check_divergence,
    fastest_pole,
    follower_inputs,
    initial_state,
    laws_of,
    numpy_rate,
    robot_rates,
)
from flatsim.sim.layout import AUX, BC, EXO, KIND_FLATNESS, KIND_OPEN_LOOP, KIND_PID, NOMINAL, STATE, P, S
from flatsim.sim.plant import Plant
from flatsim.sim.team import build_team

B = NumpyBackend()
PARAMS = (2.0, 0.05, 0.3, 0.0, 0.05)  # m, I, b, d, r: only the torque plant reads them
KIN = Plant("kinematic", PARAMS, PARAMS, (5.0, 5.0), None, None, 0.0, 0.0)
TORQUE = Plant("torque", PARAMS, PARAMS, (5.0, 5.0), None, None, 0.0, 0.0)
EPS = 1e-9  # eq 38's regularisation, small enough not to show at 1e-12
ALL = frozenset({"open_loop", "flatness", "pid"})


def col(v: float) -> np.ndarray:
    return np.array([float(v)])


def params(kind: int, flat=(0.0, 0.0, 0.0, 0.0), pid=(0.0,) * 6, printed=0.0, l_phi=(0.0, 0.0), follow=0.0):
    row = np.zeros(P.size)
    row[P.masks.start + kind] = 1.0
    row[P.flat_gains] = flat
    row[P.pid_gains] = pid
    row[P.printed] = printed
    row[P.l_phi] = l_phi
    row[P.follow_reference] = follow
    return [col(v) for v in row]


def state(**values: float):
    X = [col(0.0) for _ in STATE]
    for name, v in values.items():
        X[STATE.index(name)] = col(v)
    return X


def rows(*pairs):
    return [[col(a), col(b)] for a, b in pairs]


def zeros(names):
    return [col(0.0) for _ in names]


def rates_of(X, ref, par, plant=KIN, nominal=None, exo=None, frame=None, lead=0.0, n_filter=10.0, laws=ALL):
    rates, aux, bc = robot_rates(B, X, ref, frame, col(lead), zeros(NOMINAL) if nominal is None else nominal,
                                 zeros(EXO) if exo is None else exo, par, col(EPS), col(n_filter), laws, plant)
    return (np.array([float(r[0]) for r in rates]), np.array([float(a[0]) for a in aux]),
            np.array([float(c[0]) for c in bc]))


# the unit-speed reference through the origin heading +x with F'' = (0.5, 1): omega = 1, u_bar = 0.5
CURVE = ((0.0, 0.0), (1.0, 0.0), (0.5, 1.0), (0.0, 0.0), (0.0, 0.0))


@pytest.mark.parametrize("laws", [frozenset({"flatness"}), ALL])
def test_a_flatness_robot_on_its_reference_gets_the_feedforward(laws):
    r, aux, bc = rates_of(state(v_c=1.0), rows(*CURVE), params(KIND_FLATNESS, flat=(4.0, 4.0, 9.0, 6.0)),
                          laws=laws)
    # x' = v cos 0, y' = v sin 0, theta' = omega, v_c' = u_bar; no PID states move
    np.testing.assert_allclose(r, [1.0, 0.0, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(aux, [1.0, 1.0, 0.0, 0.0, 0.0, 0.0], atol=1e-12)
    # on its reference a robot's own jet is the reference's: F, F', F'' = u_bar h + v omega n
    np.testing.assert_allclose(bc[BC.flat][:6], [0.0, 0.0, 1.0, 0.0, 0.5, 1.0], atol=1e-12)
    # F''' = (u_bar' - v omega^2) h + (2 u_bar omega + v omega') n equals the reference's (0, 0)
    np.testing.assert_allclose(bc[BC.flat][6:], [0.0, 0.0], atol=1e-12)
    assert bc[BC.heading][:2].tolist() == pytest.approx([0.0, 1.0], abs=1e-12)
    assert bc[BC.speed] == pytest.approx(1.0)
    # a leader (frame None) relays its own motion as the reference of its descendants
    np.testing.assert_allclose(bc[BC.ref_flat], bc[BC.flat], atol=0)
    np.testing.assert_allclose(bc[BC.ref_heading], bc[BC.heading], atol=0)


def test_a_follower_relays_the_reference_and_frame_it_was_given():
    ref = rows((1.0, 2.0), (1.0, 0.0), (0.5, 1.0), (0.0, 0.0), (0.0, 0.0))
    frame = [col(0.25), col(1.0), col(0.5), col(0.125)]
    _, _, bc = rates_of(state(x=1.0, y=2.0, v_c=1.0), ref, params(KIND_FLATNESS), frame=frame,
                        laws=frozenset({"flatness"}))
    np.testing.assert_allclose(bc[BC.ref_flat], [1.0, 2.0, 1.0, 0.0, 0.5, 1.0, 0.0, 0.0], atol=0)
    np.testing.assert_allclose(bc[BC.ref_heading], [0.25, 1.0, 0.5, 0.125], atol=0)
    np.testing.assert_allclose(bc[BC.flat][:2], [1.0, 2.0], atol=0)  # its own position is its pose


def test_a_robot_at_rest_on_a_resting_reference_does_not_move():
    for plant in (KIN, TORQUE):
        for kind in (KIND_FLATNESS, KIND_PID):
            r, aux, bc = rates_of(state(x=0.5, y=-1.0, theta=0.3), rows((0.5, -1.0), *[(0.0, 0.0)] * 4),
                                  params(kind, flat=(4.0, 4.0, 9.0, 6.0), pid=(1.0,) * 6), plant=plant)
            np.testing.assert_allclose(r, np.zeros(len(STATE)), atol=1e-12)
            np.testing.assert_allclose(aux, [0.0, 0.0, 0.5, -1.0, 0.0, 0.0], atol=1e-12)
            assert bc[BC.speed] == 0.0


def test_pid_law_on_a_hand_placed_error():
    # robot at the origin heading +y (theta = pi/2); reference at (0.1, 0.2): in the robot frame
    # e_x = 0.2 (ahead), e_y = -0.1 (to the right); reference moving at 2 m/s along +y
    th = math.pi / 2
    ref = rows((0.1, 0.2), (0.0, 2.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    X = state(theta=th, int_x=0.5, int_y=-0.25, filt_x=0.1, filt_y=0.0)
    kp_x, ki_x, kd_x, kp_y, ki_y, kd_y = 3.0, 2.0, 0.5, 4.0, 1.0, 0.25
    n_f = 10.0
    e_x, e_y = 0.2, -0.1
    D_x, D_y = n_f * (e_x - 0.1), n_f * (e_y - 0.0)
    pid_x = kp_x * e_x + ki_x * 0.5 + kd_x * D_x  # 0.6 + 1.0 + 0.5 = 2.1
    pid_y = kp_y * e_y + ki_y * -0.25 + kd_y * D_y  # -0.4 - 0.25 - 0.25 = -0.9
    gains = (kp_x, ki_x, kd_x, kp_y, ki_y, kd_y)
    for printed, lead in ((0.0, 0.0), (1.0, 1.5)):
        r, aux, bc = rates_of(X, ref, params(KIND_PID, pid=gains, printed=printed), lead=lead, n_filter=n_f,
                              laws=frozenset({"pid"}) if printed else ALL)
        v = lead * pid_x if printed else 2.0 + pid_x  # eq 68 as printed / |F_ref'| + PID_x
        omega = pid_y  # the reference does not turn
        np.testing.assert_allclose(r, [v * math.cos(th), v * math.sin(th), omega, 0.0, 0.0, 0.0,
                                       e_x, e_y, D_x, D_y], atol=1e-12)
        np.testing.assert_allclose(aux, [v, omega, 0.1, 0.2, 0.0, 0.0], atol=1e-12)
        assert bc[BC.speed] == pytest.approx(v, abs=1e-12)


def test_an_open_loop_robot_runs_its_nominal_signals():
    nominal = [col(v) for v in (2.0, 0.5, 0.25, 0.125, 3.0, -4.0, 0.0, 0.0)]
    th = math.pi / 3
    r, aux, bc = rates_of(state(x=1.0, theta=th), rows((7.0, 7.0), *[(1.0, 1.0)] * 4), params(KIND_OPEN_LOOP),
                          nominal=nominal)
    np.testing.assert_allclose(r, [2.0 * 0.5, 2.0 * math.sin(th), 0.5, 0.0, 0.0, 0.0, 0, 0, 0, 0], atol=1e-12)
    # the recorded reference is the nominal one, not the rows it was handed
    np.testing.assert_allclose(aux, [2.0, 0.5, 3.0, -4.0, 0.0, 0.0], atol=1e-12)
    # F'' = u_bar h + v omega n with h = (1/2, sqrt3/2), n = (-sqrt3/2, 1/2); theta'' = omega_dot
    h, n = np.array([0.5, math.sin(th)]), np.array([-math.sin(th), 0.5])
    np.testing.assert_allclose(bc[BC.flat][4:6], 0.25 * h + 2.0 * 0.5 * n, atol=1e-12)
    np.testing.assert_allclose(bc[BC.heading][:3], [th, 0.5, 0.125], atol=1e-12)
    assert bc[BC.speed] == 2.0


def test_the_controller_measures_the_noisy_pose_and_the_plant_moves_the_true_one():
    noisy = dataclasses.replace(KIN, noisy=True)
    nominal = [col(v) for v in (2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]
    exo = [col(v) for v in (0.0, 0.0, 0.5, -0.25, math.pi / 2, 0.0)]
    r, _, bc = rates_of(state(x=1.0), rows(*[(0.0, 0.0)] * 5), params(KIND_OPEN_LOOP), plant=noisy,
                        nominal=nominal, exo=exo)
    np.testing.assert_allclose(r[:3], [2.0, 0.0, 0.0], atol=1e-12)  # the true heading is 0
    np.testing.assert_allclose(bc[BC.flat][:4], [1.5, -0.25, 0.0, 2.0], atol=1e-12)  # measured heading pi/2
    _, _, clean = rates_of(state(x=1.0), rows(*[(0.0, 0.0)] * 5), params(KIND_OPEN_LOOP), nominal=nominal,
                           exo=exo)
    np.testing.assert_allclose(clean[BC.flat][:4], [1.0, 0.0, 2.0, 0.0], atol=1e-12)  # noise ignored


def test_torque_plant_flatness_reports_the_measured_speed():
    # moving straight at the reference's speed: the broadcast speed is v (+ noise), not v_c
    ref = rows((0.0, 0.0), (1.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    X = state(v=1.0, v_c=1.0)
    exo = [col(v) for v in (0.0, 0.0, 0.0, 0.0, 0.0, 0.25)]
    par = params(KIND_FLATNESS, flat=(4.0, 4.0, 9.0, 6.0))
    r, aux, bc = rates_of(X, ref, par, plant=TORQUE, exo=exo, laws=frozenset({"flatness"}))
    assert bc[BC.speed] == pytest.approx(1.0)  # not noisy: the noise column is not read
    np.testing.assert_allclose(r[:3], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(aux[:4], [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    _, aux_n, bc_n = rates_of(X, ref, par, plant=dataclasses.replace(TORQUE, noisy=True), exo=exo,
                              laws=frozenset({"flatness"}))
    assert bc_n[BC.speed] == pytest.approx(1.25)
    assert aux_n[0] == 1.0  # the recorded speed is the true one
    # the same robot with its compensator ahead of the measured speed: still reports v
    _, _, bc_c = rates_of(state(v=1.0, v_c=1.5), ref, par, plant=TORQUE, laws=frozenset({"flatness"}))
    assert bc_c[BC.speed] == pytest.approx(1.0)
    _, _, bc_k = rates_of(state(v=1.0, v_c=1.5), ref, par, plant=KIN, laws=frozenset({"flatness"}))
    assert bc_k[BC.speed] == pytest.approx(1.5)  # kinematic: v_c is the speed


def test_torque_limit_clips_the_recorded_torques():
    # a PID robot behind its reference: a forward speed error gives equal forward wheel torques
    ref = rows((1.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    par = params(KIND_PID, pid=(1.0, 0.0, 0.0, 1.0, 0.0, 0.0))
    _, free, _ = rates_of(state(), ref, par, plant=TORQUE)
    tau = free[4:]
    assert tau[0] == pytest.approx(tau[1]) and tau[0] > 0.0
    limit = tau[0] / 2
    _, clipped, _ = rates_of(state(), ref, par, plant=dataclasses.replace(TORQUE, torque_limit=limit))
    np.testing.assert_allclose(clipped[4:], [limit, limit], rtol=1e-15)
    _, loose, _ = rates_of(state(), ref, par, plant=dataclasses.replace(TORQUE, torque_limit=2 * tau[0]))
    np.testing.assert_allclose(loose[4:], tau, rtol=1e-15)


def test_follower_inputs_place_the_reference_behind_the_parent():
    # parent at (1, 2) heading pi/2 at 1.5 m/s; l = 0.5, phi = 0: the reference is 0.5 m behind it
    bc = [col(0.0) for _ in range(BC.size)]
    for k, v in zip(range(BC.flat.start, BC.flat.stop), (1.0, 2.0, 0.0, 1.5, 0.0, 0.0, 0.0, 0.0), strict=True):
        bc[k] = col(v)
    bc[BC.heading.start] = col(math.pi / 2)
    bc[BC.speed] = col(1.5)
    for k, v in zip(range(BC.ref_flat.start, BC.ref_flat.stop), (10.0, 20.0, 0.0, 1.5, 0, 0, 0, 0), strict=True):
        bc[k] = col(v)
    bc[BC.ref_heading.start] = col(math.pi)
    par = params(KIND_FLATNESS, l_phi=(0.5, 0.0))
    ref, frame, speed = follower_inputs(B, bc, par)
    assert float(speed[0]) == 1.5
    assert [float(ref[0][0][0]), float(ref[0][1][0])] == pytest.approx([1.0, 1.5])
    assert [float(ref[1][0][0]), float(ref[1][1][0])] == pytest.approx([0.0, 1.5])  # a straight run: same velocity
    assert float(frame[0][0]) == pytest.approx(math.pi / 2)
    # follow = "reference": built on the relayed reference (10, 20) and its frame heading pi
    ref_r, frame_r, _ = follower_inputs(B, bc, params(KIND_FLATNESS, l_phi=(0.5, 0.0), follow=1.0))
    assert [float(ref_r[0][0][0]), float(ref_r[0][1][0])] == pytest.approx([10.5, 20.0])
    assert float(frame_r[0][0]) == pytest.approx(math.pi)


def test_laws_of_names_the_kinds_present():
    assert laws_of(np.array([KIND_FLATNESS, KIND_FLATNESS])) == frozenset({"flatness"})
    assert laws_of(np.array([KIND_PID, KIND_OPEN_LOOP, KIND_PID])) == frozenset({"pid", "open_loop"})


def small(**overrides):
    return scenarios.formation(1, "column", spacing=0.5, topology="leader", controller=["flatness", "pid"],
                               **overrides)


def test_closed_loop_of_a_scenario():
    sc = dataclasses.replace(small(), duration=1.0, dt=0.3, record_dt=0.6)
    loop = ClosedLoop.of(sc)
    assert loop.n_steps == 3 and loop.h == pytest.approx(1.0 / 3.0)  # round(3.33) steps of 1/3 s
    assert sc.record_every == 2 and loop.record_every == 2
    assert loop.epsilon == sc.epsilon and loop.pid_filter == sc.pid_filter
    assert loop.plant.kind == sc.plant and loop.team.n == 4
    assert {"flatness", "pid"} <= loop.laws
    assert loop.delayed is False
    delayed = dataclasses.replace(sc.perturbations, leader_delay=0.1)
    assert ClosedLoop.of(dataclasses.replace(sc, perturbations=delayed)).delayed is True
    X0 = initial_state(loop.team)
    assert X0.shape == (4, len(STATE))
    np.testing.assert_array_equal(X0[:, S.pose], loop.team.start)
    np.testing.assert_array_equal(X0[:, 3:], 0.0)


def test_team_rate_moves_a_column_in_step():
    loop = ClosedLoop.of(small())
    team = loop.team
    rate = numpy_rate(loop)
    X = np.zeros((team.n, len(STATE)))
    X[:, S.v_c] = 1.0
    for i in range(team.n):  # leaders at (2, 3), followers 0.5 m behind, all heading +x
        X[i, 0] = 2.0 if team.robot[i] == "leader" else 1.5
        X[i, 1] = 3.0
    # the followers' laws: the flatness one uses v_c; the PID one |F_ref'| = the leader's speed
    plan = np.array([[2.0, 3.0], [1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    nominal = np.zeros((max(1, len(team.open_loop)), len(NOMINAL)))  # one row at least: the plan's snap
    Xd, aux = rate(X, plan, nominal, np.zeros((1, len(EXO))))
    np.testing.assert_allclose(Xd[:, 0], 1.0, atol=1e-9)
    np.testing.assert_allclose(Xd[:, 1:3], 0.0, atol=1e-9)
    np.testing.assert_allclose(aux[:, AUX.index("rx")], X[:, 0], atol=1e-12)
    np.testing.assert_allclose(aux[:, AUX.index("ry")], 3.0, atol=1e-12)
    # one exo row per robot gives the same; a delayed broadcast 1 m further back moves the reference
    Xd2, _ = rate(X, plan, nominal, np.zeros((team.n, len(EXO))))
    np.testing.assert_allclose(Xd2, Xd, atol=0)
    lead = [i for i in range(team.n) if team.robot[i] == "leader"]
    delayed = np.zeros((len(lead), BC.size))
    delayed[:, BC.flat.start:BC.flat.start + 4] = [1.0, 3.0, 1.0, 0.0]
    delayed[:, BC.speed] = 1.0
    _, aux_d = rate(X, plan, nominal, np.zeros((1, len(EXO))), delayed)
    follow = [i for i in range(team.n) if team.robot[i] != "leader"]
    np.testing.assert_allclose(aux_d[follow, AUX.index("rx")], 0.5, atol=1e-12)
    np.testing.assert_allclose(aux_d[lead, AUX.index("rx")], 2.0, atol=1e-12)


def _roots_max(r0: float, r1: float) -> float:
    # |roots| of s^2 + r1 s + r0: real pair (r1 + sqrt(r1^2 - 4 r0)) / 2 at most, else sqrt(r0)
    disc = r1 * r1 - 4 * r0
    return (abs(r1) + math.sqrt(disc)) / 2 if disc >= 0 else math.sqrt(r0)


def test_fastest_pole_by_hand():
    loop = ClosedLoop.of(small())
    team = loop.team
    flat = np.zeros((team.n, 4))
    pid = np.zeros((team.n, 6))
    i_f, i_p = team.index("flatness", "follower1"), team.index("pid", "follower1")
    kinds = team.kind.copy()
    kinds[:] = KIND_OPEN_LOOP
    kinds[i_f], kinds[i_p] = KIND_FLATNESS, KIND_PID
    flat[i_f] = [4.0, 5.0, 9.0, 6.0]  # roots -1, -4 and -3, -3: fastest 4
    pid[i_p] = [3.0, 0.0, 0.0, 2.0, 0.0, 0.0]  # kd = ki = 0: triangular, poles -kp, 0, -N
    t = dataclasses.replace(team, kind=kinds, flat_gains=flat, pid_gains=pid)
    assert _roots_max(4.0, 5.0) == 4.0
    assert fastest_pole(dataclasses.replace(loop, team=t, pid_filter=2.5)) == pytest.approx(4.0)
    assert fastest_pole(dataclasses.replace(loop, team=t, pid_filter=7.0)) == pytest.approx(7.0)
    flat[i_f] = [25.0, 2.0, 0.0, 0.0]  # complex pair, |s| = sqrt(25) = 5
    t2 = dataclasses.replace(team, kind=kinds, flat_gains=flat, pid_gains=pid)
    assert fastest_pole(dataclasses.replace(loop, team=t2, pid_filter=1.0)) == pytest.approx(5.0)
    t3 = dataclasses.replace(team, kind=np.full(team.n, KIND_OPEN_LOOP), flat_gains=flat, pid_gains=pid)
    assert fastest_pole(dataclasses.replace(loop, team=t3)) == 0.0
    torque = dataclasses.replace(loop.plant, kind="torque", inner_gains=(-12.0, 3.0))
    assert fastest_pole(dataclasses.replace(loop, team=t3, plant=torque)) == 12.0


def _bad(loop, X, t=0.5):
    with pytest.raises(DivergenceError) as err:
        check_divergence(loop, X, t)
    return str(err.value)


def test_check_divergence_names_the_robot_and_the_bound():
    loop = ClosedLoop.of(small())
    team = loop.team
    i = team.index("pid", "follower1")
    X = np.zeros((team.n, len(STATE)))
    check_divergence(loop, X, 0.5)  # a finite state at the origin passes
    X[i, 0] = RUNAWAY  # exactly at the bound passes
    X[i, 1] = -RUNAWAY
    X[i, S.v_c] = 1e12  # only positions have a bound
    check_divergence(loop, X, 0.5)
    X[i, 1] = -RUNAWAY * (1 + 1e-12)
    msg = _bad(loop, X)
    assert msg.startswith("run diverged: pid/follower1 has a position beyond 1e+06 m at t = 0.5 s; likely cause: ")
    assert "\n" not in msg
    X = np.zeros((team.n, len(STATE)))
    X[i, S.filt.start] = np.nan
    assert "pid/follower1 has a non-finite state at t = 0.5 s" in _bad(loop, X)
    X[i, S.filt.start] = np.inf
    assert "has a non-finite state" in _bad(loop, X)
    X[0, 0] = 2 * RUNAWAY  # the first bad robot in the layout is named
    assert f"{team.variant[0]}/{team.robot[0]} has a position beyond" in _bad(loop, X)


def test_check_divergence_over_time_and_its_cause():
    loop = ClosedLoop.of(small())
    team = loop.team
    Xt = np.zeros((3, team.n, len(STATE)))
    Xt[2, 1, 0] = np.nan
    Xt[2, 0, 0] = np.nan  # same time, the lower robot first
    msg = _bad(loop, Xt, np.array([0.0, 1.0, 2.0]))
    assert f"{team.variant[0]}/{team.robot[0]} has a non-finite state at t = 2 s" in msg
    pole = fastest_pole(loop)
    dt_max = RK4_STABLE / pole
    assert loop.h <= dt_max
    assert msg.endswith(f"an unstable closed loop (gains, perturbations or limits), not the step "
                        f"(dt = {loop.h:g} s <= {dt_max:.3g} s)")
    coarse = dataclasses.replace(loop, h=2 * dt_max)
    msg = _bad(coarse, Xt[2], 7.0)
    assert msg.endswith(f"likely cause: the step dt = {2 * dt_max:g} s exceeds RK4's stable limit {dt_max:.3g} s "
                        f"for the fastest closed-loop pole (about {pole:.3g} 1/s): lower dt")
    assert "at t = 7 s" in msg
    exact = dataclasses.replace(loop, h=dt_max)  # at the limit: not the step
    assert "not the step" in _bad(exact, Xt[2], 7.0)
    t3 = dataclasses.replace(team, kind=np.full(team.n, KIND_OPEN_LOOP))
    msg = _bad(dataclasses.replace(loop, team=t3, h=100.0), Xt[2], 7.0)
    assert msg.endswith("not the step (dt = 100 s <= inf s)")  # no pole: any step is stable


def test_the_broadcast_carries_the_reference_jerk_and_snap():
    # straight run along +x at 1 m/s with jerk (0.5, 0) and snap (0, 2): u_bar' = x''' = 0.5;
    # omega = (x'y'' - y'x'') / |F'|^2 has omega' = 0 and omega'' = x' y'''' = 2 here
    ref = rows((0.0, 0.0), (1.0, 0.0), (0.0, 0.0), (0.5, 0.0), (0.0, 2.0))
    _, _, bc = rates_of(state(v_c=1.0), ref, params(KIND_FLATNESS, flat=(4.0, 4.0, 9.0, 6.0)),
                        laws=frozenset({"flatness"}))
    np.testing.assert_allclose(bc[BC.flat][6:], [0.5, 0.0], atol=1e-12)  # (u_bar' - v omega^2) h
    np.testing.assert_allclose(bc[BC.heading], [0.0, 0.0, 0.0, 2.0], atol=1e-12)


def test_negative_torques_are_clipped_from_below():
    ref = rows((-1.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))  # the reference behind it
    par = params(KIND_PID, pid=(1.0, 0.0, 0.0, 1.0, 0.0, 0.0))
    _, free, _ = rates_of(state(), ref, par, plant=TORQUE)
    assert free[4] == pytest.approx(free[5]) and free[4] < 0.0
    limit = -free[4] / 2
    _, clipped, _ = rates_of(state(), ref, par, plant=dataclasses.replace(TORQUE, torque_limit=limit))
    np.testing.assert_allclose(clipped[4:], [-limit, -limit], rtol=1e-15)


def test_friction_does_nothing_at_rest():
    # wheel speeds zero: viscous -c w and Coulomb tanh(w / w0) torques both vanish
    rough = dataclasses.replace(TORQUE, viscous=0.5, coulomb=0.1, wheel_speed_limit=3.0)
    r, _, _ = rates_of(state(x=0.5, y=-1.0), rows((0.5, -1.0), *[(0.0, 0.0)] * 4),
                       params(KIND_PID, pid=(1.0,) * 6), plant=rough)
    np.testing.assert_allclose(r, np.zeros(len(STATE)), atol=1e-12)


def test_closed_loop_of_keeps_a_given_team():
    sc = small()
    team = build_team(sc)
    other = dataclasses.replace(team, kind=np.full(team.n, KIND_OPEN_LOOP))
    assert ClosedLoop.of(sc, other).team is other
    assert ClosedLoop.of(sc).team.kind.tolist() == team.kind.tolist()


def _column_state(team, y_of=None):
    X = np.zeros((team.n, len(STATE)))
    X[:, S.v_c] = 1.0
    for i, r in enumerate(team.robot):
        X[i, 0] = 2.0 - 0.5 * (0 if r == "leader" else int(r.removeprefix("follower")))
        X[i, 1] = 3.0 if y_of is None else y_of.get(r, 3.0)
    return X


PLAN = np.array([[2.0, 3.0], [1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])


def test_measurement_noise_per_robot_and_shared():
    loop = ClosedLoop.of(small())
    team = loop.team
    loop = dataclasses.replace(loop, plant=dataclasses.replace(loop.plant, noisy=True))
    rate = numpy_rate(loop)
    X = _column_state(team)
    nominal = np.zeros((1, len(NOMINAL)))
    lead = [i for i, r in enumerate(team.robot) if r == "leader"]
    i_f, i_p = team.index("flatness", "follower1"), team.index("pid", "follower1")
    # the leaders alone measure themselves 0.25 m ahead: the followers' references move with them
    exo = np.zeros((team.n, len(EXO)))
    exo[lead, 2] = 0.25
    Xd, aux = rate(X, PLAN, nominal, exo)
    np.testing.assert_allclose(aux[[i_f, i_p], AUX.index("rx")], 1.75, atol=1e-12)
    # PID follower 0.25 m behind its reference: v = |F_ref'| + kp e + kd N (e - 0) (eq 68)
    kp, _, kd = team.pid_gains[i_p, :3]
    assert Xd[i_p, 0] == pytest.approx(1.0 + 0.25 * (kp + kd * loop.pid_filter), rel=1e-12)
    # every robot measures itself 0.25 m ahead (one shared row): the followers are on their references
    Xd, aux = rate(X, PLAN, nominal, np.array([[0.0, 0.0, 0.25, 0.0, 0.0, 0.0]]))
    assert Xd[i_p, 0] == pytest.approx(1.0, rel=1e-12)
    # the flatness leader, 0.25 m ahead of its plan, decelerates by rho0_x 0.25 (eqs 55-56); the
    # flatness follower, on its reference, follows that acceleration (the reference's F'')
    i_l = team.index("flatness", "leader")
    assert Xd[i_l, S.v_c] == pytest.approx(-0.25 * team.flat_gains[i_l, 0], rel=1e-12)
    assert Xd[i_f, S.v_c] == pytest.approx(-0.25 * team.flat_gains[i_l, 0], rel=1e-12)
    np.testing.assert_allclose(aux[[i_f, i_p], AUX.index("rx")], 1.75, atol=1e-12)
    np.testing.assert_allclose(aux[lead, AUX.index("rx")], 2.0, atol=1e-12)


def test_follow_reference_down_a_chain_rests_on_the_relayed_reference():
    sc = scenarios.formation(2, "column", spacing=0.5, topology="chain", controller=["flatness"], follow="reference")
    loop = ClosedLoop.of(sc)
    team = loop.team
    X = _column_state(team, {"follower1": 4.0})  # follower1 1 m off to the left of its reference
    _, aux = numpy_rate(loop)(X, PLAN, np.zeros((1, len(NOMINAL))), np.zeros((1, len(EXO))))
    f1, f2 = team.index("flatness", "follower1"), team.index("flatness", "follower2")
    # follower2's reference: the leader's (2, 3) less two offsets of 0.5 m along +x, not follower1's pose
    np.testing.assert_allclose(aux[[f1, f2]][:, 2:4], [[1.5, 3.0], [1.0, 3.0]], atol=1e-12)


def test_open_loop_robots_run_their_nominal_rows():
    loop = ClosedLoop.of(small())
    team = dataclasses.replace(loop.team, kind=np.full(loop.team.n, KIND_OPEN_LOOP))
    loop = dataclasses.replace(loop, team=team)
    nominal = np.zeros((team.n, len(NOMINAL)))
    nominal[:, 0] = 2.0  # v
    nominal[:, 1] = 0.5  # omega
    nominal[:, 4] = np.arange(team.n)  # x_ref: the robot's row
    nominal[:, 5] = -1.0
    Xd, aux = numpy_rate(loop)(_column_state(team), PLAN, nominal, np.zeros((1, len(EXO))))
    np.testing.assert_allclose(Xd[:, :3], np.tile([2.0, 0.0, 0.5], (team.n, 1)), atol=1e-12)
    np.testing.assert_allclose(aux[:, 2], np.arange(team.n), atol=0)
    np.testing.assert_allclose(aux[:, 3], -1.0, atol=0)


def test_a_pid_pole_from_its_characteristic_polynomial():
    # e' = -(kp e + ki I + kd N (e - z)), I' = e, z' = N (e - z): by hand,
    # det(sI - A) = s^3 + (N + kp + kd N) s^2 + (kp N + ki) s + ki N
    loop = ClosedLoop.of(small())
    team = loop.team
    i_p = team.index("pid", "follower1")
    kinds = np.full(team.n, KIND_OPEN_LOOP)
    kinds[i_p] = KIND_PID
    kp, ki, kd, n_f = 2.0, 3.0, 0.5, 4.0
    pid = np.zeros((team.n, 6))
    pid[i_p, :3] = kp, ki, kd  # the y channel all zero: poles 0, 0, -N
    t = dataclasses.replace(team, kind=kinds, pid_gains=pid)
    char = [1.0, n_f + kp + kd * n_f, kp * n_f + ki, ki * n_f]  # s^3 + 8 s^2 + 11 s + 12
    expected = max(abs(np.roots(char)))
    assert expected > n_f
    assert fastest_pole(dataclasses.replace(loop, team=t, pid_filter=n_f)) == pytest.approx(expected, rel=1e-12)
    pid[i_p] = [0.0, 0.0, 0.0, kp, ki, kd]  # the same gains on the y channel
    t = dataclasses.replace(team, kind=kinds, pid_gains=pid)
    assert fastest_pole(dataclasses.replace(loop, team=t, pid_filter=n_f)) == pytest.approx(expected, rel=1e-12)


def test_check_divergence_bounds_positions_only_and_slow_poles():
    loop = ClosedLoop.of(small())
    team = loop.team
    X = np.zeros((team.n, len(STATE)))
    X[0, 2] = 2 * RUNAWAY  # a heading of 2e6 rad is no runaway
    check_divergence(loop, X, 0.0)
    # one flatness robot with s^2 + s + 0.25 = (s + 0.5)^2: pole 0.5 1/s, stable steps up to 5.57 s
    flat = np.zeros((team.n, 4))
    flat[0] = [0.25, 1.0, 0.25, 1.0]
    kinds = np.full(team.n, KIND_OPEN_LOOP)
    kinds[0] = KIND_FLATNESS
    slow = dataclasses.replace(loop, team=dataclasses.replace(team, kind=kinds, flat_gains=flat), h=10.0)
    assert fastest_pole(slow) == pytest.approx(0.5)
    X[0, 0] = np.nan
    assert "the step dt = 10 s exceeds RK4's stable limit 5.57 s" in _bad(slow, X)
    # three states and two times: a late state is reported at the last time given
    Xt = np.zeros((3, team.n, len(STATE)))
    Xt[2, 0, 0] = np.nan
    assert "at t = 1 s" in _bad(loop, Xt, np.array([0.0, 1.0]))


def test_the_plan_snap_reaches_the_second_follower_of_a_chain():
    # leader heading +y at 1 m/s, snap (-s, 0): theta_j''' = x' y'''' - y' x'''' = s (the first
    # derivatives of the heading vanish). Follower1 0.5 m behind: its reference jerk gains
    # -l theta_j''' n, so on its reference its omega' = -l s; follower2's reference acceleration
    # gains -l theta_1'' n = l^2 s n, so on its reference it turns at omega = l^2 s = 0.25 s.
    s = 4.0
    sc = scenarios.formation(2, "column", spacing=0.5, topology="chain", controller=["flatness"])
    loop = dataclasses.replace(ClosedLoop.of(sc), epsilon=EPS)  # eq 38's 1/v unregularised at 1 m/s
    team = loop.team
    X = np.zeros((team.n, len(STATE)))
    X[:, S.v_c] = 1.0
    X[:, 2] = math.pi / 2
    for i, r in enumerate(team.robot):
        X[i, 1] = -0.5 * (0 if r == "leader" else int(r.removeprefix("follower")))
    plan = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    nominal = np.zeros((1, len(NOMINAL)))
    nominal[0, 6:8] = [-s, 0.0]
    Xd, _ = numpy_rate(loop)(X, plan, nominal, np.zeros((1, len(EXO))))
    f1, f2 = team.index("flatness", "follower1"), team.index("flatness", "follower2")
    assert Xd[f1, 2] == pytest.approx(0.0, abs=1e-12)
    assert Xd[f2, 2] == pytest.approx(0.25 * s, rel=1e-12)
    nominal[0, 6:8] = [0.0, s]  # a snap along the path does not turn anyone
    Xd, _ = numpy_rate(loop)(X, plan, nominal, np.zeros((1, len(EXO))))
    assert Xd[f2, 2] == pytest.approx(0.0, abs=1e-12)


def test_the_casadi_graph_of_two_torque_robots_gives_the_numpy_rates():
    # the same expressions on both backends (the CasADi graph is built from robot_rates)
    import casadi as ca

    from flatsim.backend import CasadiBackend

    X = [np.array([0.1, -0.2]) for _ in STATE]
    X[S.v] = np.array([1.0, 0.5])
    ref = [[np.array([0.3, 0.1]), np.array([0.2, 0.0])] for _ in range(5)]
    par = [np.concatenate([c, c]) for c in params(KIND_PID, pid=(1.0, 0.5, 0.1, 2.0, 0.2, 0.05))]

    def two(v: float) -> np.ndarray:
        return np.array([v, v])

    def rates(backend):
        r, aux, _ = robot_rates(backend, X, ref, None, two(0.0), [two(0.0) for _ in NOMINAL],
                                [two(0.0) for _ in EXO], par, two(EPS), two(10.0), ALL,
                                dataclasses.replace(TORQUE, actual=(2.5, 0.06, 0.3, 0.01, 0.05)))
        return r, aux

    (rc, ac), (rn, an) = rates(CasadiBackend()), rates(B)
    for c, n in zip([*rc, *ac], [*rn, *an], strict=True):
        np.testing.assert_allclose(np.array(ca.evalf(c)).ravel(), np.broadcast_to(n, (2,)), rtol=1e-12, atol=1e-15)
