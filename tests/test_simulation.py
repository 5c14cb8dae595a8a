"""Planning, control and simulation against closed-form facts (dissertation ch. 4-5)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from flatsim import control, metrics, simulate
from flatsim.backend import NumpyBackend
from flatsim.planning import eq47_matrix, polynomial_coefficients, quintic, thesis_plan
from flatsim.scenarios import from_mapping, load

PLAN_HEADING = float(np.arctan2(0.5, 1.5))


@pytest.fixture(scope="module")
def thesis():
    return simulate.run("thesis")


def leader_only(start, controllers, duration=15.0, gains=(2.0, 1.0, 9.0, 6.0), dt=0.001, goal=(1.5, 0.5, 0.0)):
    return from_mapping({
        "name": "test", "duration": duration, "dt": dt, "controllers": list(controllers),
        "leader": {"start": list(start), "goal": list(goal), "plan_start": [0.0, 0.0],
                   "flatness": dict(zip(("rho0_x", "rho1_x", "rho0_y", "rho1_y"), gains, strict=True))},
    })


def test_quintic_meets_all_twelve_boundary_conditions(rng):
    for _ in range(20):
        start, goal = rng.uniform(-2, 2, (3, 2)), rng.uniform(-2, 2, (3, 2))
        T = rng.uniform(0.5, 20)
        jet = quintic(start, goal, T).eval([0.0, T], order=2)
        np.testing.assert_allclose(jet[0], start, atol=1e-9 * max(1, T**2))
        np.testing.assert_allclose(jet[1], goal, atol=1e-9 * max(1, T**2))


def test_eq48_from_table4_matches_the_closed_form_rest_to_rest_quintic():
    """Rest to rest over D in T: a3 = 10 D/T^3, a4 = -15 D/T^4, a5 = 6 D/T^5, others zero."""
    coeffs = polynomial_coefficients(thesis_plan())
    T = 15.0
    for axis, D in enumerate((1.5, 0.5)):
        want = [6 * D / T**5, -15 * D / T**4, 10 * D / T**3, 0, 0, 0]
        np.testing.assert_allclose(coeffs[axis], want, rtol=1e-12, atol=1e-15)
    assert np.linalg.matrix_rank(eq47_matrix(T)) == 6


def test_plan_states_at_rest_are_finite_with_the_path_heading():
    state, torque = thesis_plan().states(np.array([0.0, 7.5, 15.0]))
    assert np.all(np.isfinite(state)) and np.all(np.isfinite(torque))
    np.testing.assert_allclose(state[:, 2], PLAN_HEADING, atol=1e-12)
    assert state[0, 3] == 0 and state[2, 3] == 0


def test_flatness_with_exact_initial_conditions_tracks_to_integration_error():
    sc = leader_only((0.0, 0.0, PLAN_HEADING), ["flatness"])
    r = simulate.run(sc)
    assert r.metrics["controllers"]["flatness"]["leader"]["position_error"]["max"] < 1e-9


def test_open_loop_from_planned_heading_reproduces_the_plan():
    sc = leader_only((0.0, 0.0, PLAN_HEADING), ["open_loop"])
    r = simulate.run(sc)
    assert r.metrics["controllers"]["open_loop"]["leader"]["position_error"]["max"] < 1e-9


def test_initial_offset_decays_as_the_linear_error_dynamics():
    """Along-track offset, equal gains rho0 = 4, rho1 = 4: e(t) = e0 (1 + 2 t) exp(-2 t).

    Starting behind the plan on its line, the error stays on the line, omega = 0 and the
    decoupling is exact even at v = 0 (u_bar is not regularised), so eq 55 holds exactly.
    """
    e0 = 0.05
    start = (-e0 * np.cos(PLAN_HEADING), -e0 * np.sin(PLAN_HEADING), PLAN_HEADING)
    sc = leader_only(start, ["flatness"], duration=6.0, gains=(4.0, 4.0, 4.0, 4.0))
    r = simulate.run(sc)
    err = np.linalg.norm(r.states["leader"][:, :2] - r.references["flatness"]["leader"], axis=1)
    t = r.time
    np.testing.assert_allclose(err, e0 * (1 + 2 * t) * np.exp(-2 * t), atol=1e-8)


def test_formation_references_keep_l_phi_constant(thesis):
    r = thesis
    for f in r.scenario.followers:
        for variant in ("flatness", "pid"):
            ref = r.references[variant][f.name]
            dist, bear = metrics.formation_errors(r.states[variant]["leader"][:, :3], ref, (f.l, f.phi))
            assert np.max(np.abs(dist)) < 1e-12 and np.max(np.abs(bear)) < 1e-12


def test_flatness_followers_converge_and_pid_as_printed_keeps_a_standing_error(thesis):
    m = thesis.metrics["controllers"]
    for robot in ("follower1", "follower2"):
        assert abs(m["flatness"][robot]["distance_error"]["final"]) < 1e-4
        assert abs(m["flatness"][robot]["bearing_error"]["final"]) < 1e-4
        # standing error, yet bounded: below the plan's straight-line length hypot(1.5, 0.5) = 1.58 m
        # (a diverging controller, which also passes "> 0.05", fails here)
        assert 0.05 < m["pid_as_printed"][robot]["position_error"]["final"] < math.hypot(1.5, 0.5)


def test_backends_agree():
    sc = from_mapping({**_thesis_mapping(), "duration": 1.5})
    a, b = simulate.run(sc, backend="casadi"), simulate.run(sc, backend="numpy")
    for variant in sc.controllers:
        for robot in a.states[variant]:
            np.testing.assert_allclose(a.states[variant][robot], b.states[variant][robot], atol=1e-9, rtol=0)


def _thesis_mapping() -> dict:
    import tomllib
    from importlib import resources

    return tomllib.loads(resources.files("flatsim.scenarios").joinpath("thesis.toml").read_text())


def test_pid_law_forms():
    """At zero error eq 68 as printed commands nothing; the corrected form the unicycle inputs
    of eq 39 on the reference: on a circle of radius 2 m at 0.3 m/s, v = 0.3 m/s and
    omega = v / R = 0.15 rad/s (whatever the parent's yaw rate)."""
    B = NumpyBackend()
    one = np.ones(1)
    pose = [0 * one, 0 * one, 0 * one]
    ref = [[0 * one, 0 * one], [0.3 * one, 0 * one], [0 * one, 0.3**2 / 2 * one]]
    gains = dict(zip(control.PID_GAINS, [5 * one, 0.2 * one, -0.2 * one, 10 * one, 0.2 * one, 1 * one], strict=True))
    args = (B, pose, ref, 0.3 * one, [0 * one, 0 * one], [0 * one, 0 * one], gains, 100 * one)
    printed = control.pid_law(*args, one, 0 * one)
    corrected = control.pid_law(*args, 0 * one, 0 * one)
    assert printed.v[0] == 0 and printed.omega[0] == 0
    assert corrected.v[0] == pytest.approx(0.3, abs=1e-15) and corrected.omega[0] == pytest.approx(0.15, abs=1e-15)
    # at rest the regularised reference heading rate is 0, not 0/0
    still = control.pid_law(B, pose, [[0 * one, 0 * one], [0 * one, 0 * one], [one, one]], 0 * one,
                            *args[4:], 0 * one, 0.01 * one)
    assert still.v[0] == 0 and still.omega[0] == 0


def test_settling_time_of_an_exponential():
    """e0 exp(-t) enters the band max(2 % e0, floor) at t = ln(e0 / band)."""
    t = np.linspace(0, 10, 100001)
    assert metrics.settling_time(t, np.exp(-t)) == pytest.approx(np.log(50), abs=1e-4)
    assert metrics.settling_time(t, np.cos(t)) is None
    floor = metrics.SETTLING_FLOOR["distance"]
    assert metrics.settling_time(t, 0.1 * np.exp(-t), floor=floor) == pytest.approx(np.log(50), abs=1e-4)
    assert metrics.settling_time(t, 0.01 * np.exp(-t), floor=floor) == pytest.approx(np.log(10), abs=1e-4)
    assert metrics.settling_time(t, 5e-4 * np.exp(-t), floor=floor) == 0.0  # inside 1 mm from the start
    s = metrics.summary(t, 0.01 * np.exp(-t), floor=floor)
    assert s["settling_band"] == floor and s["initial"] == pytest.approx(0.01)


def test_formation_errors_are_reference_minus_measured():
    """Eq 49's sign: a follower 0.1 m closer to its leader than l = 0.5 has l_ref - l = +0.1;
    one whose bearing is 0.05 rad larger than phi_ref has phi_ref - phi = -0.05."""
    leader = np.array([[1.0, 2.0, 0.3]])
    l, phi = 0.5, 0.2
    for dl, dphi in ((-0.1, 0.0), (0.0, 0.05)):
        lm, pm = l + dl, phi + dphi
        xy = leader[:, :2] - lm * np.array([[np.cos(pm + 0.3), np.sin(pm + 0.3)]])
        dist, bear = metrics.formation_errors(leader, xy, (l, phi))
        assert dist[0] == pytest.approx(-dl, abs=1e-12) and bear[0] == pytest.approx(-dphi, abs=1e-12)


def test_metrics_layout(thesis):
    m = thesis.metrics
    assert m["scenario"] == "thesis"
    assert set(m["controllers"]) == {"open_loop", "pid", "pid_as_printed", "flatness"}
    for robots in m["controllers"].values():
        assert set(robots) == {"leader", "follower1", "follower2"}
        assert {"min", "max", "rms", "final"} <= set(robots["leader"]["position_error"])
        for f in ("follower1", "follower2"):
            for key in ("position_error", "distance_error", "bearing_error"):
                assert {"min", "max", "rms", "final"} <= set(robots[f][key])


@pytest.mark.slow
def test_cli_writes_results(tmp_path):
    out = tmp_path / "res"
    other = tmp_path / "other"
    other.mkdir()
    (other / "metrics.json").write_text(json.dumps({"scenario": "other", "controllers": {}}))
    proc = subprocess.run([sys.executable, "-m", "flatsim", "simulate", "--scenario", "thesis", "--out", str(out),
                           "--no-figures", "--compare", str(other)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"] == "thesis"
    assert (out / "REPORT.md").exists() and (out / "timeseries.npz").exists()
    # the CLI's post-step: eq 47's quintic rests on the start-goal line, not on Table 4's heading 0
    plan = m["corrected"]["plan"]
    assert m["corrected"]["planner"] == "quintic" and "torque_level" not in m["corrected"]
    for end in ("start", "goal"):
        assert plan[end]["heading"] == pytest.approx(PLAN_HEADING, abs=1e-9)
        assert plan[end]["requested_heading"] == 0.0
    report = (out / "REPORT.md").read_text()
    assert "## Plan boundary conditions (Table 4)" in report
    assert "## Side by side: `thesis` and `other`\n" in report
    assert "[`thesis`](./REPORT.md) | [`other`](../other/REPORT.md) |" in report
    # stdout: a table of the worst robots, worst first, by the metrics just written
    lines = proc.stdout.strip().splitlines()
    assert lines[0] == "thesis, flatness control, 3 robots; worst tracking:"
    flat = m["controllers"]["flatness"]
    ranked = sorted(flat, key=lambda r: -flat[r]["position_error"]["max"])
    assert [line.split()[0] for line in lines[2:5]] == ranked
    assert lines[-1].startswith(f"wrote {out}: metrics.json, REPORT.md, timeseries.npz, formation.gif and ")
    assert m["units"]["position_error"] == "m"


@pytest.mark.parametrize(
    "patch, field",
    [
        ({"durations": 3.0}, "scenario.durations"),
        ({"duration": -1.0}, "scenario.duration"),
        ({"duration": "long"}, "scenario.duration"),
        ({"controllers": ["flatness", "mpc"]}, "scenario.controllers[1]"),
        ({"leader": {"start": [0, 0], "goal": [1, 1, 0]}}, "scenario.leader.start"),
        ({"params": {"m": -11.0}}, "scenario.params.m"),
    ],
)
@pytest.mark.slow
def test_bad_scenario_files_exit_2_with_one_line(tmp_path, patch, field):

    base = _thesis_mapping()
    base.update(patch)
    path = tmp_path / "bad.toml"
    path.write_text(_to_toml(base))
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("previous\n")
    proc = subprocess.run([sys.executable, "-m", "flatsim", "simulate", "--scenario", str(path), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], proc.stderr
    assert (out / "metrics.json").read_text() == "previous\n"


@pytest.mark.slow
def test_malformed_toml_exits_2(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("duration = [1,\n")
    proc = subprocess.run([sys.executable, "-m", "flatsim", "simulate", "--scenario", str(path), "--out",
                           str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "invalid TOML" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_load_rejects_unknown_names():
    with pytest.raises(ValueError, match="unknown scenario"):
        load("no-such-scenario")


def _to_toml(data: dict) -> str:
    """Minimal TOML writer for the scenario test cases."""
    def value(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        return repr(v)

    lines, tables = [], []
    for k, v in data.items():
        if isinstance(v, dict):
            tables.append(f"[{k}]\n" + "\n".join(f"{a} = {value(b)}" for a, b in v.items()))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            tables += [f"[[{k}]]\n" + "\n".join(f"{a} = {value(b)}" for a, b in item.items()) for item in v]
        else:
            lines.append(f"{k} = {value(v)}")
    return "\n".join(lines) + "\n\n" + "\n\n".join(tables) + "\n"


def test_run_has_no_scenario_specific_post_step():
    """``run()`` simulates and measures; the plan-boundary/torque-plant facts are a CLI post-step."""
    sc = from_mapping({"name": "short", "duration": 1.0, "dt": 0.01, "controllers": ["flatness"],
                       "leader": {"start": [0.0, 0.0, 0.0], "goal": [0.3, 0.1, 0.0],
                                  "flatness": {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0}}})
    assert "corrected" not in simulate.run(sc, backend="numpy").metrics


def test_no_public_name_shadows_a_submodule():
    """``import flatsim.sim.runner as m`` must give the module: no package re-exports a
    function under the name of one of its own submodules (``flatsim.sim.run`` once did)."""
    import importlib
    import pkgutil
    import types

    for package in ("flatsim", "flatsim.sim", "flatsim.planning", "flatsim.scenarios", "flatsim.sweep"):
        pkg = importlib.import_module(package)
        for info in pkgutil.iter_modules(pkg.__path__):
            importlib.import_module(f"{package}.{info.name}")
            assert isinstance(getattr(pkg, info.name), types.ModuleType), f"{package}.{info.name} is shadowed"
