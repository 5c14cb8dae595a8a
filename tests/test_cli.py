"""The command line: ``flatsim compare``, ``flatsim simulate --compare``, usage and exit status."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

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


def test_version_and_help_show_defaults(capsys):
    from flatsim import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"flatsim {__version__}"
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert out.startswith("usage: flatsim simulate ")
    assert "(default: thesis)" in out and "(default: casadi)" in out


def test_cache_subcommand_calls_the_compile_cache(monkeypatch, capsys):
    from flatsim import compiled

    monkeypatch.setattr(compiled, "clear_cache", lambda: 3, raising=False)
    monkeypatch.setattr(compiled, "cache_info", lambda: {"directory": "/c", "files": 2}, raising=False)
    assert main(["cache", "clear"]) == 0
    assert capsys.readouterr().out.strip() == "removed 3 files from the compile cache"
    assert main(["cache", "info"]) == 0
    assert capsys.readouterr().out.splitlines() == ["directory: /c", "files: 2"]


@pytest.mark.parametrize("make, flag", [
    (lambda d: d / "report", "--out"),  # a directory, not a file
    (lambda d: (d / "f").write_text("x") and d / "f" / "REPORT.md", "--out"),  # parent is a file
])
def test_compare_checks_its_output_before_writing(two_results, capsys, make, flag):
    (two_results / "report").mkdir()
    out = make(two_results)
    assert main(["compare", str(two_results / "runs" / "thesis"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {flag}: ")
    assert list((two_results / "report").iterdir()) == []


def test_compare_rejects_a_corrupt_metrics_file_naming_it(tmp_path, capsys):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "metrics.json").write_text("{not json")
    assert main(["compare", str(tmp_path / "r"), "--out", str(tmp_path / "REPORT.md")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: DIR: ") and "metrics.json" in err and "\n" not in err


@pytest.mark.parametrize("special", ["/dev/zero", "fifo", "latin1.toml"])
def test_scenario_files_that_are_not_text_files_exit_2(tmp_path, capsys, special):
    import os

    if special == "fifo":
        special = str(tmp_path / "fifo")
        os.mkfifo(special)
    elif special == "latin1.toml":
        special = str(tmp_path / special)
        Path(special).write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    assert main(["simulate", "--scenario", special, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --scenario: ") and special in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_animate_writes_next_to_the_results_by_default(tmp_path, capsys, monkeypatch):
    from flatsim import results, simulate

    sc = scenarios.formation(1, "line", duration=1.0, dt=0.05)
    res = tmp_path / "res"
    results.save(simulate.run(sc, backend="numpy"), res, figures=False)
    monkeypatch.chdir(tmp_path)
    assert main(["animate", str(res), "--frames", "3"]) == 0
    assert (res / "formation.gif").stat().st_size > 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == [".res.lock", "res"]
