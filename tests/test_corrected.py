"""The thesis-corrected scenario's additions: planner choice, torque-plant runs, reports."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from flatsim import RobotParams, corrected


def test_plan_for_meets_table4_only_with_the_heading_aware_planner():
    p = RobotParams()
    start, goal = (0.0, 0.0, 0.0), (1.5, 0.5, 0.0)
    quint = corrected.boundary_facts(corrected.plan_for("quintic", start, goal, 15.0), start, goal, p)
    fixed = corrected.boundary_facts(corrected.plan_for("rest_to_rest", start, goal, 15.0), start, goal, p)
    for end in ("start", "goal"):
        assert quint[end]["heading_error"] == pytest.approx(np.arctan2(0.5, 1.5), abs=1e-9)
        assert abs(fixed[end]["heading_error"]) < 1e-12
        for facts in (quint, fixed):
            assert abs(facts[end]["v"]) < 1e-12 and abs(facts[end]["v_dot"]) < 1e-12
        assert abs(fixed[end]["omega"]) < 1e-12
    with pytest.raises(ValueError, match="planner"):
        corrected.plan_for("spline", start, goal, 15.0)


@pytest.mark.parametrize("data, match", [
    ({"poles": [-1, -2]}, "poles"), ({"poles": [-1, -2, 3]}, "poles"), ({"dt": 0}, "dt"),
    ({"torque_limit": -1}, "torque_limit"), ({"saturation": "soft"}, "saturation"), ({"gain": 1}, "gain"),
])
def test_torque_level_table_names_the_bad_field(data, match):
    with pytest.raises(ValueError, match=f"scenario.torque_level.{match}"):
        corrected.parse_torque_level(data)


def test_torque_level_runs_and_reports():
    plan = corrected.plan_for("rest_to_rest", (0, 0, 0), (1.0, 0.4, 0.0), 4.0)
    cfg = corrected.parse_torque_level({"dt": 0.02, "torque_limit": 1.0})
    out = corrected.torque_level(plan, RobotParams(), cfg)
    peak = out["runs"]["torque_flatness"]["max_abs_torque_Nm"]
    assert out["runs"]["torque_flatness"]["max_position_error_m"] < 1e-7
    assert out["runs"]["kinematic_cascade"]["max_position_error_m"] < 1e-2
    cfg = corrected.parse_torque_level({"dt": 0.02, "torque_limit": 0.9 * peak})
    out = corrected.torque_level(plan, RobotParams(), cfg)
    assert set(out["runs"]) == {"torque_flatness", "kinematic_cascade", "torque_flatness_saturated",
                                "kinematic_cascade_saturated"}
    assert out["runs"]["torque_flatness_saturated"]["saturation_time_s"] > 0
    assert out["runs"]["torque_flatness_saturated"]["max_abs_torque_Nm"] <= 0.9 * peak * (1 + 1e-12)
    # the scenario-level facts, from a minimal stand-in for a simulation result
    sc = SimpleNamespace(leader=SimpleNamespace(planner="rest_to_rest", start=(0, 0, 0), goal=(1.0, 0.4, 0.0),
                                                plan_start=None), params=RobotParams())
    leader_states = np.zeros((3, 4))
    result = SimpleNamespace(scenario=sc, plan=plan, primary="flatness", states={"flatness": {"leader": leader_states}})
    ex = corrected.extras(result, cfg)
    assert ex["leader_final_heading_error"] == 0.0 and "torque_level" in ex
    metrics = {"scenario": "demo", "corrected": ex,
               "controllers": {"flatness": {"leader": {"position_error": {"max": 1e-3}}}}}
    text = "\n".join(corrected.report_lines(metrics))
    assert "Table 4" in text and "torque plant" in text and "torque-level flatness" in text
    assert corrected.report_lines({}) == []
    both = corrected.side_by_side([("a", {"scenario": "thesis", "controllers": {}}), ("b", metrics)])
    assert "[`thesis`](a/REPORT.md)" in both and "[`demo`](b/REPORT.md)" in both
    assert "torque plant, torque flatness saturated: saturated (s)" in both


def test_side_by_side_cli_writes_the_report_and_figure(tmp_path):
    plan = corrected.plan_for("rest_to_rest", (0, 0, 0), (1.0, 0.4, 0.0), 3.0)
    ex = {"planner": "rest_to_rest",
          "plan": corrected.boundary_facts(plan, (0, 0, 0), (1.0, 0.4, 0.0), RobotParams()),
          "torque_level": corrected.torque_level(plan, RobotParams(), corrected.TorqueLevel(dt=0.05))}
    for name, extra in (("thesis", None), ("thesis-corrected", ex)):
        (tmp_path / name).mkdir()
        m = {"scenario": name, "controllers": {}}
        if extra:
            m["corrected"] = extra
        (tmp_path / name / "metrics.json").write_text(json.dumps(m))
    out = tmp_path / "REPORT.md"
    assert corrected.main([str(tmp_path / "thesis"), str(tmp_path / "thesis-corrected"), "--out", str(out)]) == 0
    text = out.read_text()
    assert "(thesis/REPORT.md)" in text and "(thesis-corrected/REPORT.md)" in text
    assert (tmp_path / "thesis-corrected_torque_plant.png").stat().st_size > 1000
    assert corrected.main([str(tmp_path / "missing"), "--out", str(out)]) == 2


def test_shipped_thesis_corrected_scenario_loads_and_plans_table4():
    import tomllib
    from importlib import resources

    from flatsim import scenarios, simulate

    sc = scenarios.load("thesis-corrected")
    assert sc.leader.planner == "rest_to_rest" and sc.torque_level.torque_limit == 0.007
    assert scenarios.load("thesis").torque_level is None
    facts = corrected.boundary_facts(simulate.plan_for(sc), sc.leader.start, sc.leader.goal, sc.params)
    assert all(abs(facts[end]["heading_error"]) < 1e-12 for end in ("start", "goal"))
    data = tomllib.loads(resources.files(scenarios).joinpath("thesis-corrected.toml").read_text())
    data["torque_level"]["poles"] = [-1.0, 2.0, -3.0]
    with pytest.raises(scenarios.ScenarioError, match="scenario.torque_level.poles"):
        scenarios.from_mapping(data)
