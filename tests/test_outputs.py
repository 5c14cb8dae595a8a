"""Outputs for any scenario, from names that cannot escape (issue 13 item 3, issue 15 item 2)."""

from __future__ import annotations

import dataclasses
import json
import string
from importlib import resources

import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flatsim import io, plots, postprocess, report, results, scenarios, simulate
from flatsim.__main__ import main

FOLLOWER = """
[[followers]]
name = "{name}"
l = {l}
phi = 0.2
start = [{x}, -0.1, 0.0]
flatness = {{ rho0_x = 3.0, rho1_x = 2.0, rho0_y = 8.0, rho1_y = 5.0 }}
pid = {{ kp_x = 5.0, ki_x = 0.2, kd_x = 0.0, kp_y = 10.0, ki_y = 0.2, kd_y = 1.0 }}
"""


def _scenario(tmp_path, names, scenario="mine", controllers='["flatness"]'):
    text = (f'name = "{scenario}"\nduration = 1.0\ndt = 0.01\ncontrollers = {controllers}\n[leader]\n'
            'start = [0.0, 0.0, 0.0]\ngoal = [0.4, 0.1, 0.0]\n'
            'flatness = { rho0_x = 2.0, rho1_x = 1.0, rho0_y = 9.0, rho1_y = 6.0 }\n')
    for i, name in enumerate(names):
        text += FOLLOWER.format(name=name, l=0.5 * (i + 1), x=-0.5 * (i + 1))
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def _files_under(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("name, field", [
    ("a/../../../escaped", "scenario.followers[1].name"),
    ("f\\u0000x", "scenario.followers[1].name"),
    ("x" * 300, "scenario.followers[1].name"),
    (".hidden", "scenario.followers[1].name"),
])
def test_unsafe_follower_names_exit_2_naming_the_field_and_write_nothing(tmp_path, capsys, name, field):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    sc = _scenario(work, ["follower1", name])
    before = _files_under(tmp_path)
    assert main(["simulate", "--scenario", str(sc), "--out", str(work / "out"), "--backend", "numpy"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {field}: "), err
    assert _files_under(tmp_path) == before


def test_unsafe_scenario_name_exits_2(tmp_path, capsys):
    sc = _scenario(tmp_path, ["follower1"], scenario="../../../ESCAPED")
    assert main(["simulate", "--scenario", str(sc), "--out", str(tmp_path / "o"), "--backend", "numpy"]) == 2
    assert capsys.readouterr().err.startswith("error: scenario.name: ")
    assert not (tmp_path / "o").exists()


def test_a_scenario_name_read_from_metrics_cannot_place_a_figure_outside(tmp_path):
    """``flatsim compare`` names torque figures after the scenario in metrics.json, which anyone can edit."""
    res = tmp_path / "deep" / "res"
    res.mkdir(parents=True)
    runs = {"torque_flatness": {"torque_series": {"time": [0.0, 1.0], "tau_r": [0.0, 1.0], "tau_l": [0.0, -1.0],
                                                  "position_error": [0.0, 1e-3]}}}
    metrics = {"scenario": "../../../ESCAPED", "controllers": {},
               "corrected": {"planner": "quintic", "plan": {}, "torque_level": {"runs": runs}}}
    (res / "metrics.json").write_text(json.dumps(metrics))
    out = tmp_path / "deep" / "report" / "REPORT.md"
    assert main(["compare", str(res), "--out", str(out)]) == 0
    pngs = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*.png"))
    assert len(pngs) == 1 and pngs[0].parent == out.parent.relative_to(tmp_path)
    assert f"]({pngs[0].name})" in out.read_text()


@settings(max_examples=300, deadline=None)
@given(st.text(st.characters(codec="utf-8"), max_size=400))
def test_safe_filename_is_one_confined_component(text):
    name = io.safe_filename(text)
    assert 0 < len(name) <= io.MAX_FILENAME
    assert set(name) <= set(string.ascii_letters + string.digits + "_.+-")
    assert name not in (".", "..") and not name.startswith(".")
    if io.NAME_PATTERN.fullmatch(text) and len(text) <= io.MAX_FILENAME:
        assert name == text  # safe names are kept as they are


def test_safe_filename_keeps_different_texts_apart():
    assert io.safe_filename("a/b.png") != io.safe_filename("a_b.png")
    assert io.safe_filename("a/b.png").endswith(".png")
    long = io.safe_filename("y" * 500 + ".png")
    assert len(long) == io.MAX_FILENAME and long.endswith(".png")


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """A 3-follower scenario (two controllers) simulated and saved with figures."""
    tmp = tmp_path_factory.mktemp("three")
    sc = scenarios.load(str(_scenario(tmp, ["follower1", "follower2", "follower3"],
                                      controllers='["pid", "flatness"]')))
    result = postprocess.attach(simulate.run(sc, backend="numpy"))
    return result, results.save(result, tmp / "out")


def test_three_followers_get_follower3s_figures_and_team_figures(three):
    _, saved = three
    files = set(saved.files)
    for group in ("pid", "flatness"):
        assert f"follower3_{group}_tracking.png" in files and f"follower3_{group}_formation.png" in files
    assert {"team_formation_error.png", "team_min_distance.png", "team_paths.png"} <= files
    assert all((saved.directory / name).stat().st_size > 5000 for name, _ in saved.figures)
    text = (saved.directory / "REPORT.md").read_text()
    assert "Table 6" not in text  # not the thesis scenario
    assert "![follower3 flatness separation distance and bearing](follower3_flatness_formation.png)" in text


def test_metrics_json_has_a_units_table(three):
    _, saved = three
    m = json.loads((saved.directory / "metrics.json").read_text())
    assert m["units"]["position_error"] == "m" and m["units"]["bearing_error"] == "rad"
    assert m["units"]["team.min_distance"] == "m" and m["units"]["settling_time"] == "s"


def test_table6_only_for_the_thesis_scenario(three):
    result, _ = three
    assert "Table 6" not in report.render(result, [])
    result.scenario = dataclasses.replace(result.scenario, name="thesis")
    assert "## Table 6 (follower 1) against the dissertation" in report.render(result, [])


def test_large_team_gets_team_figures_and_no_long_legends(tmp_path, monkeypatch):
    n = 14
    sc = scenarios.formation(n, "circle", duration=1.0, dt=0.02)
    result = postprocess.attach(simulate.run(sc, backend="numpy"))
    legends: dict[str, int] = {}

    def record(fig, path):
        legends[path.name] = max([len(ax.get_legend().get_texts()) for ax in fig.axes if ax.get_legend()] or [0])
        plt.close(fig)

    monkeypatch.setattr(plots, "_save", record)
    figs = [name for name, _ in plots.all_figures(result, tmp_path)]
    assert "team_paths.png" in figs and "team_formation_error.png" in figs
    assert not any(name.startswith(f"follower{k}_") for name in figs for k in range(3, n + 1))
    assert max(legends.values()) <= plots.MAX_LEGEND, legends
    lines = results.worst_robots(result.metrics, result.primary)
    assert len(lines) == 1 + results.WORST_SHOWN + 1 and lines[-1].strip().startswith(f"... and {n + 1 - 5} more")
    worst = max(result.metrics["controllers"][result.primary].values(), key=lambda m: m["position_error"]["max"])
    assert f"{worst['position_error']['max']:.4g}" in lines[1]


def test_fig32_distinguishes_all_six_series(tmp_path, monkeypatch):
    """Three controllers times two followers: colour by controller, line style by follower."""
    sc = scenarios.load("thesis")
    sc = dataclasses.replace(sc, duration=1.0, dt=0.01)
    result = simulate.run(sc, backend="numpy")
    seen = {}

    def record(fig, path):
        ax = fig.axes[0]
        seen["series"] = {(ln.get_color(), ln.get_linestyle()) for ln in ax.get_lines() if ln.get_color() != "k"}
        plt.close(fig)

    monkeypatch.setattr(plots, "_save", record)
    plots.xy_comparison_figure(result, ["pid_as_printed", "pid", "flatness"], tmp_path / "f.png", "t")
    assert len(seen["series"]) == 6


def test_torque_figure_log_axis_spans_the_positive_errors(tmp_path, monkeypatch):
    err = [0.0, 1e-9, 1e-6, 1e-3]
    runs = {"torque_flatness": {"torque_series": {"time": [0, 1, 2, 3], "tau_r": [0] * 4, "tau_l": [0] * 4,
                                                  "position_error": err}}}
    seen = {}

    def record(fig, path):
        seen["ylim"] = fig.axes[1].get_ylim()
        plt.close(fig)

    monkeypatch.setattr(plots, "_save", record)
    assert plots.torque_figure({"corrected": {"torque_level": {"runs": runs}}}, tmp_path / "t.png")
    lo, hi = seen["ylim"]
    assert lo <= 1e-9 and hi >= 1e-3 and lo > 1e-10  # every drawn point inside, no 1e-16 floor


def test_diverging_run_exits_3_with_one_line_and_overwrites_nothing(tmp_path, capsys):
    # the thesis at dt = 0.5 s: the PID's derivative filter (N = 100 rad/s) is unstable under RK4 for dt > 2.8/N
    sc = resources.files(scenarios).joinpath("thesis.toml").read_text().replace("dt = 0.001 ", "dt = 0.5 ")
    path = tmp_path / "div.toml"
    path.write_text(sc)
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("previous\n")
    code = main(["simulate", "--scenario", str(path), "--out", str(out), "--backend", "numpy"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3, err
    assert len(err) == 1 and "diverged" in err[0] and "dt = 0.5" in err[0]
    assert [p.name for p in out.iterdir()] == ["metrics.json"] and (out / "metrics.json").read_text() == "previous\n"


def test_divergence_names_the_first_robot_and_time():
    sc = scenarios.formation(2, "line", duration=1.0, dt=0.1)
    result = simulate.run(sc, backend="numpy")
    assert results.divergence(result) is None
    result.states["flatness"]["follower2"][4:, 0] = np.inf
    result.states["flatness"]["follower1"][7:, 1] = 2 * results.RUNAWAY
    line = results.divergence(result)
    assert "follower2 under flatness" in line and f"t = {result.time[4]:.4g} s" in line
    with pytest.raises(ValueError, match="^result: .*nothing written"):
        results.check(result)
