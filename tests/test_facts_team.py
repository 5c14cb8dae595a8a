"""The batch layout of a team, by hand (issue 18, mutation shard of ``flatsim/sim/team.py``).

``build_team`` orders robots by tree level, robots with followers first within a level,
every controller variant side by side; each follower points at its parent's row in the
same variant. The expected orders below are worked out from that rule for a chain and a
tree; gains, offsets and starts are the scenario's own.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flatsim import scenarios
from flatsim.control import FLAT_GAINS, PID_GAINS
from flatsim.sim.layout import KIND_FLATNESS, KIND_OPEN_LOOP, KIND_PID, P
from flatsim.sim.team import build_team


def test_a_chain_is_laid_out_level_by_level_with_variants_side_by_side():
    sc = scenarios.formation(3, "column", spacing=0.5, topology="chain", controller=["flatness", "pid"])
    team = build_team(sc)
    assert team.n == 8
    assert team.robot == ("leader", "leader", "follower1", "follower1", "follower2", "follower2", "follower3",
                          "follower3")
    assert team.variant == ("flatness", "pid") * 4
    assert team.parent.tolist() == [-1, -1, 0, 1, 2, 3, 4, 5]  # the parent's row in the same variant
    assert [(g.robots.start, g.robots.stop, g.level, g.has_children) for g in team.groups] == [
        (0, 2, 0, True), (2, 4, 1, True), (4, 6, 2, True), (6, 8, 3, False)]
    assert team.kind.tolist() == [KIND_FLATNESS, KIND_FLATNESS] + [KIND_FLATNESS, KIND_PID] * 3
    np.testing.assert_allclose(team.l_phi, [[0, 0], [0, 0]] + [[0.5, 0.0]] * 6, atol=1e-15)
    assert team.index("pid", "follower2") == 5 and team.index("flatness", "leader") == 0
    with pytest.raises(KeyError) as err:
        team.index("pid", "follower9")
    assert err.value.args[0] == "no robot 'follower9' in variant 'pid'"


def test_within_a_level_robots_with_followers_come_first():
    sc = scenarios.formation(3, "line", spacing=0.5, topology="tree", controller=["flatness"])
    team = build_team(sc)  # parents [0, 0, 1]: follower1 leads follower3, follower2 leads nobody
    assert team.robot == ("leader", "follower1", "follower2", "follower3")
    assert team.parent.tolist() == [-1, 0, 0, 1]
    assert [(g.robots.start, g.robots.stop, g.level, g.has_children) for g in team.groups] == [
        (0, 1, 0, True), (1, 2, 1, True), (2, 3, 1, False), (3, 4, 2, False)]


def test_gains_kinds_offsets_and_starts_come_from_the_scenario():
    sc = scenarios.load("thesis")
    sc = dataclasses.replace(sc, controllers=("open_loop", "flatness", "pid", "pid_as_printed"))
    team = build_team(sc)
    leaders = [i for i, r in enumerate(team.robot) if r == "leader"]
    assert [team.variant[i] for i in leaders] == ["open_loop", "flatness", "pid", "pid_as_printed"]
    lead_kind = {"flatness": KIND_FLATNESS, "pid": KIND_PID}[sc.leader.controller]
    assert team.kind[leaders].tolist() == [KIND_OPEN_LOOP, lead_kind, lead_kind, lead_kind]
    for i in leaders:
        np.testing.assert_array_equal(team.flat_gains[i], [sc.leader.flatness.get(g, 0.0) for g in FLAT_GAINS])
        np.testing.assert_array_equal(team.pid_gains[i], np.zeros(len(PID_GAINS)))
        np.testing.assert_array_equal(team.start[i], sc.leader.start)
        assert team.parent[i] == -1 and team.follow_reference[i] == 0.0
    kinds = {"open_loop": KIND_OPEN_LOOP, "flatness": KIND_FLATNESS, "pid": KIND_PID, "pid_as_printed": KIND_PID}
    for f in sc.followers:
        for variant in sc.controllers:
            i = team.index(variant, f.name)
            assert team.kind[i] == kinds[variant] and team.printed[i] == (variant == "pid_as_printed")
            np.testing.assert_array_equal(team.l_phi[i], [f.l, f.phi])
            np.testing.assert_array_equal(team.flat_gains[i], [f.flatness.get(g, 0.0) for g in FLAT_GAINS])
            np.testing.assert_array_equal(team.pid_gains[i], [f.pid.get(g, 0.0) for g in PID_GAINS])
            np.testing.assert_array_equal(team.start[i], f.start)
            assert team.robot[team.parent[i]] == f.parent and team.variant[team.parent[i]] == variant
    assert team.open_loop.tolist() == [i for i, v in enumerate(team.variant) if v == "open_loop"]
    assert team.printed.dtype == float and team.start.dtype == float


def test_follow_reference_and_the_parameter_matrix():
    sc = scenarios.formation(2, "column", spacing=0.4, topology="chain", controller=["flatness", "open_loop"])
    relayed = dataclasses.replace(sc, followers=tuple(dataclasses.replace(f, follow="reference")
                                                     for f in sc.followers))
    team = build_team(relayed)
    assert team.follow_reference.tolist() == [0.0 if r == "leader" else 1.0 for r in team.robot]
    assert build_team(sc).follow_reference.tolist() == [0.0] * team.n
    M = team.param_matrix()
    assert M.shape == (team.n, P.size)
    masks = M[:, P.masks]
    for i in range(team.n):
        assert masks[i].tolist() == [float(team.kind[i] == k) for k in (KIND_OPEN_LOOP, KIND_FLATNESS, KIND_PID)]
    np.testing.assert_array_equal(M[:, P.flat_gains], team.flat_gains)
    np.testing.assert_array_equal(M[:, P.pid_gains], team.pid_gains)
    np.testing.assert_array_equal(M[:, P.printed].ravel(), team.printed)
    np.testing.assert_array_equal(M[:, P.l_phi], team.l_phi)
    np.testing.assert_array_equal(M[:, P.follow_reference].ravel(), team.follow_reference)
