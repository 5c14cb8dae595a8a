"""Scientific corrections of issue 12 and divergence detection (issue 13): physics, not outputs."""

from __future__ import annotations

import dataclasses
import sys
import types

import numpy as np
import pytest

from flatsim import simulate
from flatsim.backend import NumpyBackend
from flatsim.scenarios import formation, load
from flatsim.sim.closed_loop import ClosedLoop, initial_state, robot_rates
from flatsim.sim.integrators import integrate_casadi
from flatsim.sim.layout import BC, N
from flatsim.sim.references import open_loop_signals, plan_for

TURN = {"start": [0.0, 0.0, 0.0], "goal": [1.5, 0.5, 0.0], "planner": "rest_to_rest",
        "flatness": {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0}}


def test_broadcast_heading_jerk_is_the_rate_of_the_broadcast_heading_acceleration():
    """theta''' sent by a flatness leader equals d/dt of the omega_dot it sends (central
    differences at 1 ms on the closed-loop run of the turning plan), at every instant."""
    sc = formation(1, "column", topology="leader", leader=TURN, duration=6.0)
    loop = ClosedLoop.of(sc)
    team = loop.team
    plan = plan_for(sc)
    half = np.linspace(0, sc.duration, 2 * loop.n_steps + 1)
    nominal = open_loop_signals(team, plan, half, sc.params)
    rec = integrate_casadi(loop, initial_state(team), plan.eval(half, order=3), nominal, None, every=1)
    i = team.index("flatness", "leader")
    n_t = loop.n_steps + 1
    jets = plan.eval(half[::2], order=3)
    snap = nominal[::2, 0, N.plan_snap]
    ref = [[jets[:, r, 0], jets[:, r, 1]] for r in range(4)] + [[snap[:, 0], snap[:, 1]]]
    z = np.zeros(n_t)
    params = [np.full(n_t, p) for p in team.param_matrix()[i]]
    _, _, bc = robot_rates(NumpyBackend(), [rec.X[:, i, k] for k in range(rec.X.shape[-1])], ref, None, z,
                           [z] * 8, [z] * 6, params, np.full(n_t, sc.epsilon), np.full(n_t, sc.pid_filter),
                           frozenset({"flatness"}), loop.plant)
    head = np.stack([np.broadcast_to(c, (n_t,)) for c in bc[BC.heading]], axis=-1)
    t = rec.steps * loop.h
    fd = np.gradient(head[:, 2], t)
    scale = np.max(np.abs(head[:, 3]))
    assert scale > 0.05  # the plan does turn
    np.testing.assert_allclose(head[2:-2, 3], fd[2:-2], rtol=0, atol=1e-4 * scale)


def test_divergence_stops_the_run_with_the_cause():
    """The thesis PID (derivative filter N = 100 rad/s) at dt = 50 ms: RK4 is unstable
    (|lambda| dt > 2.785); the error names the robot, the time and the stable step."""
    sc = dataclasses.replace(load("thesis"), dt=0.05, duration=3.0)
    with pytest.raises(simulate.DivergenceError) as info:
        simulate.run(sc)
    msg = str(info.value)
    assert isinstance(info.value, RuntimeError) and "\n" not in msg
    assert "pid" in msg and "follower" in msg and "t = " in msg and "lower dt" in msg
    limit = float(msg.split("stable limit ")[1].split(" s")[0])
    assert 0.001 < limit < 0.05  # the shipped 1 ms step is stable, 50 ms is not


@pytest.mark.parametrize("name", ["thesis", "thesis-corrected"])
def test_shipped_scenarios_are_converged_in_the_step(name):
    """Halving dt changes no reported error (max position error, min/max distance and
    bearing errors of every robot and controller) by more than 1e-4 (m or rad)."""
    sc = load(name)
    fine = simulate.run(dataclasses.replace(sc, dt=sc.dt / 2, record_dt=sc.dt), check_step=False)
    base = simulate.run(dataclasses.replace(sc, record_dt=sc.dt), check_step=False)
    worst = 0.0
    for variant, robots in base.metrics["controllers"].items():
        for robot, m in robots.items():
            other = fine.metrics["controllers"][variant][robot]
            for key in ("position_error", "distance_error", "bearing_error"):
                for stat in ("min", "max", "final"):
                    if key in m:
                        worst = max(worst, abs(m[key][stat] - other[key][stat]))
    assert worst < 1e-4
    assert base.metrics["warnings"] == []


def test_result_save_delegates_to_results(monkeypatch, tmp_path):
    calls = []
    fake = types.ModuleType("flatsim.results")
    fake.save = lambda result, directory: calls.append((result, directory))  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "flatsim.results", fake)
    import flatsim

    monkeypatch.setattr(flatsim, "results", fake, raising=False)
    r = simulate.run(dataclasses.replace(load("thesis"), duration=0.1, controllers=("flatness",)), check_step=False)
    r.save(tmp_path)
    assert calls == [(r, tmp_path)]
