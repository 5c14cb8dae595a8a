"""Followers of followers in mixed teams (issue 16, item 3 follow-up, gap 3).

Facts: (1) on a circle of radius ``R`` about ``c`` at angular rate ``w`` every flat row is
``F^(n) = (i w)^n (F - c)`` (complex plane) and the heading jet is ``[theta, w, 0, 0, ...]``;
a formation reference at ``(l, phi)`` of it is again such a circle; (2) the path
``F = (t, t^2 / 2)`` has heading ``atan t``, whose derivatives are ``1 / (1 + t^2)``,
``-2 t / (1 + t^2)^2`` and ``(6 t^2 - 2) / (1 + t^2)^3``; (3) an error that starts on one mode
``e = c e^(p t)`` of the poles' ODE stays on it, ``e^(n) = p^n e``; (4) a chain of followers behind
a leader on a straight line ends at the composed offsets ``p_k = p_parent - l_k e^(i phi_k)``, and
behind a leader on a circle of radius ``R`` with ``phi = 0`` on circles of radii
``sqrt(R^2 + l_1^2)``, ``sqrt(R^2 + l_1^2 + l_2^2)`` (each one ``-i R_parent - l`` from the centre in
its parent's heading frame) -- exactly only if the parent's broadcast carries the right
derivatives (the feed-forward of eqs 28-30).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatsim import model, models, scenarios, simulate
from flatsim.sim.mixed import (
    MAX_JET_ORDER,
    Follower,
    formation_rows,
    gains_from_poles,
    heading_rows,
    simulate_team,
    tracked_flat_rows,
)
from tests.test_mixed_params import SPEED, _circle, _straight


def _circle_rows(R: float, w: float, t: float, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat rows 0..k-1 and the centre of the circle F = (R sin wt, R - R cos wt)."""
    c = 1j * R
    z = -1j * R * np.exp(1j * w * t) + c
    rows = [z] + [(1j * w) ** n * (z - c) for n in range(1, k)]
    return np.array([[v.real, v.imag] for v in rows]), np.array([c.real, c.imag])


def test_formation_rows_above_three_continue_the_generated_eqs_28_30() -> None:
    """Rows 4, 5 are the time derivatives of the generated rows 3, 4 along a polynomial parent path and
    heading (central differences, error ``O(h^2)``); on a circle every row is ``(i w)^n (p_ref - c)``."""
    rng = np.random.default_rng(7)
    cx, cy, ch = (np.polynomial.Polynomial(rng.normal(size=9) / 3) for _ in range(3))
    lp = np.array([0.7, 0.3])

    def rows_at(t: float, k: int) -> np.ndarray:
        flat = np.array([[cx.deriv(n)(t), cy.deriv(n)(t)] for n in range(k)])
        return formation_rows(flat, np.array([ch.deriv(n)(t) for n in range(k)]), lp, k)

    t, h = 0.4, 1e-4
    got = rows_at(t, 6)
    assert np.array_equal(got[:4], rows_at(t, 4))  # rows 0-3: the generated eqs 28-30 as they are
    for n in (4, 5):  # row n - 1 of the n rows (the generated row 3, then the recursion's row 4), differentiated
        fd = (rows_at(t + h, n)[n - 1] - rows_at(t - h, n)[n - 1]) / (2 * h)
        assert got[n] == pytest.approx(fd, rel=1e-6, abs=1e-6)


def test_formation_rows_of_a_circle_are_circles() -> None:
    R, w, t, lp = 1.5, 0.4, 2.0, np.array([0.6, 0.4])
    flat, c = _circle_rows(R, w, t, 8)
    heading = np.array([w * t, w, 0, 0, 0, 0, 0, 0])
    got = formation_rows(flat, heading, lp, 8)
    z = got[0, 0] + 1j * got[0, 1] - (c[0] + 1j * c[1])
    assert abs(z) == pytest.approx(abs(-1j * R - lp[0] * np.exp(1j * lp[1])), abs=1e-12)
    for n in range(1, 8):
        want = (1j * w) ** n * z
        assert got[n] == pytest.approx([want.real, want.imag], abs=1e-12)


