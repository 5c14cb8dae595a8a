"""The string-stability study (review/string_stability.py): facts about a 3-deep column chain."""

from __future__ import annotations

import numpy as np
import pytest

from review import string_stability as ss

BASE = ss.BASE


def test_predicted_gain_is_spacing_times_rho0_over_twice_eps():
    """g(v) = v / (v^2 + eps^2) peaks at 1 / (2 eps) (at v = eps): 0.4 * 3 / 0.02 = 60."""
    v = np.linspace(1e-4, 1.0, 200001)
    assert np.max(v / (v**2 + 0.01**2)) == pytest.approx(1 / (2 * 0.01), rel=1e-6)
    assert ss.predicted_gain(0.01, 0.4, 3.0) == pytest.approx(60.0)


def test_reference_following_gain_at_most_3_on_the_turning_plan():
    """follow = "reference": every link's max error within 3x of its parent's (turning plan)."""
    g = ss.gains(ss.link_errors("reference", **BASE))
    assert np.all(g <= 3.0), g


def test_reference_following_does_not_pass_a_deviation_on():
    """A 1e-6 m sideways start offset of follower 1 does not reach follower 2 at all under
    follow = "reference" (its reference is the leader's pose plus offsets), while under
    follow = "pose" it arrives amplified."""
    kw = {**BASE, "plan": "straight", "seed": 1e-6}
    ref = ss.link_errors("reference", **kw)
    pose = ss.link_errors("pose", **kw)
    assert ref[0] == pytest.approx(1e-6, rel=0.05)
    assert ref[1] < 1e-9
    assert pose[1] > 10 * pose[0]


def test_pose_following_linear_regime_gain_grows_as_eps_decreases_and_with_spacing():
    """Linear regime (set seed on the straight plan): the gain is independent of the seed size
    (linearity), grows as eps decreases, and is proportional to the spacing (l delta_theta)."""
    kw = {**BASE, "plan": "straight", "seed": 1e-6}
    g = ss.gains(ss.link_errors("pose", **kw))[0]
    g_small_seed = ss.gains(ss.link_errors("pose", **{**kw, "seed": 1e-7}))[0]
    g_large_eps = ss.gains(ss.link_errors("pose", **{**kw, "epsilon": 0.02}))[0]
    g_double_l = ss.gains(ss.link_errors("pose", **{**kw, "spacing": 0.8}))[0]
    assert g_small_seed == pytest.approx(g, rel=0.01)
    assert g > 1.3 * g_large_eps > 1.0
    assert g_double_l / g == pytest.approx(2.0, rel=0.1)
