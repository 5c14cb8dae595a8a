"""flatsim.scenarios: the shipped files agree with the dissertation's tables (flatsim.thesis),
defaults come from the dataclasses, names are validated against the registries."""

from __future__ import annotations

import copy
import dataclasses
import tomllib

import pytest

from flatsim import planning, scenarios, thesis, torque_control
from flatsim.scenarios import ScenarioError, TorqueLevel, from_mapping, shipped_mapping
from flatsim.schema import ResourceError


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


# ----------------------------------------------------------------------------- inputs that must not break (issue 15)


def _formation(**table):
    def edit(m):
        m.pop("followers")
        m["formation"] = {"n_followers": 2, **table}
    return edit


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m.__setitem__("duration", 1e308), "scenario.duration: magnitude must be <= 1e+09"),
        (lambda m: m.__setitem__("record_dt", 10**400), "scenario.record_dt: magnitude must be <= 1e+09"),
        (lambda m: m.__setitem__("record_dt", 20.0), "scenario.record_dt: must not exceed duration (15.0), got 20.0"),
        (lambda m: m.__setitem__("record_dt", 0.0015), "scenario.record_dt: must be a whole multiple of dt (0.001)"),
        (lambda m: m.update(duration=1.0, dt=0.3), "scenario.dt: must divide duration (1.0) into whole steps, got 0.3"),
        (lambda m: m.__setitem__("torque_level", {"poles": [-1e308, -1.0, -2.0]}),
         "scenario.torque_level.poles: expected 3 negative real poles of magnitude <= 1e+09"),
        (lambda m: m.__setitem__("torque_level", {"dt": 0.007}),
         "scenario.torque_level.dt: must divide duration (15.0) into whole steps"),
        (_formation(topology=[0.5, 0]), "scenario.formation.topology[0]: expected a whole number >= 0, got 0.5"),
        (_formation(topology=[0]), "scenario.formation.topology: expected a name or 2 parent indices, got 1"),
        (_formation(topology="x" * 10**5), "scenario.formation.topology: unknown topology (or a list of parents) 'xxx"),
        (_formation(shape=[[0, 1], [0, "a"]]), "scenario.formation.shape[1][1]: expected a finite number, got 'a'"),
        (_formation(n_followers=2.5), "scenario.formation.n_followers: expected a whole number >= 1, got 2.5"),
        (lambda m: m["followers"][0].__setitem__("name", "a/../../../escaped"),
         "scenario.followers[0].name: use letters, digits"),
        (lambda m: m["followers"][0].__setitem__("name", "n" * 300),
         "scenario.followers[0].name: at most 64 characters"),
        (lambda m: m["followers"][1].__setitem__("name", "a\x00b"), "scenario.followers[1].name: use letters, digits"),
        (lambda m: m.__setitem__("name", "../../../ESCAPED"), "scenario.name: use letters, digits"),
        (lambda m: m["followers"][1].__setitem__("name", "follower1"),
         "scenario.followers[1].name: duplicate robot name 'follower1'"),
        (lambda m: m["params"].__setitem__("m", 1e300), "scenario.params.m: magnitude must be <= 1e+09"),
    ],
)
def test_hostile_values_are_one_line_naming_the_field(edit, message):
    m = shipped_mapping("thesis")
    edit(m)
    with pytest.raises(ScenarioError) as info:
        from_mapping(m)
    text = str(info.value)
    assert text.startswith(message) and "\n" not in text and len(text) < 400, text


@pytest.mark.parametrize(
    ("edit", "cause"),
    [
        (lambda m: m.__setitem__("dt", 1e-12), "1.5e+13 steps (duration / dt)"),
        (lambda m: m.update(duration=1e6), "1e+09 steps (duration / dt)"),
        (_formation(n_followers=1e18), "x 1000000000000000001 robots"),
    ],
)
def test_runs_beyond_the_memory_limit_fail_before_allocating(edit, cause, monkeypatch):
    """The estimate is a lower bound of what is needed too: 1.5e13 steps of 8-byte half-step times alone
    are 240 TB, 1e18 robots' first recorded state 80 EB; both far above any limit."""
    monkeypatch.setenv("FLATSIM_MAX_MEMORY_GB", "1000")
    m = shipped_mapping("thesis")
    edit(m)
    with pytest.raises(ResourceError) as info:
        from_mapping(m)
    assert str(info.value).startswith("scenario: ") and cause in str(info.value)
    assert "more than the limit of 1e+03 GB" in str(info.value)