def test_heading_rows_of_a_parabola_and_of_a_circle() -> None:
    t = 0.7
    flat = np.array([[t, t * t / 2], [1.0, t], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    got = heading_rows(flat, math.atan(t), 4, epsilon=0.0)
    s = 1 + t * t
    assert got == pytest.approx([math.atan(t), 1 / s, -2 * t / s**2, (6 * t * t - 2) / s**3], abs=1e-12)
    flat, _ = _circle_rows(1.5, 0.4, 2.0, 8)
    assert heading_rows(flat, 0.8, 7, epsilon=0.0) == pytest.approx([0.8, 0.4, 0, 0, 0, 0, 0], abs=1e-12)


def test_tracked_flat_rows_follow_the_error_mode_of_the_poles() -> None:
    car = models.get("car")
    p, c = -2.0, np.array([0.03, -0.02])
    gains = np.stack([gains_from_poles((p, -2.5, -3.0))] * 2)
    R, _ = _circle_rows(1.5, 0.4, 1.0, 7)
    state = car.flat_to_tracking_state(R[:3] - np.array([p**k * c for k in range(3)]))
    got = tracked_flat_rows(car, state, R, gains, None, 7)
    assert got == pytest.approx(R - np.array([p**n * c for n in range(7)]), abs=1e-12)


def _chain(plan, x0s, l_phis, duration, epsilon=0.01, kinds=("car", "car")):
    names = [f"f{i + 1}" for i in range(len(l_phis))]
    followers = [Follower(n, k, lp, (-2.0, -2.5, -3.0), x0, parent)
                 for n, k, lp, x0, parent in zip(names, kinds, l_phis, x0s, ["leader", *names[:-1]], strict=True)]
    return simulate_team(plan, followers, leader_x0=[0, 0, 0, SPEED], dt=0.01, epsilon=epsilon, duration=duration)


@pytest.mark.slow
def test_a_chain_of_a_car_and_a_trailer_settles_to_the_offsets_from_each_parent() -> None:
    l_phis = [(0.8, math.radians(20)), (0.7, -math.radians(25))]
    want = [np.array([0.0, 0.0])]
    for l_des, phi in l_phis:
        want.append(want[-1] - l_des * np.array([math.cos(phi), math.sin(phi)]))
    x0s = []
    for (mod, off), pos in zip(((models.get("car"), 0.04), (models.get("trailer"), -0.03)), want[1:], strict=True):
        x0s.append(tuple(mod.flat_to_tracking_state(np.array([pos + [0, off], [SPEED, 0.0], [0.0, 0.0]]))))
    run = _chain(_straight(16.0), x0s, l_phis, 16.0, kinds=("car", "trailer"))
    lead = run.positions["leader"][-1]
    for name, offset in zip(("f1", "f2"), want[1:], strict=True):
        assert np.linalg.norm(run.positions[name][-1] - (lead + offset)) < 1e-6, name
    for name, (l_des, phi) in zip(("f1", "f2"), l_phis, strict=True):
        assert run.l_phi[name][-1] == pytest.approx([l_des, phi], abs=1e-6)  # measured to its parent
        assert abs(run.l_phi[name][0, 0] - l_des) + abs(run.l_phi[name][0, 1] - phi) > 0.02


@pytest.mark.slow
def test_a_chain_of_two_cars_on_a_circle_ends_on_the_composed_circles() -> None:
    R, l1, l2 = 1.5, 0.6, 0.5
    radii = [math.hypot(R, l1), math.sqrt(R * R + l1 * l1 + l2 * l2)]
    car = models.get("car")
    x0s = []
    for r_k in radii:  # start 3 cm inside the final circle, at its speed, heading along x
        x0s.append(tuple(car.flat_to_tracking_state(np.array([[0.0, R - r_k + 0.03], [SPEED * r_k / R, 0.0],
                                                              [0.0, 0.0]]))))
    run = _chain(_circle(R, 14.0), x0s, [(l1, 0.0), (l2, 0.0)], 14.0, epsilon=1e-6)
    for name, r_k in zip(("f1", "f2"), radii, strict=True):
        x, y = run.positions[name][-1]
        assert math.hypot(x, y - R) == pytest.approx(r_k, abs=1e-6), name
        assert np.linalg.norm(run.references[name][-1] - run.positions[name][-1]) < 1e-6
        assert run.states[name][-1, 4] == pytest.approx(math.atan(0.25 / r_k), abs=1e-6)  # delta = atan(L / R)


@pytest.mark.slow
def test_a_scenario_chain_measures_each_follower_to_its_parent() -> None:
    """``parent = "car1"`` in a scenario: the car's motion is the same numbers as without a child
    (it does not depend on it), the trailer's metrics are its separation and bearing to the car."""
    m = scenarios.shipped_mapping("mixed")
    f1, f2 = m["followers"]
    f1["start"] = [-f1["l"] * math.cos(f1["phi"]), -f1["l"] * math.sin(f1["phi"]), 0.0]  # on their references
    f2["start"] = [f1["start"][0] - 0.55 * math.cos(f2["phi"]), f1["start"][1] - 0.55 * math.sin(f2["phi"]), 0.0]
    alone = simulate.run(scenarios.from_mapping(m), check_step=False)
    f2["parent"], f2["l"] = "car1", 0.55
    run = simulate.run(scenarios.from_mapping(m), check_step=False)
    assert np.array_equal(run.states["car1"], alone.states["car1"])
    # desired minus measured (flatsim.metrics: eq 49's sign)
    measured = [0.55, f2["phi"]] - model.formation_measure(run.states["car1"][:, :3], run.states["trailer1"][:, :2])
    got = run.metrics["controllers"]["flatness"]["trailer1"]
    assert got["distance_error"]["final"] == pytest.approx(measured[-1, 0], abs=1e-12)
    assert got["bearing_error"]["final"] == pytest.approx(measured[-1, 1], abs=1e-12)
    assert abs(measured[-1, 0]) < 5e-3 and abs(measured[-1, 1]) < 5e-3
    # the trailer swings while the car starts from rest: reported, with the car's speed then (docs/SCENARIOS.md)
    assert alone.metrics["warnings"] == []
    (line,) = run.metrics["warnings"]
    e = np.linalg.norm(run.references["flatness"]["trailer1"] - run.states["trailer1"][:, :2], axis=1)
    k = int(np.argmax(e))
    assert line.startswith(f"warning: mixed flatness: trailer1's max formation error {e[k]:.3g} m (t = "
                           f"{run.time[k]:.3g} s) is ")
    assert f"car1 moving at {abs(run.states['car1'][k, 3]):.3g} m/s" in line
    assert e[k] > 10 * np.max(np.linalg.norm(run.references["flatness"]["car1"] - run.states["car1"][:, :2], axis=1))


def test_a_follower_of_a_follower_builds_on_its_pose_and_a_chain_too_deep_is_refused() -> None:
    m = scenarios.shipped_mapping("mixed")
    m["followers"][1]["parent"] = "car1"
    m["followers"][1]["follow"] = "reference"
    with pytest.raises(ValueError, match=r"^scenario\.followers\.trailer1\.follow: "):
        simulate.run(scenarios.from_mapping(m))
    deep = scenarios.formation(MAX_JET_ORDER, topology="chain", models="car", controller="flatness", duration=1.0,
                               dt=0.01)
    with pytest.raises(ValueError) as info:
        simulate.run(deep)
    assert str(info.value).startswith(f"followers.follower{MAX_JET_ORDER - 2}.parent: at depth {MAX_JET_ORDER - 2} "
                                      f"a model of relative degree 3 needs the leader plan's derivatives up to order "
                                      f"{MAX_JET_ORDER + 1} > {MAX_JET_ORDER}")
    with pytest.raises(ValueError, match=r"^followers\.f2\.parent: 'f3' is not the leader or an earlier follower"):
        simulate_team(_straight(1.0), [Follower("f1", "car", (0.5, 0.0), (-1.0, -2.0, -3.0)),
                                       Follower("f2", "car", (0.5, 0.0), (-1.0, -2.0, -3.0), parent="f3")])
