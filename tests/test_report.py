"""The CLI's post-step (plan boundary facts, leader on the torque plant) and the reports built on it."""

from __future__ import annotations

import dataclasses
import tomllib
from importlib import resources
from types import SimpleNamespace

import numpy as np
import pytest

from flatsim import RobotParams, planning, postprocess, report, scenarios, simulate
from flatsim.thesis import FLATNESS_GAINS, TABLE4, TABLE6

#: heading of the straight start-goal line of Table 4: where eq 47's quintic rests
LINE_HEADING = float(np.arctan2(0.5, 1.5))


@pytest.fixture(scope="module")
def torque_cfg():
    """The shipped ``[torque_level]`` table (wherever its dataclass lives)."""
    return scenarios.load("thesis-corrected").torque_level


def test_line_heading_is_the_closed_form_value():
    assert LINE_HEADING == pytest.approx(0.32175, abs=1e-5)


def test_only_the_heading_aware_planner_meets_table4_at_rest():
    p = RobotParams()
    start, goal, T = TABLE4["start"], TABLE4["goal"], TABLE4["duration"]
    quint = postprocess.boundary_facts(planning.plan_between("quintic", start, goal, T), start, goal, p)
    fixed = postprocess.boundary_facts(planning.plan_between("rest_to_rest", start, goal, T), start, goal, p)
    for end in ("start", "goal"):
        assert quint[end]["heading"] == pytest.approx(LINE_HEADING, abs=1e-9)
        assert quint[end]["heading_error"] == pytest.approx(LINE_HEADING, abs=1e-9)
        assert abs(fixed[end]["heading_error"]) < 1e-9
        assert fixed[end]["requested_heading"] == 0.0
        for facts in (quint, fixed):  # rest to rest: at rest, not accelerating
            assert abs(facts[end]["v"]) < 1e-12 and abs(facts[end]["v_dot"]) < 1e-12
        assert abs(fixed[end]["omega"]) < 1e-12
    with pytest.raises(ValueError, match="planner"):
        planning.plan_between("spline", start, goal, T)


def test_rest_to_rest_meets_random_requested_headings(rng):
    p = RobotParams()
    for _ in range(5):
        start = (*rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi))
        goal = (*rng.uniform(2, 3, 2), rng.uniform(-np.pi, np.pi))
        facts = postprocess.boundary_facts(planning.plan_between("rest_to_rest", start, goal, 10.0), start, goal, p)
        assert all(abs(facts[end]["heading_error"]) < 1e-9 for end in ("start", "goal"))


@pytest.mark.parametrize("data, match", [
    ({"poles": [-1, -2]}, "poles"), ({"poles": [-1, -2, 3]}, "poles"), ({"dt": 0}, "dt"),
    ({"torque_limit": -1}, "torque_limit"), ({"saturation": "soft"}, "saturation"), ({"gain": 1}, "gain"),
])
def test_torque_level_table_names_the_bad_field(data, match):
    mapping = tomllib.loads(resources.files(scenarios).joinpath("thesis-corrected.toml").read_text())
    mapping["torque_level"] = data
    with pytest.raises(scenarios.ScenarioError, match=f"scenario.torque_level.{match}"):
        scenarios.from_mapping(mapping)


def test_torque_plant_runs_free_and_saturated(torque_cfg):
    plan = planning.plan_between("rest_to_rest", (0, 0, 0), (1.0, 0.4, 0.0), 4.0)
    cfg = dataclasses.replace(torque_cfg, dt=0.02, torque_limit=1.0)
    out = postprocess.torque_plant_runs(plan, RobotParams(), cfg)
    peak = out["runs"]["torque_flatness"]["max_abs_torque_Nm"]
    # exact initial conditions: the torque-level law tracks to integration error
    assert out["runs"]["torque_flatness"]["max_position_error_m"] < 1e-7
    assert out["runs"]["kinematic_cascade"]["max_position_error_m"] < 1e-2
    assert out["config"]["dt"] == 0.02 and out["config"]["torque_limit"] == 1.0
    cfg = dataclasses.replace(cfg, torque_limit=0.9 * peak)
    out = postprocess.torque_plant_runs(plan, RobotParams(), cfg)
    assert set(out["runs"]) == {"torque_flatness", "kinematic_cascade", "torque_flatness_saturated",
                                "kinematic_cascade_saturated"}
    assert out["runs"]["torque_flatness_saturated"]["saturation_time_s"] > 0
    assert out["runs"]["torque_flatness_saturated"]["max_abs_torque_Nm"] <= 0.9 * peak * (1 + 1e-12)
    series = out["runs"]["torque_flatness"]["torque_series"]
    assert series["time"][0] == 0.0 and series["time"][1] == pytest.approx(postprocess.SERIES_EVERY * 0.02)
    assert len(series["tau_r"]) == len(series["tau_l"]) == len(series["position_error"]) == len(series["time"])


