"""Chains of followers: the heading jerk in the broadcast, string stability, follow = "reference"."""

from __future__ import annotations

import numpy as np
import pytest

from flatsim import simulate
from flatsim.scenarios import formation

#: the heading-aware rest-to-rest plan of thesis-corrected: the team turns while it starts
TURN = {"start": [0.0, 0.0, 0.0], "goal": [1.5, 0.5, 0.0], "planner": "rest_to_rest",
        "flatness": {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0}}
#: the quintic straight-line plan, the leader started along it
STRAIGHT = {"start": [0.0, 0.0, float(np.arctan2(0.5, 1.5))], "goal": [1.5, 0.5, 0.0],
            "flatness": {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0}}


def link_errors(r: simulate.Result, n: int) -> np.ndarray:
    m = r.metrics["controllers"]["flatness"]
    return np.array([m[f"follower{i}"]["position_error"]["max"] for i in range(1, n + 1)])


def test_grandchild_gets_the_heading_jerk_feed_forward():
    """The leader's theta''' enters the child's reference jerk, hence the child's broadcast
    omega_dot and the grandchild's reference acceleration. With it, the grandchild of a
    depth-2 column chain on the turning plan stays within 5 mm (3.0e-2 m with theta''' = 0)."""
    r = simulate.run(formation(2, "column", spacing=0.4, topology="chain", leader=TURN, record_dt=0.01),
                     check_step=False)
    assert link_errors(r, 2)[1] < 5e-3


def test_follow_reference_chain_is_as_good_as_everyone_on_the_leader():
    """follow = "reference": each reference is the leader's measured pose plus the composed
    offsets, so a 10-deep chain is within 3x (in fact equal to) the same team on the leader."""
    kw = dict(shape="column", spacing=0.4, leader=TURN, record_dt=0.01, follow="reference")
    chain = link_errors(simulate.run(formation(10, topology="chain", **kw), check_step=False), 10)
    star = link_errors(simulate.run(formation(10, topology="leader", **kw), check_step=False), 10)
    assert np.all(chain <= 3 * star), (chain, star)
    assert star.max() < 5e-3


def test_pose_following_chain_amplifies_and_is_reported():
    """Predecessor-following near rest amplifies a deviation link by link (string
    instability): the 5-deep straight chain grows by far more than 100x per link past the
    third and run() says so in metrics["warnings"]."""
    r = simulate.run(formation(5, "column", spacing=0.4, topology="chain", leader=STRAIGHT, record_dt=0.01),
                     check_step=False)
    e = link_errors(r, 5)
    assert e[4] > 100 * e[3] > 0
    assert any("follower5" in w and "string instability" in w for w in r.metrics["warnings"])
    ok = simulate.run(formation(5, "column", spacing=0.4, topology="chain", leader=STRAIGHT, record_dt=0.01,
                                follow="reference"), check_step=False)
    assert ok.metrics["warnings"] == [] and link_errors(ok, 5).max() < 1e-6


@pytest.mark.parametrize("follow, n", [("pose", 2), ("reference", 4)])
def test_backends_agree_on_relayed_references(follow, n):
    """Deeper pose-following chains on the turning plan spin up near rest (a 4-deep wedge
    reaches 30 rad of heading in 0.3 s), where rounding differences grow past 1e-9."""
    sc = formation(n, "wedge", spacing=0.4, topology="chain", leader=TURN, controller=["flatness", "pid"],
                   duration=3.0, follow=follow)
    a, b = simulate.run(sc, check_step=False), simulate.run(sc, backend="numpy", check_step=False)
    for variant in sc.controllers:
        for robot in a.states[variant]:
            np.testing.assert_allclose(a.states[variant][robot], b.states[variant][robot], rtol=0, atol=1e-9)
