"""The command line: ``flatsim compare``, ``flatsim simulate --compare``, usage and exit status."""

from __future__ import annotations

import dataclasses
import json

import pytest

from flatsim import RobotParams, planning, postprocess, scenarios
from flatsim.__main__ import main


def _write(folder, metrics: dict) -> None:
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(json.dumps(metrics))


@pytest.fixture
def two_results(tmp_path):
    """A result folder without and one with torque-plant runs (a short plan, coarse steps)."""
    start, goal = (0.0, 0.0, 0.0), (1.0, 0.4, 0.0)
    plan = planning.plan_between("rest_to_rest", start, goal, 3.0)
    cfg = dataclasses.replace(scenarios.load("thesis-corrected").torque_level, dt=0.05, torque_limit=None)
    ex = {"planner": "rest_to_rest", "plan": postprocess.boundary_facts(plan, start, goal, RobotParams()),
          "torque_level": postprocess.torque_plant_runs(plan, RobotParams(), cfg)}
    flat = {"leader": {"position_error": {"max": 0.25}},
            "follower1": {"distance_error": {"min": -0.5, "max": 0.75}, "bearing_error": {"min": 0.125, "max": 1.5}}}
    _write(tmp_path / "runs" / "thesis", {"scenario": "thesis", "controllers": {"flatness": flat}})
    _write(tmp_path / "runs" / "thesis-corrected", {"scenario": "thesis-corrected", "controllers": {}, "corrected": ex})
    return tmp_path


def test_usage_names_the_console_script(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert out.startswith("usage: flatsim ")
    for command in ("simulate", "compare", "animate", "scenarios", "check", "sweep"):
        assert command in out


def test_compare_writes_one_column_per_scenario_and_the_torque_figure(two_results, capsys):
    runs = two_results / "runs"
    out = two_results / "report" / "REPORT.md"
    assert main(["compare", str(runs / "thesis"), str(runs / "thesis-corrected"), "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# Results: `thesis` and `thesis-corrected` side by side")
    header = next(line for line in text.splitlines() if line.startswith("| | "))
    # links relative to the report's folder, one column each
    assert header == ("| | [`thesis`](../runs/thesis/REPORT.md) "
                      "| [`thesis-corrected`](../runs/thesis-corrected/REPORT.md) |")
    rows = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| ")}
    assert rows["| leader planner"] == "| leader planner | - | rest_to_rest |"
    assert rows["| leader max position error, flatness (m)"].endswith("| 0.25 | - |")
    assert rows["| follower1 bearing error min / max, flatness"].endswith("| 0.125 / 1.5 | - / - |")
    assert "| torque plant, torque flatness: max torque (N m) | - | " in text
    assert "torque plant, torque flatness saturated" not in text  # no torque limit, no saturated runs
    assert (out.parent / "thesis-corrected_torque_plant.png").stat().st_size > 1000
    assert not (out.parent / "thesis_torque_plant.png").exists()
    assert capsys.readouterr().out.strip() == f"wrote {out}"


def test_compare_without_metrics_exits_2_with_one_line(tmp_path, capsys):
    out = tmp_path / "REPORT.md"
    assert main(["compare", str(tmp_path / "missing"), "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: DIR: ") and "missing" in lines[0]
    assert not out.exists()


def test_simulate_compare_to_a_missing_folder_fails_before_writing(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["simulate", "--scenario", "thesis", "--out", str(out), "--no-figures", "--no-animation",
                 "--compare", str(tmp_path / "missing")])
    assert code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --compare: ")
    assert not out.exists()
