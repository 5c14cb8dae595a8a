"""Smoke test of the ``bench/`` program on tiny sizes: it runs and writes well-formed results.

The program is run as users run it, ``python -m bench --quick`` from the repository root in
a subprocess. No assertion here is about speed; the benchmark itself is ``make bench``.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import control  # noqa: F401  (the test extra's own dependencies: missing must fail CI, not skip)
import pytest
import scipy  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
STATES = {"x", "y", "theta", "v", "omega"}
#: the top-level keys of bench/results.json that later rounds compare
TOP_KEYS = {"generated", "machine", "config", "section_wall_s", "load_average_at_start", "planning", "model",
            "tooling", "simulation", "total_wall_s", "load_average_before", "load_average_after"}
MODEL_LABELS = {"numpy_hand", "numpy_generated", "numpy_flatsim_model", "casadi_loop", "casadi_map", "casadi_map_dm",
                "casadi_c", "casadi_c_dm"}


def _positive_time(entry: dict) -> None:
    t = entry["time"]
    assert t["repeats"] >= 1
    assert 0 < t["min_s"] <= t["median_s"] <= t["max_s"]


def _positive_ratio(r: float) -> None:
    assert math.isfinite(r) and r > 0


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("bench")
    proc = subprocess.run([sys.executable, "-m", "bench", "--out", str(out), "--quick"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "bench: wrote" in proc.stdout
    return json.loads((out / "results.json").read_text()), out


def test_results_keep_their_layout_and_record_the_machine_and_config(results):
    res, _ = results
    assert set(res) == TOP_KEYS
    m = res["machine"]
    assert m["cpu_count"] >= 1 and m["cpu_model"]
    assert {"numpy", "casadi", "scipy", "control"} <= set(m["versions"])
    assert "OPENBLAS_CORETYPE" in m["env"]
    assert len(m["code"]["commit"]) == 40  # run inside the git repository
    from bench.config import Config

    assert res["config"] == json.loads(json.dumps(dataclasses.asdict(Config.quick())))
    assert set(res["section_wall_s"]) == {"planning", "model", "tooling", "simulation"}


def test_planning_has_every_tool_with_times_ratios_and_endpoint_errors(results):
    tools = results[0]["planning"]["tools"]
    assert set(tools) == {"flatsim_eq47", "flatsim_rest_to_rest", "flatsim_optimal", "python_control", "casadi_ipopt"}
    for entry in tools.values():
        _positive_time(entry)
        _positive_ratio(entry["ratio_to_flatsim"])
        for where in ("start", "goal"):
            errors = entry["endpoint_errors"][where]
            assert set(errors) == STATES and all(e >= 0 for e in errors.values())
    # the eq 47 plan is the straight line (0, 0) -> (1.5, 0.5): its heading misses Table 4's
    # heading 0 by the line's direction atan2(0.5, 1.5) at both ends
    line_heading = math.atan2(0.5, 1.5)
    for where in ("start", "goal"):
        assert tools["flatsim_eq47"]["endpoint_errors"][where]["theta"] == pytest.approx(line_heading, abs=1e-12)
    for key in ("flatsim_rest_to_rest", "flatsim_optimal"):
        assert max(max(tools[key]["endpoint_errors"][w].values()) for w in ("start", "goal")) < 1e-9
    # python-control solves the same quintic problem: the same positions
    assert tools["python_control"]["max_position_difference_to_flatsim_m"] < 1e-9
    # IPOPT fixes every state at both ends
    ipopt = tools["casadi_ipopt"]
    assert ipopt["status"] == "Solve_Succeeded" and ipopt["iterations"] > 0
    assert max(max(ipopt["endpoint_errors"][w].values()) for w in ("start", "goal")) < 1e-8


def test_model_covers_every_function_batch_and_implementation(results):
    model = results[0]["model"]
    assert model["batches"] == [1, 50] and model["compile_s"] > 0
    assert set(model["functions"]) == {"dynamics", "flat_to_state", "state_to_flat"}
    for cases in model["functions"].values():
        assert set(cases) == {"1", "50"}
        for case in cases.values():
            assert set(case) == MODEL_LABELS
            assert case["numpy_hand"]["ratio_to_numpy_hand"] == 1.0
            for entry in case.values():
                _positive_time(entry)
                _positive_ratio(entry["ratio_to_numpy_hand"])
                assert entry["max_abs_difference"] < 1e-9  # every implementation computes the same map


def test_simulation_has_each_backend_and_the_solve_ivp_baseline(results):
    sim = results[0]["simulation"]
    assert list(sim["variants"]) == ["casadi_c", "casadi_vm", "numpy"]
    assert sim["skipped"] == []
    by_label = {c["label"]: c for c in sim["cases"]}
    assert set(by_label) == {*sim["variants"], "solve_ivp"}
    for c in sim["cases"]:
        _positive_time(c)
        assert c["base"] == "casadi_c"
        assert c["followers"] == 2 and c["robots"] == 3
        assert c["steps"] == round(c["duration_s"] / c["dt_s"]) == 500
        assert c["robot_steps_per_s"] == pytest.approx(c["robots"] * c["steps"] / c["time"]["median_s"])
        _positive_ratio(c["ratio_to_base"])
    assert by_label["casadi_c"]["ratio_to_base"] == 1.0
    # every backend runs the same control laws (they agree to 1e-9), so the same final error
    errors = [by_label[k]["final_max_error_m"] for k in sim["variants"]]
    assert max(errors) - min(errors) < 1e-9 and 0 <= errors[0] < 0.05
    # the per-robot RK45 baseline at rtol 1e-4 follows flatsim's RK4 result to the tolerance
    ivp = by_label["solve_ivp"]
    assert ivp["method"] == "RK45" and ivp["rtol"] == 1e-4 and ivp["nfev"] > 0
    assert ivp["outputs"] == 51  # on the reference's 10 ms grid over 0.5 s
    assert ivp["max_position_difference_to_reference_m"] < 5e-3


def test_report_files(results):
    res, out = results
    assert res["tooling"] == {"skipped": "tooling timings off (--quick)"}
    text = (out / "BENCH.md").read_text()
    for heading in ("## Ratios", "## 1. Planning", "## 2. Model evaluation", "## 3. Simulation", "## 4. Tooling"):
        assert heading in text
    assert "`python -m bench`" in text
    assert (out / "sim_cost.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_tooling_times_a_command_and_keeps_its_summary_line():
    from bench.tooling import bench_tooling, summary_line

    res = bench_tooling({"echo": [sys.executable, "-c", "print('collected'); print('3 passed in 0.1s')"]})
    assert res["echo"]["returncode"] == 0
    assert res["echo"]["last_line"] == "3 passed in 0.1s"
    _positive_time(res["echo"])
    assert summary_line("make[1]: Entering\nall good\n") == "all good"


def test_cli_runs_a_section_and_rejects_an_unknown_one(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "bench", "--out", str(tmp_path), "--quick", "--sections", "tooling"],
                        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert json.loads((tmp_path / "results.json").read_text())["tooling"]["skipped"]
    bad = subprocess.run([sys.executable, "-m", "bench", "--out", str(tmp_path), "--sections", "plannig"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert "--sections" in bad.stderr.strip().splitlines()[-1] and "plannig" in bad.stderr


def test_the_package_has_no_benchmark_and_the_bench_imports_no_private_flatsim_name():
    assert importlib.util.find_spec("flatsim.bench") is None
    for path in sorted((ROOT / "bench").glob("*.py")):
        assert len(path.read_text().splitlines()) <= 600, path.name
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("flatsim"):
                names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.startswith("flatsim")]
            else:
                continue
            private = [n for n in names if any(part.startswith("_") for part in n.split("."))]
            assert not private, f"{path.name}: imports private {private}"


def test_throughput_rows_goals_and_load_averages(results):
    res, out = results
    t = res["simulation"]["throughput"]
    from bench.throughput import ROWS

    labels = {c["label"] for c in t["integration"]}
    assert labels == set(ROWS)
    for c in t["integration"]:
        assert c["threads"] >= 1 and c["wall_s"] > 0 and c["cpu_s"] >= 0
        # robot-steps: robots x steps of the case, as counted from the scenario
        assert c["robot_steps_per_s"] == pytest.approx(c["robots"] * c["steps"] / c["wall_s"])
    assert {c["robots"] for c in t["full_runs"]} == {3, 30} and all("threads" in c for c in t["full_runs"])
    # the fused step replayed in NumPy is the kernel's own arithmetic: the same final state
    fused = [c for c in t["integration"] if c["label"] == "numpy_fused"]
    assert fused and all(c["max_difference_to_kernel"] < 1e-12 for c in fused)
    assert set(t["goals"]) == {"full_run_1000_robot_steps_per_s", "kernel_1000_fraction_of_scalar_bound"}
    assert t["goals"]["full_run_1000_robot_steps_per_s"]["goal"] == 10e6
    assert t["goals"]["full_run_1000_robot_steps_per_s"]["measured"] is None  # no N = 1000 run in --quick
    assert len(res["load_average_before"]) == 3 and len(res["load_average_after"]) == 3
    text = (out / "BENCH.md").read_text()
    assert "before the run" in text and "Goal: 10 M robot-steps/s" in text


def test_cli_selects_sizes_and_rows_and_rejects_bad_ones(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "bench", "--out", str(tmp_path), "--quick", "--sections", "simulation",
                         "--sizes", "3", "--rows", "kernel"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    t = json.loads((tmp_path / "results.json").read_text())["simulation"]["throughput"]
    assert [(c["label"], c["robots"]) for c in t["integration"]] == [("kernel", 3)]
    assert [c["robots"] for c in t["full_runs"]] == [3]
    for args, word in ((["--sizes", "3,x"], "--sizes"), (["--sizes", "1"], "--sizes"), (["--rows", "jax"], "--rows")):
        bad = subprocess.run([sys.executable, "-m", "bench", "--out", str(tmp_path), "--quick", *args], cwd=ROOT,
                             capture_output=True, text=True, timeout=120)
        assert bad.returncode == 2, args
        assert word in bad.stderr.strip().splitlines()[-1]