def test_the_memory_limit_is_overridden_by_the_scenario(monkeypatch):
    monkeypatch.setenv("FLATSIM_MAX_MEMORY_GB", "0.001")  # 1 MB: nothing fits
    m = shipped_mapping("thesis")
    with pytest.raises(ResourceError, match="more than the limit of 0.001 GB"):
        from_mapping(copy.deepcopy(m))
    m["max_memory_gb"] = 100.0
    assert from_mapping(m).max_memory_gb == 100.0


def test_the_estimate_grows_with_steps_robots_and_samples():
    """Twice the steps at most doubles the size-dependent part; recording every 10th step shrinks it."""
    from flatsim.scenarios.resources import BASE_BYTES, estimate_bytes

    base = estimate_bytes(15.0, 1e-3, 1, 2, 4) - BASE_BYTES
    assert estimate_bytes(15.0, 5e-4, 1, 2, 4) - BASE_BYTES == pytest.approx(2 * base, rel=1e-3)
    assert estimate_bytes(15.0, 1e-3, 10, 2, 4) - BASE_BYTES < base / 2
    assert estimate_bytes(15.0, 1e-3, 1, 5, 4) > estimate_bytes(15.0, 1e-3, 1, 2, 4)


def test_a_shipped_scenario_loads_from_a_file_too(tmp_path):
    from importlib import resources

    path = tmp_path / "mine.toml"
    path.write_text(resources.files("flatsim.scenarios").joinpath("thesis.toml").read_text())
    assert scenarios.load(path) == scenarios.load("thesis")  # ``source`` differs and is not compared
    assert scenarios.load(path).source == str(path)


# ----------------------------------------------------------------------------- to_toml / dump


def _round_trip(sc):
    text = sc.to_toml()
    assert text == scenarios.dump(sc)
    return from_mapping(tomllib.loads(text), source="dumped")


@pytest.mark.parametrize("name", ["thesis", "thesis-corrected"])
def test_shipped_scenarios_survive_to_toml(name, tmp_path):
    sc = scenarios.load(name)
    assert _round_trip(sc) == sc
    (tmp_path / "s.toml").write_text(sc.to_toml())
    assert scenarios.load(tmp_path / "s.toml") == sc


@pytest.mark.parametrize(
    "build",
    [
        lambda: scenarios.formation(5, "wedge"),
        lambda: scenarios.formation(4, "grid", topology="chain", controller=["pid", "flatness"], follow="reference",
                                    record_dt=0.01, duration=3.0),
        lambda: scenarios.formation(3, [[-0.5, 0.5], [-0.5, -0.5], [-1.0, 0.0]], topology=[0, 0, 1],
                                    plant="torque", perturbations={"disturbance": {"kind": "sinusoid",
                                                                                   "amplitude": [0.01, -0.01],
                                                                                   "frequency": 1.5},
                                                                   "noise": {"pose": [0.001, 0.0, 0.0]},
                                                                   "mismatch": {"m": 1.2}, "torque_limit": 0.5,
                                                                   "seed": 12, "leader_delay": 0.05}),
    ],
)
def test_formation_teams_survive_to_toml(build):
    sc = build()
    back = _round_trip(sc)
    assert back == sc and back.followers == sc.followers and back.perturbations == sc.perturbations


def test_the_examples_of_docs_scenarios_md_load_as_pasted():
    from pathlib import Path

    from flatsim import sweep

    text = (Path(__file__).resolve().parents[1] / "docs" / "SCENARIOS.md").read_text()
    blocks = [b.split("```", 1)[0] for b in text.split("```toml\n")[1:]]
    assert len(blocks) == 2
    sc = from_mapping(tomllib.loads(blocks[0]), source="wedge.toml")
    assert sc.name == "wedge" and len(sc.followers) == 4 and {f.parent for f in sc.followers} == {"leader"}
    sw = sweep.from_mapping(tomllib.loads(blocks[1]), source="eps.toml")
    assert len(sweep.expand(sw)) == 2
