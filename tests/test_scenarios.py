"""flatsim.scenarios: the shipped files agree with the dissertation's tables (flatsim.thesis),
defaults come from the dataclasses, names are validated against the registries."""

from __future__ import annotations

import copy
import dataclasses

import pytest

from flatsim import planning, scenarios, thesis, torque_control
from flatsim.scenarios import ScenarioError, TorqueLevel, from_mapping, shipped_mapping


@pytest.mark.parametrize("name", ["thesis", "thesis-corrected"])
def test_shipped_scenarios_transcribe_tables_3_to_5_and_the_gains(name):
    sc = scenarios.load(name)
    assert dataclasses.asdict(sc.params) == thesis.TABLE3
    assert sc.leader.start == thesis.TABLE4["start"] and sc.leader.goal == thesis.TABLE4["goal"]
    assert sc.duration == thesis.TABLE4["duration"]
    assert sc.leader.flatness == thesis.FLATNESS_GAINS["leader"]
    assert [f.name for f in sc.followers] == list(thesis.TABLE5)
    for f in sc.followers:
        table5 = thesis.TABLE5[f.name]
        assert (f.l, f.phi, f.start, f.parent) == (table5["l"], table5["phi"], table5["start"], "leader")
        assert f.flatness == thesis.FLATNESS_GAINS[f.name] and f.pid == thesis.PID_GAINS[f.name]


def test_formation_followers_get_the_thesis_gains_of_follower1():
    sc = scenarios.formation(3, controller=["pid", "flatness"])
    assert all(f.flatness == thesis.FLATNESS_GAINS["follower1"] for f in sc.followers)
    assert all(f.pid == thesis.PID_GAINS["follower1"] for f in sc.followers)
    assert scenarios.DEFAULT_FLATNESS == thesis.FLATNESS_GAINS["follower1"]
    assert scenarios.DEFAULT_PID == thesis.PID_GAINS["follower1"]


def _minimal() -> dict:
    m = shipped_mapping("thesis")
    for key in ("dt", "control"):
        m.pop(key)
    return m


def test_omitted_fields_take_the_thesis_values():
    """The thesis file states dt = 1 ms, epsilon = 0.01 m/s and N = 100 rad/s (sections 4.3-5.2);
    a file that omits them gets the same scenario."""
    assert from_mapping(_minimal(), source="thesis") == scenarios.load("thesis")


def test_torque_level_table_defaults_and_values():
    m = _minimal()
    m["torque_level"] = {}
    assert from_mapping(m).torque_level == TorqueLevel()
    corrected = scenarios.load("thesis-corrected").torque_level
    assert corrected == TorqueLevel(torque_limit=0.007)  # the file restates the other defaults
    m["torque_level"] = {"epsilon": 0.0, "saturation": "scale"}  # no regularisation is allowed
    assert from_mapping(m).torque_level == TorqueLevel(epsilon=0.0, saturation="scale")
    assert scenarios.load("thesis").torque_level is None


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"poles": [-1.0, 2.0, -3.0]}, "scenario.torque_level.poles: expected 3 negative real poles"),
        ({"poles": [-1.0, -2.0]}, "scenario.torque_level.poles: expected 3 negative real poles"),
        ({"dt": 0}, "scenario.torque_level.dt: must be > 0, got 0"),
        ({"epsilon": -0.1}, "scenario.torque_level.epsilon: must be >= 0"),
        ({"saturation": "soft"}, "scenario.torque_level.saturation: unknown saturation mode 'soft'"),
        ({"k_omega": "x"}, "scenario.torque_level.k_omega: expected a finite number, got 'x'"),
        ({"komega": 1.0}, "scenario.torque_level.komega: unknown key"),
    ],
)
def test_torque_level_errors_name_the_field(table, message):
    m = _minimal()
    m["torque_level"] = table
    with pytest.raises(ScenarioError) as info:
        from_mapping(m)
    assert str(info.value).startswith(message) and "\n" not in str(info.value)


def test_saturation_modes_come_from_torque_control(monkeypatch):
    m = _minimal()
    m["torque_level"] = {"saturation": "smooth"}
    monkeypatch.setattr(torque_control, "SATURATION_MODES", (*torque_control.SATURATION_MODES, "smooth"))
    assert from_mapping(m).torque_level.saturation == "smooth"


def test_planner_names_come_from_the_planning_registry(monkeypatch):
    m = _minimal()
    m["leader"]["planner"] = "my_planner"
    with pytest.raises(ScenarioError, match=r"scenario.leader.planner: unknown planner 'my_planner' \(expected one of "
                                            r"\('quintic', 'rest_to_rest'"):
        from_mapping(copy.deepcopy(m))
    monkeypatch.setitem(planning.PLANNERS, "my_planner", planning.PLANNERS["quintic"])
    assert from_mapping(m).leader.planner == "my_planner"


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m["followers"][0].__setitem__("phi", "x"),
         "scenario.followers[0].phi: expected a finite number, got 'x'"),
        (lambda m: m["followers"][1]["pid"].pop("kd_y"), "scenario.followers[1].pid.kd_y: required field is missing"),
        (lambda m: m.__setitem__("dt", 20.0), "scenario.dt: must not exceed duration (15.0), got 20.0"),
        (lambda m: m["leader"].__setitem__("goal", [1.0, 2.0]), "scenario.leader.goal: expected [x, y, theta]"),
        (lambda m: m.__setitem__("perturbations", {"seed": -1}),
         "scenario.perturbations.seed: expected a whole number >= 0, got -1"),
        (lambda m: m.__setitem__("perturbations", {"disturbance": {"amplitude": [0.1, 0.0]}}),
         'scenario.perturbations: torque-level perturbations need plant = "torque"'),
        (lambda m: m.__setitem__("formation", {"n_followers": 2}),
         "scenario.formation: give either [formation] or [[followers]], not both"),
        (lambda m: m.__setitem__("colour", "red"), "scenario.colour: unknown key (expected one of ["),
    ],
)
def test_errors_are_one_line_naming_the_dotted_field(edit, message):
    m = shipped_mapping("thesis")
    edit(m)
    with pytest.raises(ScenarioError) as info:
        from_mapping(m)
    assert str(info.value).startswith(message) and "\n" not in str(info.value), str(info.value)


def test_public_names_are_reexported():
    for name in ("load", "from_mapping", "formation", "available", "Scenario", "ScenarioError", "Leader", "Follower",
                 "Perturbations", "TorqueLevel", "CONTROLLERS", "LEADER_CONTROLLERS", "PLANTS", "DISTURBANCES",
                 "FLATNESS_GAINS", "PID_GAINS", "DEFAULT_FLATNESS", "DEFAULT_PID"):
        assert hasattr(scenarios, name), name
    assert set(scenarios.__all__) <= set(dir(scenarios))
    hints = {f.name: f.type for f in dataclasses.fields(scenarios.Scenario)}
    assert hints["torque_level"] == "TorqueLevel | None"
