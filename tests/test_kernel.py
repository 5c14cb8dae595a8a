"""The fused per-robot RK4 kernel (issue 14, item 1): same closed loop as the NumPy reference.

Agreement is against the NumPy backend, which steps the same laws through
:func:`flatsim.integrate.rk4_stages` in Python (an independent evaluation path: NumPy
arithmetic, not generated C). Work is checked by counting step evaluations, never by time.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flatsim import compiled, simulate
from flatsim.scenarios import formation, load
from flatsim.sim import kernel as K
from flatsim.sim.closed_loop import ClosedLoop, initial_state
from flatsim.sim.integrators import Recording, integrate_casadi, integrate_mapaccum
from flatsim.sim.references import open_loop_signals, plan_for

pytestmark = pytest.mark.skipif(compiled.compiler() is None, reason="the kernel needs a C compiler")

#: the leader on its Table 4 plan from the plan's own start heading (a spinning start amplifies
#: rounding differences between evaluation orders beyond 1e-9, see test_perturbations)
LEADER = {"start": [0.0, 0.0, float(np.arctan2(0.5, 1.5))], "goal": [1.5, 0.5, 0.0],
          "flatness": {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0}}


def assert_runs_agree(a: simulate.Result, b: simulate.Result, atol: float = 1e-9) -> None:
    np.testing.assert_array_equal(a.time, b.time)
    for variant in a.scenario.controllers:
        for robot in a.states[variant]:
            for field in ("states", "references", "inputs"):
                np.testing.assert_allclose(getattr(a, field)[variant][robot], getattr(b, field)[variant][robot],
                                           rtol=0, atol=atol, err_msg=f"{field} {variant} {robot}")
            if a.torques:
                np.testing.assert_allclose(a.torques[variant][robot], b.torques[variant][robot], rtol=0, atol=atol)


def inputs(sc):
    """What :func:`flatsim.sim.runner.run` hands the integrators (bumpless start left out)."""
    loop = ClosedLoop.of(sc)
    plan = plan_for(sc)
    half = np.linspace(0.0, sc.duration, 2 * loop.n_steps + 1)
    return loop, initial_state(loop.team), plan.eval(half, order=3), open_loop_signals(loop.team, plan, half,
                                                                                       sc.params)


def run_kernel(sc, n_threads: int = 1, every: int | None = None):
    loop, X0, jets, nominal = inputs(sc)
    rec = Recording(loop.n_steps, every or loop.record_every, loop.team.n)
    evals = np.zeros(loop.team.n, dtype=np.int64)
    K.integrate_kernel(K.kernel_for(loop), loop, X0, jets, nominal, rec.X, rec.aux, rec.steps,
                       n_threads=n_threads, evals=evals)
    return rec, evals, loop


def test_kernel_is_the_compiled_path_and_agrees_with_numpy_on_the_thesis_scenario():
    """4 controllers x 3 robots (open loop, flatness, PID, PID as printed), the shipped start."""
    sc = load("thesis")
    sc = dataclasses.replace(sc, duration=0.3)
    assert K.kernel_for(ClosedLoop.of(sc)) is not None
    assert len(sc.controllers) == 4
    assert_runs_agree(simulate.run(sc, backend="casadi"), simulate.run(sc, backend="numpy"))


def test_kernel_agrees_on_a_six_robot_tree_with_three_controllers():
    """Three tree levels: followers of followers read their parent's four stage broadcasts (a line: in a
    wedge or column the flatness followers start spinning, and a spinning robot amplifies any
    rounding difference beyond 1e-9, on the mapaccum path as well)."""
    sc = formation(5, "line", topology="tree", controller=["flatness", "pid", "open_loop"], duration=0.4,
                   leader=LEADER)
    team = ClosedLoop.of(sc).team
    assert team.n == 18 and max(g.level for g in team.groups) >= 2
    assert_runs_agree(simulate.run(sc, backend="casadi", compiled=True), simulate.run(sc, backend="numpy"))


def test_kernel_agrees_on_the_torque_plant_with_seeded_noise_disturbance_and_delay():
    pert = {"leader_delay": 0.05, "noise": {"pose": [0.001, 0.001, 0.001], "speed": 0.001}, "seed": 3,
            "disturbance": {"kind": "random", "amplitude": [0.01, 0.02]}, "torque_limit": 0.05,
            "friction": {"viscous": 1e-3, "coulomb": 2e-3}, "mismatch": {"m": 1.2, "d": 0.5}}
    sc = formation(3, "wedge", topology="chain", controller=["flatness", "pid"], duration=0.4, leader=LEADER,
                   plant="torque", perturbations=pert)
    assert_runs_agree(simulate.run(sc, backend="casadi", compiled=True), simulate.run(sc, backend="numpy"))


def test_decimated_recording_keeps_every_kth_step_and_the_last():
    """record_dt = 7 ms on 1 ms steps over 0.3 s: samples at steps 0, 7, ..., 294 and 300."""
    sc = formation(2, "line", controller="flatness", duration=0.3, record_dt=0.007, leader=LEADER)
    a, b = simulate.run(sc, backend="casadi", compiled=True), simulate.run(sc, backend="numpy")
    np.testing.assert_allclose(a.time, np.append(np.arange(0, 300, 7), 300) * 1e-3, rtol=0, atol=1e-15)
    assert_runs_agree(a, b)


def test_one_and_two_threads_and_any_chunking_give_identical_bits(monkeypatch):
    sc = formation(6, "grid", topology="chain", controller=["flatness", "pid"], duration=0.6, record_dt=0.01,
                   leader=LEADER)
    monkeypatch.setattr(K, "MIN_ROBOTS_PER_THREAD", 1)  # every group of two or more on two threads
    one, _, _ = run_kernel(sc, n_threads=1)
    two, _, _ = run_kernel(sc, n_threads=2)
    monkeypatch.setattr(K, "CHUNK_BYTES", 1)  # one noise block (500 steps) per call: two chunks
    chunked, _, loop = run_kernel(sc, n_threads=2)
    assert K.chunk_steps(loop, 6, 1) == 500 < loop.n_steps
    for rec in (two, chunked):
        np.testing.assert_array_equal(rec.X, one.X)
        np.testing.assert_array_equal(rec.aux, one.aux)


def test_work_is_one_step_evaluation_per_robot_and_step():
    """Linear in N by construction: every robot is stepped exactly once per step (plus one
    evaluation for the last recorded sample), leaders included, whatever the tree."""
    totals = []
    for n_followers, topology in ((2, "leader"), (8, "chain"), (26, "tree")):
        sc = formation(n_followers, "grid", topology=topology, duration=0.05)
        _, evals, loop = run_kernel(sc, n_threads=2)
        np.testing.assert_array_equal(evals, loop.n_steps + 1)
        totals.append(int(evals.sum()))
    assert totals == [3 * 51, 9 * 51, 27 * 51]


def test_without_a_compiler_the_virtual_machine_runs_the_same_loop(monkeypatch):
    sc = formation(2, "line", controller="pid", duration=0.1, leader=LEADER)
    loop, X0, jets, nominal = inputs(sc)
    fast = integrate_casadi(loop, X0, jets, nominal, compiled=None)
    monkeypatch.setenv("FLATSIM_NO_COMPILE", "1")
    assert K.kernel_for(loop) is None
    vm = integrate_casadi(loop, X0, jets, nominal, compiled=None)
    np.testing.assert_allclose(vm.X, fast.X, rtol=0, atol=1e-12)
    np.testing.assert_allclose(integrate_mapaccum(loop, X0, jets, nominal, False).aux, fast.aux, rtol=0, atol=1e-12)


@pytest.mark.parametrize("value", ["0", "two", "-1"])
def test_a_bad_thread_count_names_the_variable(monkeypatch, value):
    monkeypatch.setenv(K.THREADS_ENV, value)
    with pytest.raises(ValueError, match="FLATSIM_THREADS"):
        K.threads()


def test_the_driver_refuses_buffers_it_would_overrun():
    sc = formation(1, "line", duration=0.02)
    loop, X0, jets, nominal = inputs(sc)
    rec = Recording(loop.n_steps, 1, loop.team.n)
    with pytest.raises(ValueError, match="rec_aux"):
        K.integrate_kernel(K.kernel_for(loop), loop, X0, jets, nominal, rec.X, rec.aux[:-1], rec.steps)


def test_operation_count_of_a_known_function():
    import casadi as ca

    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]) * x[1] + 3.0, ca.cos(x[0]))])
    assert K.operation_count(f) == {"flops": 4, "sin": 1, "cos": 1}


def test_share_trig_uses_known_trig_and_the_angle_sum_identity():
    """cos(theta + phi), sin(theta - phi) and 2 cos(theta) with the trig of theta and phi given as inputs
    (as a parent's broadcast and a parameter row give them): no sin or cos is left, and the values are the
    hand-evaluated trig of the sum and the difference."""
    import math

    import casadi as ca

    x, c = ca.SX.sym("x", 2), ca.SX.sym("c", 4)  # x = (theta, phi), c = (cos phi, sin phi, cos theta, sin theta)
    f = ca.Function("f", [x, c], [ca.vertcat(ca.cos(x[0] + x[1]), ca.sin(x[0] - x[1]), 2 * ca.cos(x[0]))])
    known = {(0, 1): ((1, 0), (1, 1)), (0, 0): ((1, 2), (1, 3))}
    g = K.share_trig(f, known)
    assert (K.operation_count(f)["sin"], K.operation_count(f)["cos"]) == (1, 2)
    assert (K.operation_count(g)["sin"], K.operation_count(g)["cos"]) == (0, 0)
    theta, phi = 0.7, -2.3
    got = np.array(g([theta, phi], [math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)])).ravel()
    np.testing.assert_allclose(got, [math.cos(theta + phi), math.sin(theta - phi), 2 * math.cos(theta)],
                               rtol=0, atol=1e-15)
    as_written = K.share_trig(f, known, angle_sum=False)  # no identity: the sum and difference keep their trig
    assert (K.operation_count(as_written)["sin"], K.operation_count(as_written)["cos"]) == (1, 1)


def test_a_flatness_followers_step_computes_one_sin_cos_pair_per_stage():
    """The follower's own heading at each of the four RK4 stages; its parent's heading trig comes in the
    broadcast, cos/sin phi in the parameter row, cos(phi + theta_j) by the angle-sum identity."""
    loop = ClosedLoop.of(formation(4, "grid", topology="leader", controller="flatness", duration=0.01))
    count = K.operation_count(K.robot_step(loop, True, False))
    assert (count["sin"], count["cos"]) == (4, 4)