def test_facts_and_report_section_from_a_stand_in_result(torque_cfg):
    plan = planning.plan_between("rest_to_rest", (0, 0, 0), (1.0, 0.4, 0.0), 4.0)
    cfg = dataclasses.replace(torque_cfg, dt=0.02, torque_limit=0.01)
    sc = SimpleNamespace(leader=SimpleNamespace(planner="rest_to_rest", start=(0, 0, 0), goal=(1.0, 0.4, 0.0),
                                                plan_start=None), params=RobotParams(), torque_level=cfg)
    leader_states = np.zeros((3, 4))
    leader_states[-1, 2] = 2 * np.pi + 0.25  # wrapped to (-pi, pi]
    result = SimpleNamespace(scenario=sc, plan=plan, primary="flatness", states={"flatness": {"leader": leader_states}},
                             metrics={})
    assert postprocess.attach(result) is result
    ex = result.metrics["corrected"]
    assert ex["leader_final_heading_error"] == pytest.approx(0.25, abs=1e-12)
    assert ex["planner"] == "rest_to_rest" and "torque_level" in ex
    sc.torque_level = None
    assert "torque_level" not in postprocess.facts(result)
    metrics = {"scenario": "demo", "corrected": ex,
               "controllers": {"flatness": {"leader": {"position_error": {"max": 1e-3}}}}}
    text = "\n".join(report.postprocess_lines(metrics))
    assert "Table 4" in text and "torque plant" in text and "torque-level flatness" in text
    assert "torques limited to 0.01 N m" in text
    assert report.postprocess_lines({}) == []
    both = report.side_by_side([("a", {"scenario": "thesis", "controllers": {}}), ("b", metrics)])
    assert both.startswith("# Results: `thesis` and `demo` side by side")
    assert "[`thesis`](a/REPORT.md)" in both and "[`demo`](b/REPORT.md)" in both
    assert "torque plant, torque flatness saturated: saturated (s)" in both


def test_post_step_of_a_real_run_starts_the_quintic_on_the_line_heading():
    sc = scenarios.from_mapping({
        "name": "short", "duration": 2.0, "dt": 0.01, "controllers": ["flatness"],
        "leader": {"start": [0.0, 0.0, LINE_HEADING], "goal": [0.3, 0.1, 0.0], "flatness": FLATNESS_GAINS["leader"]},
    })
    result = postprocess.attach(simulate.run(sc, backend="numpy"))
    ex = result.metrics["corrected"]
    assert ex["planner"] == "quintic" and "torque_level" not in ex
    assert ex["plan"]["start"]["heading"] == pytest.approx(LINE_HEADING, abs=1e-9)
    assert ex["plan"]["start"]["heading_error"] == pytest.approx(0.0, abs=1e-9)
    # requested goal heading 0, the quintic ends on the line heading too
    assert ex["plan"]["goal"]["heading_error"] == pytest.approx(LINE_HEADING, abs=1e-9)


def test_table6_in_the_report_is_the_thesis_module():
    assert report.TABLE6 is TABLE6
    f1 = {"distance_error": {"min": 0.0, "max": 0.0}, "bearing_error": {"min": 0.0, "max": 0.0}}
    rows = report.table6_rows({"controllers": {"pid": {"follower1": f1}}})
    assert "| -0.02 to 0.035 |" in rows[2] and "| -0.15 to 0.05 |" in rows[2]


def test_shipped_thesis_corrected_scenario_loads_and_plans_table4():
    sc = scenarios.load("thesis-corrected")
    assert sc.leader.planner == "rest_to_rest" and sc.torque_level.torque_limit == 0.007
    assert scenarios.load("thesis").torque_level is None
    plan = planning.plan_between(sc.leader.planner, sc.leader.start, sc.leader.goal, sc.duration, sc.leader.plan_start)
    facts = postprocess.boundary_facts(plan, sc.leader.start, sc.leader.goal, sc.params)
    assert all(abs(facts[end]["heading_error"]) < 1e-12 for end in ("start", "goal"))
    data = tomllib.loads(resources.files(scenarios).joinpath("thesis-corrected.toml").read_text())
    data["torque_level"]["poles"] = [-1.0, 2.0, -3.0]
    with pytest.raises(scenarios.ScenarioError, match="scenario.torque_level.poles"):
        scenarios.from_mapping(data)


def test_no_scenario_specific_module_in_the_core():
    """The thesis-corrected additions live in postprocess/report/plots, not in a module named after a scenario."""
    from importlib.util import find_spec

    assert find_spec("flatsim.corrected") is None


def test_side_by_side_has_every_follower_and_the_models_of_a_mixed_team():
    err = {"distance_error": {"min": -0.5, "max": 0.25}, "bearing_error": {"min": -1.0, "max": 2.0}}
    thesis = {"scenario": "thesis", "controllers": {"flatness": {"leader": {}, "follower1": err, "follower2": err},
                                                    "pid": {"leader": {}, "follower1": err}}}
    mixed = {"scenario": "mixed", "mixed": {"models": {"car1": "car", "trailer1": "trailer"}},
             "controllers": {"flatness": {"leader": {}, "car1": err, "trailer1": err}}}
    lines = report.side_by_side([("t", thesis), ("m", mixed)]).splitlines()
    assert "| car1 model | - | car |" in lines and "| trailer1 model | - | trailer |" in lines
    assert "| follower2 model | diffdrive | - |" in lines
    assert "| trailer1 distance error min / max, flatness | - / - | -0.5 / 0.25 |" in lines
    assert "| follower2 bearing error min / max, flatness | -1 / 2 | - / - |" in lines
    assert "| follower1 distance error min / max, pid | -0.5 / 0.25 | - / - |" in lines
    assert not any(line.startswith("| car1 distance error min / max, pid") for line in lines)  # no pid car
    plain = report.side_by_side([("t", thesis)])
    assert " model |" not in plain  # no model rows without a mixed team
