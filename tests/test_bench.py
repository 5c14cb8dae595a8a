"""Smoke test of ``flatsim.bench`` on tiny sizes: it runs and writes well-formed results.

No assertion here is about speed; the benchmark itself is ``make bench``.
"""

from __future__ import annotations

import dataclasses
import json
import sys

import pytest

pytest.importorskip("scipy")
pytest.importorskip("control")

from flatsim import bench  # noqa: E402 (after the optional-dependency skips)

STATES = set(bench.STATE_NAMES)


def _positive_time(entry: dict) -> None:
    t = entry["time"]
    assert t["repeats"] >= 1
    assert 0 < t["min_s"] <= t["median_s"] <= t["max_s"]


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> tuple[dict, object]:
    cfg = dataclasses.replace(
        bench.Config.quick(), model_batches=(1, 20), ipopt_repeats=1, pc_repeats=1, sim_repeats=1,
        tooling=True, tooling_commands={"echo": [sys.executable, "-c", "print('tooling ok')"]},
    )
    out = tmp_path_factory.mktemp("bench")
    res = bench.run_all(cfg)
    bench.write_outputs(res, out)
    return json.loads((out / "results.json").read_text()), out


def test_machine_and_versions_are_recorded(results):
    res, _ = results
    m = res["machine"]
    assert m["cpu_count"] >= 1 and m["cpu_model"]
    assert {"numpy", "casadi", "scipy", "control"} <= set(m["versions"])
    assert "OPENBLAS_CORETYPE" in m["env"]


def test_planning_has_every_tool_with_times_ratios_and_endpoint_errors(results):
    tools = results[0]["planning"]["tools"]
    assert set(tools) == {"flatsim_eq47", "flatsim_rest_to_rest", "flatsim_optimal", "python_control", "casadi_ipopt"}
    for entry in tools.values():
        _positive_time(entry)
        assert entry["ratio_to_flatsim"] > 0
        for where in ("start", "goal"):
            errors = entry["endpoint_errors"][where]
            assert set(errors) == STATES and all(e >= 0 for e in errors.values())
    # the eq 47 plan is the straight line: its heading misses Table 4's by atan(1/3) at the goal
    assert tools["flatsim_eq47"]["endpoint_errors"]["goal"]["theta"] == pytest.approx(0.32175, abs=1e-4)
    assert tools["flatsim_rest_to_rest"]["endpoint_errors"]["goal"]["theta"] < 1e-9


def test_model_covers_every_function_batch_and_implementation(results):
    model = results[0]["model"]
    labels = {"numpy_hand", "numpy_generated", "numpy_flatsim_model", "casadi_loop", "casadi_map", "casadi_map_dm",
              "casadi_c", "casadi_c_dm"}
    assert set(model["functions"]) == set(bench.MODEL_FUNCTIONS)
    for cases in model["functions"].values():
        assert set(cases) == {"1", "20"}
        for case in cases.values():
            assert set(case) == labels
            for entry in case.values():
                _positive_time(entry)
                assert entry["max_abs_difference"] < 1e-9  # every implementation computes the same map


def test_simulation_has_each_backend_and_the_solve_ivp_baseline(results):
    sim = results[0]["simulation"]
    labels = {c["label"] for c in sim["cases"]}
    assert set(sim["variants"]) <= labels and "solve_ivp" in labels
    for c in sim["cases"]:
        _positive_time(c)
        assert c["robots"] == c["followers"] + 1 and c["steps"] > 0
        assert c["robot_steps_per_s"] > 0 and c["ratio_to_base"] > 0


def test_tooling_and_report_files(results):
    res, out = results
    assert res["tooling"]["echo"]["returncode"] == 0
    assert res["tooling"]["echo"]["last_line"] == "tooling ok"
    text = (out / "BENCH.md").read_text()
    for heading in ("## Ratios", "## 1. Planning", "## 2. Model evaluation", "## 3. Simulation", "## 4. Tooling"):
        assert heading in text
    assert (out / "sim_cost.png").stat().st_size > 0


def test_cli_runs_a_section(tmp_path):
    assert bench.main(["--out", str(tmp_path), "--quick", "--sections", "tooling"]) == 0
    assert json.loads((tmp_path / "results.json").read_text())["tooling"]["skipped"]
