"""Trajectory limits against the closed form of the Table 4 plan (issue 18, mutation shard of limits.py).

The thesis plan is the straight minimum-jerk line ``F = d (10 tau^3 - 15 tau^4 + 6 tau^5)``,
``|d| = sqrt(1.5^2 + 0.5^2)``, ``T = 15`` s. On it, by hand: ``omega = 0``; the speed peaks at
``T/2`` with ``|d| 15 / (8 T)``; each wheel spins at ``v / r`` (eq 11 with ``omega = 0``);
each wheel torque is ``r m v_dot / 2`` (eq 19 with ``omega = 0``), whose peak is at
``tau = (3 - sqrt 3) / 6`` with ``v_dot = |d| 10 / (sqrt 3 T^2)``. Time scaling ``t -> a t``
divides speeds by ``a`` and torques by ``a^2`` (``min_duration``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatsim import RobotParams
from flatsim import planning as pl
from flatsim.planning.limits import LimitReport, Limits, Peak, check_limits, min_duration
from flatsim.planning.polynomial import quintic

D = math.hypot(1.5, 0.5)
P = RobotParams()
V_PEAK = D * 15 / (8 * 15)
TAU_PEAK = P.r * P.m * D * 10 / (math.sqrt(3) * 15**2) / 2
T_TAU = (3 - math.sqrt(3)) / 6 * 15


@pytest.mark.parametrize("samples", [400, 3])
def test_peaks_of_the_thesis_plan_by_hand(samples):
    # 3 samples per piece (t = 0, 5, 10, 15) miss every peak: golden-section search must find them
    rep = check_limits(pl.thesis_plan(), samples_per_piece=samples)
    v, w, ws, tau = (rep.peaks[k] for k in ("v", "omega", "wheel_speed", "torque"))
    assert v.value == pytest.approx(V_PEAK, rel=1e-12) and v.time == pytest.approx(7.5, abs=1e-6)
    assert w.value == pytest.approx(0.0, abs=1e-12)
    assert ws.value == pytest.approx(V_PEAK / P.r, rel=1e-12) and ws.time == pytest.approx(7.5, abs=1e-6)
    assert tau.value == pytest.approx(TAU_PEAK, rel=1e-9)
    assert min(abs(tau.time - T_TAU), abs(tau.time - (15 - T_TAU))) < 1e-4
    assert v.index is None and w.index is None and ws.index in (0, 1) and tau.index in (0, 1)
    assert rep.duration == 15.0 and rep.ok and rep.worst == ("", 0.0)


def test_the_faster_wheel_is_named_and_mirrors_with_the_turn():
    left = quintic([[0, 0], [0.3, 0], [0, 0]], [[1, 1], [0, 0.3], [0, 0]], 5.0)  # turning left: omega > 0
    right = quintic([[0, 0], [0.3, 0], [0, 0]], [[1, -1], [0, -0.3], [0, 0]], 5.0)
    a, b = check_limits(left), check_limits(right)
    assert a.peaks["wheel_speed"].index == 0 and b.peaks["wheel_speed"].index == 1  # eq 11: v +- b omega
    for k in ("v", "omega", "wheel_speed", "torque"):
        assert a.peaks[k].value == pytest.approx(b.peaks[k].value, rel=1e-9)
        assert a.peaks[k].time == pytest.approx(b.peaks[k].time, abs=1e-6)
    assert a.peaks["omega"].value > 0.1


def test_limits_compared_and_reported():
    rep = check_limits(pl.thesis_plan(), limits={"v": 0.1, "torque": 1.0})
    assert rep.peaks["v"].limit == 0.1 and rep.peaks["omega"].limit is None
    assert rep.peaks["v"].ratio == pytest.approx(V_PEAK / 0.1) and not rep.peaks["v"].ok and not rep.ok
    assert rep.peaks["torque"].ok and rep.peaks["omega"].ratio == 0.0
    assert rep.worst == ("v", pytest.approx(V_PEAK / 0.1))
    rows = str(rep).splitlines()
    assert rows[:2] == ["| quantity | max | at t (s) | limit | ok |", "|---|---|---|---|---|"]
    assert rows[2] == f"| v (m/s) | {V_PEAK:.6g} | 7.5000 | 0.1 | NO |"
    assert rows[3].startswith("| omega (rad/s) | ") and rows[3].endswith(" | - | yes |")
    assert rows[4] == f"| wheel_speed (rad/s) | {V_PEAK / P.r:.6g} | 7.5000 | - | yes |"
    assert rows[5].startswith(f"| torque (N m) | {TAU_PEAK:.6g} | ") and rows[5].endswith(" | 1 | yes |")
    assert len(rows) == 6


def test_peak_ok_within_a_relative_1e9_and_worst_picks_the_largest_ratio():
    assert Peak(1 + 1e-10, 0.0, 1.0).ok and not Peak(1 + 1e-8, 0.0, 1.0).ok and Peak(5.0, 0.0).ok
    assert Peak(2.0, 0.0, 4.0).ratio == 0.5 and Peak(2.0, 0.0).ratio == 0.0
    rep = LimitReport(1.0, {"v": Peak(1.0, 0.0, 4.0), "omega": Peak(3.0, 0.0, 4.0), "torque": Peak(9.0, 0.0)})
    assert rep.worst == ("omega", 0.75) and rep.ok
    assert not LimitReport(1.0, {"v": Peak(1.0, 0.0, 0.5)}).ok and LimitReport(1.0).ok


@pytest.mark.parametrize(("which", "expected_a"), [
    ({"v": V_PEAK / 2}, 2.0),
    ({"wheel_speed": V_PEAK / P.r / 3}, 3.0),
    ({"torque": TAU_PEAK / 9}, 3.0),                              # torques scale as 1/a^2
    ({"v": 2 * V_PEAK}, 0.5),                                     # a loose limit: a shorter plan
    ({"v": V_PEAK / 1.5, "torque": TAU_PEAK / 4}, 2.0),           # the binding limit wins
    ({"v": V_PEAK / 2.5, "torque": TAU_PEAK / 4, "omega": 1.0}, 2.5),
])
def test_min_duration_scales_by_the_binding_limit(which, expected_a):
    T = min_duration(pl.thesis_plan(), limits=which)
    assert T == pytest.approx(15 * expected_a, rel=1e-8)
    rep = check_limits(pl.thesis_plan().scaled(T), limits=which)
    assert rep.ok and rep.worst[1] == pytest.approx(1.0, rel=1e-8)  # met with equality


def test_min_duration_errors():
    with pytest.raises(ValueError) as err:
        min_duration(pl.thesis_plan(), limits={})
    assert str(err.value) == "limits: at least one limit is needed for a minimum duration"
    still = quintic((1.0, 2.0), (1.0, 2.0), 3.0)
    with pytest.raises(ValueError) as err:
        min_duration(still, limits={"v": 1.0})
    assert str(err.value) == "traj: the trajectory does not move, so it has no minimum duration"


def test_check_limits_input_errors():
    with pytest.raises(ValueError) as err:
        check_limits(np.zeros(3))  # type: ignore[arg-type]
    assert str(err.value) == "traj: expected a FlatTrajectory, got ndarray"
    with pytest.raises(ValueError) as err:
        check_limits(pl.thesis_plan(), samples_per_piece=2)
    assert str(err.value) == "samples_per_piece must be >= 3"


def test_limits_validation_and_coercion():
    lim = Limits(v=1, torque=np.float32(0.5))
    assert lim.items() == {"v": 1.0, "torque": 0.5} and isinstance(lim.v, float)
    assert Limits.coerce(None) == Limits() and Limits().items() == {}
    assert Limits.coerce(lim) is lim
    assert Limits.coerce({"omega": 2.0, "v": None}) == Limits(omega=2.0)
    for bad in (0, -1.0, math.inf, math.nan, True, "1"):
        with pytest.raises(ValueError) as err:
            Limits(wheel_speed=bad)  # type: ignore[arg-type]
        assert str(err.value) == f"limits.wheel_speed must be a finite positive number or None, got {bad!r}"
    with pytest.raises(ValueError) as err:
        Limits.coerce({"speed": 1.0})
    assert str(err.value) == "limits.speed: unknown limit (expected one of ['omega', 'torque', 'v', 'wheel_speed'])"
    with pytest.raises(ValueError) as err:
        Limits.coerce([1.0])  # type: ignore[arg-type]
    assert str(err.value) == "limits: expected Limits, a mapping or None, got list"


def test_the_robot_parameters_enter_the_peaks():
    # eq 11: wheel rates scale as 1 / r; eq 19 on a straight line: torques as r m
    rep = check_limits(pl.thesis_plan(), RobotParams(m=22.0, r=0.05))
    assert rep.peaks["wheel_speed"].value == pytest.approx(V_PEAK / 0.05, rel=1e-12)
    assert rep.peaks["torque"].value == pytest.approx(4 * TAU_PEAK, rel=1e-9)
    assert rep.peaks["v"].value == pytest.approx(V_PEAK, rel=1e-12)
    T = min_duration(pl.thesis_plan(), RobotParams(m=22.0, r=0.05), limits={"torque": TAU_PEAK})
    assert T == pytest.approx(15 * 2, rel=1e-8)  # 4 x the torque: twice the duration


@pytest.mark.parametrize("samples", [400, 3])
def test_every_piece_is_searched_and_the_higher_later_peak_wins(samples):
    # the thesis line, then a 2 s quintic of 1 m: speed peaks 0.198 m/s at 7.5 s and 15/16 m/s at 16 s
    c = pl.chain([pl.thesis_plan(), quintic((1.5, 0.5), (2.5, 0.5), 2.0)])
    v = check_limits(c, samples_per_piece=samples).peaks["v"]
    assert v.value == pytest.approx(15 / 16, rel=1e-12) and v.time == pytest.approx(16.0, abs=1e-6)
