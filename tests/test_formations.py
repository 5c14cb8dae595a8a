"""Formations of many robots: shapes, graphs, batching, backends, team metrics, animation."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from flatsim import formations as fm
from flatsim import metrics, simulate
from flatsim.scenarios import ScenarioError, formation, from_mapping, load


@pytest.mark.parametrize("shape", fm.SHAPES)
def test_shapes_keep_neighbours_at_least_spacing_apart(shape):
    off = fm.shape_offsets(shape, 12, 0.4)
    pts = np.vstack([[0, 0], off])
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)[np.triu_indices(13, 1)]
    assert d.min() == pytest.approx(0.4, rel=1e-9)


def test_column_is_single_file_behind():
    np.testing.assert_allclose(fm.shape_offsets("column", 3, 0.5), [[-0.5, 0], [-1.0, 0], [-1.5, 0]])


@pytest.mark.parametrize("topology", fm.TOPOLOGIES)
def test_l_phi_and_offsets_are_inverse(topology, rng):
    off = rng.uniform(-3, 3, (9, 2))
    par = fm.parents(topology, 9)
    np.testing.assert_allclose(fm.l_phi_to_offsets(fm.offsets_to_l_phi(off, par), par), off, atol=1e-12)


def test_parent_validation():
    with pytest.raises(ValueError, match="cycle"):
        fm.check_parents([2, 1])
    with pytest.raises(ValueError, match="itself"):
        fm.check_parents([0, 2])
    with pytest.raises(ValueError, match="topology"):
        fm.parents("ring", 3)


def test_formation_scenario_names_and_geometry():
    sc = formation(4, "wedge", spacing=0.5, topology="chain")
    assert [f.name for f in sc.followers] == ["follower1", "follower2", "follower3", "follower4"]
    assert [f.parent for f in sc.followers] == ["leader", "follower1", "follower2", "follower3"]
    # follower k starts exactly at its (l, phi) from its parent's start (eq 28 with theta = 0)
    starts = {"leader": sc.leader.start, **{f.name: f.start for f in sc.followers}}
    for f in sc.followers:
        p = starts[f.parent]
        np.testing.assert_allclose(f.start[:2], [p[0] - f.l * np.cos(f.phi), p[1] - f.l * np.sin(f.phi)], atol=1e-12)


def test_formation_rejects_unknown_overrides_and_shapes():
    with pytest.raises(ScenarioError, match="unknown override"):
        formation(3, speed=2)
    with pytest.raises(ScenarioError, match="shape"):
        formation(3, shape="star")


def test_formation_from_toml_table(tmp_path):
    path = tmp_path / "f.toml"
    path.write_text(
        'duration = 2.0\ncontrollers = ["flatness"]\n[leader]\nstart = [0.0, 0.0, 0.0]\ngoal = [1.0, 0.0, 0.0]\n'
        "flatness = { rho0_x = 2.0, rho1_x = 1.0, rho0_y = 9.0, rho1_y = 6.0 }\n"
        '[formation]\nn_followers = 5\nshape = "grid"\nspacing = 0.3\ntopology = "tree"\n'
    )
    sc = load(path)
    assert len(sc.followers) == 5 and sc.followers[4].parent == "follower2"


def test_batched_variants_equal_separate_runs():
    """Simulating all controllers in one batch gives the numbers of each controller alone."""
    sc = dataclasses.replace(load("thesis"), duration=3.0)
    together = simulate.run(sc)
    for variant in sc.controllers:
        alone = simulate.run(dataclasses.replace(sc, controllers=(variant,)))
        for robot, st in alone.states[variant].items():
            np.testing.assert_allclose(together.states[variant][robot], st, rtol=0, atol=1e-12)


ALIGNED = {"start": [0.0, 0.0, float(np.arctan2(0.5, 1.5))], "goal": [1.5, 0.5, 0.0],
           "flatness": {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0}}


@pytest.mark.parametrize("topology, n", [("chain", 3), ("tree", 6)])
def test_chains_and_trees_started_in_formation_stay_in_it(topology, n):
    """Leader aligned with its plan, followers at their (l, phi): every reference is met from t = 0.

    Only depth <= 3 with follow = "pose": with epsilon = 0.01 a chain amplifies a deviation
    by 1e3-1e5 per link while the team is near rest (string instability), so the RK4
    truncation error (it shrinks about 4^4 when dt is quartered, so it is not rounding)
    reaches millimetres at the fourth link; tests/test_chains.py covers follow = "reference".
    """
    r = simulate.run(formation(n, "wedge", spacing=0.4, topology=topology, leader=ALIGNED, record_dt=0.01))
    f = r.metrics["controllers"]["flatness"]
    assert set(f) == {"leader", *[f"follower{i}" for i in range(1, n + 1)]}
    for i in range(1, n + 1):
        assert f[f"follower{i}"]["position_error"]["max"] < 1e-6, (topology, i)


def test_backends_agree_on_a_formation():
    sc = formation(6, "grid", spacing=0.4, topology="tree", controller=["flatness", "pid", "open_loop"],
                   duration=1.0, leader=ALIGNED)
    runs = [simulate.run(sc, backend="casadi", compiled=c) for c in (True, False)] + [simulate.run(sc, "numpy")]
    for variant in sc.controllers:
        for robot in runs[0].states[variant]:
            for other in runs[1:]:
                np.testing.assert_allclose(runs[0].states[variant][robot], other.states[variant][robot],
                                           rtol=0, atol=1e-9)


def test_recording_interval_subsamples_the_same_trajectory():
    sc = formation(3, "line", duration=1.0, controller="flatness")
    full = simulate.run(sc)
    coarse = simulate.run(dataclasses.replace(sc, record_dt=0.01))
    assert len(coarse.time) == 101
    np.testing.assert_allclose(coarse.states["follower2"], full.states["follower2"][::10], atol=1e-12)


def test_closest_approach_and_safety_warning():
    """A column 0.3 m apart is closer than a 0.5 m safety radius from the start.

    Started in formation with the leader aligned with its straight plan, every follower
    meets its reference from t = 0 and the column translates rigidly along the line: the
    closest approach is the spacing itself, 0.3 m, between two neighbours in the column.
    """
    sc = formation(3, "column", spacing=0.3, duration=1.0, safety_radius=0.5, leader=ALIGNED)
    m = simulate.run(sc).metrics
    team = m["team"]["flatness"]
    assert team["min_distance"] == pytest.approx(0.3, abs=1e-6) and team["first_below_safety_radius"] == 0.0
    a, b = sorted(team["min_distance_pair"])
    assert {a, b} <= {"leader", "follower1", "follower2", "follower3"} and a != b
    order = ["leader", "follower1", "follower2", "follower3"]
    assert abs(order.index(a) - order.index(b)) == 1  # neighbours in the column
    assert len(metrics.safety_warnings(m)) == 1


def test_closest_approach_of_known_tracks():
    t = np.linspace(0, 2, 201)
    xy = np.zeros((201, 2, 2))
    xy[:, 1, 0] = 2 - 2 * t  # second robot passes through the first at t = 1... offset 0.1 laterally
    xy[:, 1, 1] = 0.1
    d, when, pair, _ = metrics.closest_approach(t, xy)
    assert d == pytest.approx(0.1) and when == pytest.approx(1.0) and pair == (0, 1)


@pytest.mark.slow
def test_animate_cli_writes_a_gif(tmp_path):
    out = tmp_path / "res"
    sc_path = tmp_path / "s.toml"
    sc_path.write_text(
        'duration = 1.0\ncontrollers = ["flatness"]\n[leader]\nstart = [0.0, 0.0, 0.0]\ngoal = [0.5, 0.0, 0.0]\n'
        "flatness = { rho0_x = 2.0, rho1_x = 1.0, rho0_y = 9.0, rho1_y = 6.0 }\n"
        '[formation]\nn_followers = 2\nshape = "line"\n'
    )
    run = [sys.executable, "-m", "flatsim"]
    proc = subprocess.run([*run, "simulate", "--scenario", str(sc_path), "--out", str(out), "--no-figures",
                           "--no-animation"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run([*run, "animate", str(out), "--out", str(tmp_path / "a.gif"), "--frames", "4"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "a.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    proc = subprocess.run([*run, "animate", str(tmp_path), "--out", str(tmp_path / "b.gif")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "timeseries.npz" in proc.stderr


def test_from_mapping_rejects_both_followers_and_formation():
    base = {"duration": 1.0, "leader": {"start": [0, 0, 0], "goal": [1, 0, 0],
                                        "flatness": {"rho0_x": 1, "rho1_x": 1, "rho0_y": 1, "rho1_y": 1}},
            "formation": {"n_followers": 2}, "followers": [{"l": 1, "phi": 0, "start": [0, 0, 0]}]}
    with pytest.raises(ScenarioError, match="not both"):
        from_mapping(base)
