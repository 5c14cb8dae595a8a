"""flatsim.metrics on a hand-built team trajectory: every number of ``metrics.json``
(position, distance and bearing errors, formation error, closest approach, safety warning)
computed by hand from four samples, eq 27 for ``(l, phi)`` and eq 49's sign."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from flatsim import metrics, scenarios

T = np.array([0.0, 1.0, 2.0, 3.0])
#: follower1 (l = 1, phi = 0, reference (-1, 0)): on it, 3 m behind, at (-1, 1), 1 m ahead (bearing pi)
F1 = np.array([[-1.0, 0.0], [-3.0, 0.0], [-1.0, 1.0], [1.0, 0.0]])


def _result(safety_radius: float, f1xy: np.ndarray = F1, followers: bool = True) -> SimpleNamespace:
    base = scenarios.load("thesis")
    f1, f2 = (dataclasses.replace(f, l=l_, phi=0.0, parent="leader") for f, l_ in zip(base.followers, (1.0, 2.0),
                                                                                       strict=True))
    sc = dataclasses.replace(base, controllers=("flatness",), followers=(f1, f2) if followers else (),
                             safety_radius=safety_radius,
                             perturbations=dataclasses.replace(base.perturbations, torque_limit=0.01))
    zeros = np.zeros((4, 2))

    def st(xy: np.ndarray) -> np.ndarray:
        return np.column_stack([xy, np.zeros(4), np.ones(4)])

    f2xy = np.tile([-2.0, 0.0], (4, 1))
    states = {"leader": st(zeros), "follower1": st(f1xy), "follower2": st(f2xy)}
    refs = {"leader": zeros, "follower1": np.tile([-1.0, 0.0], (4, 1)), "follower2": f2xy}
    #: follower1's wheel torques: at the 0.01 N m limit on [0, 1) and [2, 3), so saturated 2 s
    tq = {r: np.zeros((4, 2)) for r in states}
    tq["follower1"] = np.array([[0.01, 0.0], [0.0, 0.005], [0.01, -0.01], [0.0, 0.0]])
    if not followers:
        states, refs, tq = ({"leader": d["leader"]} for d in (states, refs, tq))
    return SimpleNamespace(scenario=sc, time=T, states={"flatness": states}, references={"flatness": refs},
                           torques={"flatness": tq})


def test_team_metrics_by_hand() -> None:
    m = metrics.team_metrics(_result(0.5))
    f1 = m["controllers"]["flatness"]["follower1"]
    pos = f1["position_error"]  # [0, 2, 1, 2]
    assert (pos["min"], pos["max"], pos["final"]) == (0.0, 2.0, 2.0)
    assert pos["rms"] == pytest.approx(1.5, rel=1e-15)
    assert set(pos) == {"min", "max", "rms", "final"}  # no settling for positions
    assert f1["torque"] == {"max_abs": 0.01, "saturated_time": 2.0}
    assert m["controllers"]["flatness"]["leader"]["torque"] == {"max_abs": 0.0, "saturated_time": 0.0}
    assert m["scenario"] == "thesis"
    d = f1["distance_error"]  # l_ref - l = [0, 1 - 3, 1 - sqrt 2, 0]
    assert d["min"] == pytest.approx(-2.0, abs=1e-15) and d["max"] == pytest.approx(0.0, abs=1e-15)
    assert d["rms"] == pytest.approx(math.sqrt((4 + (1 - math.sqrt(2)) ** 2) / 4), rel=1e-14)
    assert d["final"] == pytest.approx(0.0, abs=1e-15)
    b = f1["bearing_error"]  # phi_ref - phi = [0, 0, pi/4, pi] (wrapped: -pi -> pi)
    assert b["max"] == pytest.approx(math.pi, abs=1e-15) and b["final"] == pytest.approx(math.pi, abs=1e-15)
    assert b["min"] == pytest.approx(0.0, abs=1e-15)
    assert b["rms"] == pytest.approx(math.sqrt((math.pi**2 / 16 + math.pi**2) / 4), rel=1e-14)
    # band max(2 % of |0|, 1 mm) = 1 mm: last outside at t = 2, so settled at t = 3; the bearing ends outside
    assert d["settling_time"] == 3.0 and d["settling_band"] == metrics.SETTLING_FLOOR["distance"]
    assert b["settling_time"] is None and b["settling_band"] == metrics.SETTLING_FLOOR["bearing"]
    assert b["initial"] == 0.0 and d["initial"] == 0.0
    f2 = m["controllers"]["flatness"]["follower2"]
    assert f2["position_error"]["max"] == 0.0 and abs(f2["distance_error"]["max"]) < 1e-15
    assert "distance_error" not in m["controllers"]["flatness"]["leader"]
    team = m["team"]["flatness"]
    assert team["formation_error_max"] == 2.0
    assert team["formation_error_rms"] == pytest.approx(math.sqrt(9 / 8), rel=1e-15)
    assert team["min_distance"] == pytest.approx(1.0, rel=1e-15) and team["min_distance_time"] == 0.0
    assert team["min_distance_pair"] == ["leader", "follower1"]
    assert team["first_below_safety_radius"] is None and metrics.safety_warnings(m) == []


def test_safety_warning_first_instant_below_the_radius() -> None:
    """Radius 1.2 m: pairs 1 m apart at t = 0 are inside it; radius 1 m is not crossed (strict <)."""
    m = metrics.team_metrics(_result(1.2))
    assert m["team"]["flatness"]["first_below_safety_radius"] == 0.0
    (line,) = metrics.safety_warnings(m)
    assert "within 1 m" in line and "leader and follower1" in line
    assert metrics.team_metrics(_result(1.0))["team"]["flatness"]["first_below_safety_radius"] is None


def test_torque_summary_two_samples() -> None:
    """Two samples, the first at the limit: saturated for the one interval, 0.1 s."""
    out = metrics.torque_summary(np.array([0.0, 0.1]), np.array([[0.0, -0.02], [0.0, 0.0]]), 0.02)
    assert out == {"max_abs": 0.02, "saturated_time": 0.1}


def test_settling_times_of_a_follower_that_settles() -> None:
    """Follower 1 starts at (-1, 1) (errors 1 - sqrt 2 and pi/4) and sits on its reference from
    t = 1: both errors settle at t = 1 (bands 2 % of the initial errors, above the floors)."""
    f1 = np.array([[-1.0, 1.0], [-1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]])
    m = metrics.team_metrics(_result(0.5, f1))["controllers"]["flatness"]["follower1"]
    assert m["distance_error"]["settling_time"] == 1.0 and m["bearing_error"]["settling_time"] == 1.0
    assert m["bearing_error"]["settling_band"] == pytest.approx(0.02 * math.pi / 4, rel=1e-14)
    assert m["distance_error"]["settling_band"] == pytest.approx(0.02 * (math.sqrt(2) - 1), rel=1e-14)


def test_a_team_of_one_has_no_closest_pair() -> None:
    team = metrics.team_metrics(_result(0.5, followers=False))["team"]["flatness"]
    assert team["min_distance"] is None and "formation_error_max" not in team


def test_settling_band_default_has_no_floor() -> None:
    assert metrics.settling_band(np.array([3.0, 0.0])) == pytest.approx(0.06, rel=1e-15)


def test_team_summary_of_one_controller_by_hand() -> None:
    """``team_summary`` alone: follower errors [0, 2, 1, 2] and [0] * 4 (max 2, rms sqrt(9 / 8));
    follower1 is 1 m from the leader at t = 0 (the closest pair); radius 1.2 m is crossed at t = 0."""
    team = metrics.team_summary(_result(1.2), "flatness")
    assert team["safety_radius"] == 1.2
    assert team["formation_error_max"] == 2.0
    assert team["formation_error_rms"] == pytest.approx(math.sqrt(9 / 8), rel=1e-15)
    assert team["min_distance"] == pytest.approx(1.0, rel=1e-15) and team["min_distance_time"] == 0.0
    assert team["min_distance_pair"] == ["leader", "follower1"]
    assert team["first_below_safety_radius"] == 0.0
    alone = metrics.team_summary(_result(0.5, followers=False), "flatness")
    assert alone["min_distance"] is None and "formation_error_max" not in alone


def test_row_summaries_by_hand() -> None:
    """Default floor 0: row 0's band is 2 % of 3 = 0.06, last outside at t = 1, settled at t = 2;
    a row of zeros never leaves its zero band (0.0); a row outside at the end never settles."""
    t = np.array([0.0, 1.0, 2.0, 3.0])
    e = np.array([[3.0, 1.0, 0.05, 0.01], [0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 2.0]])
    r0, r1, r2 = metrics.row_summaries(t, e)
    assert (r0["min"], r0["max"], r0["final"], r0["initial"]) == (0.01, 3.0, 0.01, 3.0)
    assert r0["rms"] == pytest.approx(math.sqrt((9 + 1 + 0.0025 + 0.0001) / 4), rel=1e-15)
    assert r0["settling_band"] == pytest.approx(0.06, rel=1e-15) and r0["settling_time"] == 2.0
    assert r1["settling_time"] == 0.0 and r1["settling_band"] == 0.0 and r1["rms"] == 0.0
    assert r2["settling_time"] is None and r2["settling_band"] == pytest.approx(0.02, rel=1e-15)
    # a floor of 1: row 0 is outside only at t = 0 (1 is not > 1), settled at t = 1
    assert metrics.row_summaries(t, e, floor=1.0)[0]["settling_time"] == 1.0
    assert set(metrics.row_summaries(t, e, settle=False)[0]) == {"min", "max", "rms", "final"}


def test_row_summaries_reduce_in_double_precision() -> None:
    """float32 errors [1, 2, 3]: rms sqrt(14 / 3) to double precision, not float32's 2.1602468..."""
    (r,) = metrics.row_summaries(np.array([0.0, 1.0, 2.0]), np.array([[1.0, 2.0, 3.0]], dtype=np.float32))
    assert r["rms"] == pytest.approx(math.sqrt(14 / 3), rel=1e-15)
