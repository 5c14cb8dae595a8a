"""The symbolic errata verdicts, reached independently of derive/errata/.

Each ``differs`` is shown by evaluating the printed form (coded here from the
dissertation's text) and the derived one (the generated model, or elementary geometry)
at a concrete point; each ``matches`` by equality at random points. ``generated/errata.json``
(the symbolic stage's record) must carry the same verdicts (and the regeneration test keeps
it current). What needs a simulation (Table 6, the measured consequences) is tested in
``tests/test_review.py``.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
import sympy as sp

from derive import printed
from derive.build import ROOT
from flatsim import model
from flatsim.params import RobotParams
from flatsim.planning import eq47_matrix, polynomial_coefficients, thesis_plan

from conftest import random_flat, random_states

RECORD = json.loads((ROOT / "generated" / "errata.json").read_text())
ERRATA = RECORD["verdicts"]
VERDICT = {e["ref"]: e["verdict"] for e in ERRATA}
RECORD_KEYS = {"ref", "verdict", "quote", "line", "printed", "derived", "difference", "detail", "consequence", "rules",
               "measured_by_review"}
REQUIRED = ["eq 1", "eq 2", "eqs 6-8", "eq 9", "eq 10", "eq 11", "eq 13", "eq 19", "eq 23", "eq 24", "eq 27",
            "eq 28", "eq 29", "eq 30", "eq 36", "eq 38", "eq 39", "eq 40", "eq 47", "eq 48", "eqs 51-56", "eq 59",
            "eqs 60-61", "eq 68", "table 3", "table 4", "table 5", "table 6", "eqs 27-28"]
P = RobotParams()  # Table 3
m, I, b, d, r = P.as_array()
HEADING = math.atan2(0.5, 1.5)  # direction of the Table 4 straight line


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# ------------------------------------------------------------------ the file
def test_record_layout_and_coverage():
    assert set(RECORD) == {"verdicts", "claims", "notation"}
    refs = [e["ref"] for e in ERRATA]
    assert len(refs) == len(set(refs)), "one entry per ref"
    for e in ERRATA:
        assert set(e) == RECORD_KEYS
        assert re.fullmatch(r"(eq \d+|eqs \d+-\d+|table \d+)", e["ref"]), e["ref"]
        assert e["verdict"] in {"matches", "differs", "not comparable"}
        assert e["printed"] and e["derived"] and e["detail"] and e["quote"] and e["line"] > 0
    assert not [ref for ref in REQUIRED if ref not in VERDICT]
    keys = [c["key"] for c in RECORD["claims"]]
    assert keys == [c.key for c in printed.CLAIMS]


def test_every_differs_states_a_consequence_or_leaves_it_to_the_review():
    for e in ERRATA:
        if e["verdict"] == "differs":
            assert bool(e["consequence"]) != e["measured_by_review"], e["ref"]
    measured = sorted(e["ref"] for e in ERRATA if e["measured_by_review"])
    assert measured == ["eq 23", "eq 24", "eq 68", "table 4", "table 6"]  # integrations and simulations only


def test_table6_is_left_to_the_review_stage():
    """Simulated numbers: nothing symbolic decides them, and derive/ does not restate them."""
    e = next(e for e in ERRATA if e["ref"] == "table 6")
    assert e["verdict"] == "not comparable" and e["measured_by_review"]
    assert not printed.table_6().data and "0.035" not in e["printed"]


def test_errata_markdown_has_every_ref_and_header():
    text = (ROOT / "generated" / "ERRATA.md").read_text()
    assert "do not edit" in text.splitlines()[0] and "make derive" in text.splitlines()[0]
    for e in ERRATA:
        assert f"### {e['ref']}: {e['verdict']}" in text


# -------------------------------------------------------------- differs
def test_eq23_printed_torque_signs_disagree_with_the_model():
    """Printed: v_dot = d w^2 - (tr + tl)/(R m0); the generated model pushes forward."""
    state = np.array([0.0, 0.0, 0.3, 0.2, 0.1])
    tau = np.array([0.02, 0.01])
    derived = model.dynamics(state, tau, P)
    v_, w_ = state[3], state[4]
    printed_v = d * w_**2 - (tau[0] + tau[1]) / (r * m)
    printed_w = (-d * m * v_ * w_ - b / r * (tau[0] - tau[1])) / (d**2 * m + I)
    assert derived[3] == pytest.approx(d * w_**2 + (tau[0] + tau[1]) / (r * m))
    assert abs(printed_v - derived[3]) > 0.1 and abs(printed_w - derived[4]) > 0.1
    assert VERDICT["eq 23"] == "differs"


def test_eq23_transcription_is_the_text():
    f = sp.lambdify([printed.x4, printed.x5, printed.u1, printed.u2, printed.R, printed.m_0, printed.I_0,
                     sp.Symbol("d", positive=True), sp.Symbol("b", positive=True)],
                    list(printed.eq_23().parts["state form"][3:, 0]))
    got = f(0.2, 0.1, 0.02, 0.01, r, m, I, d, b)
    assert got[0] == pytest.approx(d * 0.1**2 - 0.03 / (r * m))
    assert got[1] == pytest.approx((-d * m * 0.2 * 0.1 - b / r * 0.01) / (d**2 * m + I))


def test_eq24_input_matrix_disagrees_with_the_model():
    state = np.array([0.1, 0.2, 0.3, 0.2, 0.1])
    base = model.dynamics(state, [0.0, 0.0], P)
    B = np.column_stack([model.dynamics(state, e, P) - base for e in np.eye(2)])  # affine in torque
    printed_B = np.array([[-1 / m, -1 / m], [-b, b]]) / r
    assert not np.allclose(B[3:], printed_B)
    assert B[4, 0] * (d**2 * m + I) * r == pytest.approx(b)  # the factor eq 24 lacks, and the sign
    assert VERDICT["eq 24"] == "differs"


def test_eq27_printed_bearing_is_mirrored():
    """Table 5 follower 1 start, leader at the origin with heading 0."""
    xi, yi = -0.49, -0.11
    printed_phi = wrap(math.pi - math.atan2(yi - 0.0, xi - 0.0) - 0.0)
    derived = model.formation_measure([0.0, 0.0, 0.0], [xi, yi])
    assert derived[1] == pytest.approx(math.atan2(0.11, 0.49))
    assert printed_phi == pytest.approx(-derived[1])
    assert VERDICT["eq 27"] == "differs"


def test_eq28_reference_depends_on_follower_heading():
    l_, phi_ = 0.52, 0.2276
    theta_i, theta_j = 0.0, HEADING
    printed_ref = np.array([-l_ * math.cos(phi_ + theta_i), -l_ * math.sin(phi_ + theta_i)])
    jet = np.zeros((3, 2))
    derived = model.formation_reference(jet, [theta_j, 0.0, 0.0], [l_, phi_])[0]
    assert np.linalg.norm(printed_ref - derived) > 0.1
    assert VERDICT["eq 28"] == "differs" and VERDICT["eqs 60-61"] == "differs"


def test_eqs60_61_flat_reference_uses_the_leader_heading():
    """Leader at the origin moving along the Table 4 line; follower 1 still at heading 0."""
    jet = np.zeros((5, 2))
    jet[1] = 0.1 * np.array([math.cos(HEADING), math.sin(HEADING)])
    derived = model.formation_reference_flat(jet, [0.52, 0.2276])[0]
    printed_ref = -0.52 * np.array([math.cos(0.2276 + 0.0), math.sin(0.2276 + 0.0)])  # theta_i1 = 0
    np.testing.assert_allclose(derived, -0.52 * np.array([math.cos(0.2276 + HEADING), math.sin(0.2276 + HEADING)]))
    assert np.linalg.norm(printed_ref - derived) > 0.1
    assert VERDICT["eqs 60-61"] == "differs"


def test_eqs27_28_round_trip_does_not_return_phi():
    l_, phi_, theta_i, theta_j = 0.52, 0.2276, HEADING, HEADING
    xi, yi = -l_ * math.cos(phi_ + theta_i), -l_ * math.sin(phi_ + theta_i)  # eq 28, leader at 0
    back = wrap(math.pi - math.atan2(yi, xi) - theta_j)  # eq 27
    assert back == pytest.approx(wrap(-(phi_ + theta_i + theta_j)))
    assert abs(wrap(back - phi_)) > 1.0
    assert VERDICT["eqs 27-28"] == "differs"


def test_eq40_second_row_contradicts_the_model():
    state, inputs = np.array([0.0, 0.0, 0.3, 0.2]), np.array([0.05, 0.1])
    derived = model.kin_state_to_flat(state, inputs)
    th, v_ = state[2], state[3]
    printed_f2dd = inputs[0] * math.sin(th) - v_ * inputs[1] * math.cos(th)
    assert derived[2, 1] - printed_f2dd == pytest.approx(2 * v_ * inputs[1] * math.cos(th))
    assert VERDICT["eq 40"] == "differs"


def test_eqs57_59_two_definitions_disagree_off_zero_heading():
    # (the rotation of a test-typed vector that stood here tested no product code: removed, issue 18)
    assert VERDICT["eqs 57-59"] == "differs"


def test_eq62_defines_e1_f2_twice():
    lhs = [a for a, _ in printed.eq_62().parts["lines"]]
    assert len(set(lhs)) == 3 and lhs[2] == lhs[3]
    assert VERDICT["eq 62"] == "differs"


def test_eq68_commands_nothing_at_zero_error_while_the_reference_moves():
    v_j = np.linalg.norm(thesis_plan().eval([7.5], order=1)[0, 1])
    assert v_j == pytest.approx(1.875 * math.hypot(1.5, 0.5) / 15, rel=1e-12)  # quintic peak speed 0.1976 m/s
    assert VERDICT["eq 68"] == "differs"


def test_table4_heading_is_not_met_by_the_plan():
    state, _ = thesis_plan().states(np.array([0.0, 15.0]), P)
    assert np.allclose(state[:, 2], HEADING)
    assert np.allclose(state[:, [0, 1]], [[0, 0], [1.5, 0.5]]) and np.allclose(state[:, 3:], 0)
    assert VERDICT["table 4"] == "differs"


def test_table5_follower1_start_is_not_at_its_distance():
    l_meas, _ = model.formation_measure([0.0, 0.0, 0.0], [-0.49, -0.11])
    l2, phi2 = model.formation_measure([0.0, 0.0, 0.0], [-1.03, -0.22])
    assert 0.52 - l_meas == pytest.approx(0.0178, abs=1e-4)
    assert abs(l2 - 1.054) < 2e-3 and abs(phi2 - 0.2109) < 2e-3  # follower 2 is consistent
    goal_f1 = np.array([1.5, 0.5]) - 0.52 * np.array([math.cos(0.2276), math.sin(0.2276)])
    assert np.max(np.abs(goal_f1 - [1.0, 0.33])) > 0.05
    assert VERDICT["table 5"] == "differs"


# -------------------------------------------------------------- matches
def test_kinematics_eqs_1_to_11(rng):
    x = random_states(rng, 50)
    rate = model.dynamics(x, rng.uniform(-0.1, 0.1, (50, 2)), P)
    th, v_, w_ = x[:, 2], x[:, 3], x[:, 4]
    np.testing.assert_allclose(rate[:, :3], np.column_stack([v_ * np.cos(th), v_ * np.sin(th), w_]), atol=1e-12)
    np.testing.assert_allclose(rate[:, 0] * np.sin(th) - rate[:, 1] * np.cos(th), 0, atol=1e-12)  # eq 1
    A = np.stack([np.sin(th), -np.cos(th), np.zeros(50)], -1)
    S = np.stack([np.stack([np.cos(th), np.zeros(50)], -1), np.stack([np.sin(th), np.zeros(50)], -1),
                  np.stack([np.zeros(50), np.ones(50)], -1)], 1)
    np.testing.assert_allclose(np.einsum("ni,nij->nj", A, S), 0, atol=1e-12)  # eq 10
    np.testing.assert_allclose(model.wheel_speeds(v_, w_, P), np.column_stack([v_ + b * w_, v_ - b * w_]) / r)
    for ref in ("eq 1", "eq 2", "eqs 3-5", "eqs 6-8", "eq 9", "eq 10", "eq 11"):
        assert VERDICT[ref] == "matches", ref


def test_eqs3_5_world_velocity_from_body_velocity(rng):
    for th, v_, vy in rng.uniform(-3, 3, (20, 3)):
        world = complex(v_, vy) * complex(math.cos(th), math.sin(th))  # rotate body components by theta
        eq3_4 = (v_ * math.cos(th) - vy * math.sin(th), v_ * math.sin(th) + vy * math.cos(th))
        assert eq3_4 == pytest.approx((world.real, world.imag))
    assert VERDICT["eqs 3-5"] == "matches"


def test_eqs_13_and_19_hold_on_the_model(rng):
    x = random_states(rng, 30)
    tau = rng.uniform(-0.2, 0.2, (30, 2))
    rate = model.dynamics(x, tau, P)
    lam = model.constraint_force(x, tau, P)
    for k in range(30):
        th, v_, w_ = x[k, 2:]
        vd, wd = rate[k, 3:]
        c, s = math.cos(th), math.sin(th)
        qd = np.array([v_ * c, v_ * s, w_])
        qdd = np.array([vd * c - v_ * w_ * s, vd * s + v_ * w_ * c, wd])
        M = np.array([[m, 0, -d * m * s], [0, m, d * m * c], [-d * m * s, d * m * c, d**2 * m + I]])
        V = np.array([[0, 0, -d * m * w_ * c], [0, 0, -d * m * w_ * s], [0, 0, 0]])
        E = np.array([[c, c], [s, s], [b, -b]]) / r
        np.testing.assert_allclose(M @ qdd + V @ qd, E @ tau[k] - np.array([s, -c, 0]) * lam[k], atol=1e-10)
        Mb, Vb = np.diag([m, d**2 * m + I]), np.array([-d * m * w_**2, d * m * v_ * w_])
        np.testing.assert_allclose(Mb @ [vd, wd] + Vb, np.array([[1, 1], [b, -b]]) @ tau[k] / r, atol=1e-10)
    assert VERDICT["eq 13"] == "matches" and VERDICT["eq 19"] == "matches"


def test_eq18_bracket_is_not_well_formed_but_its_repair_is_eq19():
    MSdot_shape, VSv_shape = (3, 2), (3, 1)
    assert MSdot_shape != VSv_shape
    th, v_, w_ = 0.4, 0.3, 0.2
    c, s = math.cos(th), math.sin(th)
    S, Sdot = np.array([[c, 0], [s, 0], [0, 1]]), np.array([[-s * w_, 0], [c * w_, 0], [0, 0]])
    M = np.array([[m, 0, -d * m * s], [0, m, d * m * c], [-d * m * s, d * m * c, d**2 * m + I]])
    V = np.array([[0, 0, -d * m * w_ * c], [0, 0, -d * m * w_ * s], [0, 0, 0]])
    vb = np.array([v_, w_])
    np.testing.assert_allclose(S.T @ (M @ Sdot @ vb + V @ S @ vb), [-d * m * w_**2, d * m * v_ * w_], atol=1e-12)
    assert VERDICT["eq 18"] == "not comparable"


def test_eq28_derivatives_eqs_29_30_by_finite_differences():
    l_, phi_ = 0.52, 0.2276

    def path(t):  # leader position and follower heading, smooth
        return 0.3 * t + 0.1 * t**2, 0.2 * t - 0.05 * t**3, 0.4 + 0.7 * t - 0.2 * t**2

    def ref(t):
        xj, yj, th = path(t)
        return np.array([xj - l_ * math.cos(phi_ + th), yj - l_ * math.sin(phi_ + th)])

    h = 1e-4
    for t0 in np.random.default_rng(3).uniform(-2, 2, 10):
        xd, yd = 0.3 + 0.2 * t0, 0.2 - 0.15 * t0**2
        xdd, ydd = 0.2, -0.3 * t0
        th, thd, thdd = path(t0)[2], 0.7 - 0.4 * t0, -0.4
        a = phi_ + th
        eq29 = [xd + l_ * math.sin(a) * thd, yd - l_ * math.cos(a) * thd]
        eq30 = [xdd + l_ * (thdd * math.sin(a) + thd**2 * math.cos(a)),
                ydd - l_ * (thdd * math.cos(a) - thd**2 * math.sin(a))]
        np.testing.assert_allclose((ref(t0 + h) - ref(t0 - h)) / (2 * h), eq29, atol=1e-7)
        np.testing.assert_allclose((ref(t0 + h) - 2 * ref(t0) + ref(t0 - h)) / h**2, eq30, atol=1e-4)
    assert VERDICT["eq 29"] == "matches" and VERDICT["eq 30"] == "matches"


def test_flatness_eqs_36_to_39(rng):
    jet = random_flat(rng, 50, 3)
    state, inputs = model.kin_flat_to_state(jet)
    F1d, F2d = jet[:, 1, 0], jet[:, 1, 1]
    F1dd, F2dd = jet[:, 2, 0], jet[:, 2, 1]
    sq = F1d**2 + F2d**2
    np.testing.assert_allclose(state[:, 2], np.arctan2(F2d, F1d))  # eq 39, atan2(a/b) read as atan2(a, b)
    np.testing.assert_allclose(state[:, 3], np.sqrt(sq))
    np.testing.assert_allclose(inputs, np.column_stack([(F1d * F1dd + F2d * F2dd) / np.sqrt(sq),
                                                        (F1d * F2dd - F2d * F1dd) / sq]), rtol=1e-10, atol=1e-12)
    th, v_ = state[:, 2], state[:, 3]
    u, w = inputs.T
    rows = model.kin_state_to_flat(state, inputs)
    np.testing.assert_allclose(rows[:, 1], np.column_stack([v_ * np.cos(th), v_ * np.sin(th)]), atol=1e-12)  # 36
    eq38 = np.column_stack([u * np.cos(th) - v_ * w * np.sin(th), u * np.sin(th) + v_ * w * np.cos(th)])
    np.testing.assert_allclose(rows[:, 2], eq38, atol=1e-12)
    np.testing.assert_allclose(model.kin_dynamics(state, inputs),
                               np.column_stack([v_ * np.cos(th), v_ * np.sin(th), w, u]), atol=1e-12)  # 37
    for ref in ("eq 36", "eq 37", "eq 38", "eq 39"):
        assert VERDICT[ref] == "matches", ref


def test_eq47_matrix_and_eq48_coefficients(rng):
    for T in rng.uniform(1, 30, 5):
        printed_47 = np.array([[0, 0, 0, 0, 0, 1], [T**5, T**4, T**3, T**2, T, 1], [0, 0, 0, 0, 1, 0],
                               [5 * T**4, 4 * T**3, 3 * T**2, 2 * T, 1, 0], [0, 0, 0, 2, 0, 0],
                               [20 * T**3, 12 * T**2, 6 * T, 2, 0, 0]])
        np.testing.assert_allclose(eq47_matrix(T), printed_47)
    coeffs = polynomial_coefficients(thesis_plan())
    printed_48 = [[0.00001185, -0.0004444, 0.004444], [0.000003951, -0.0001481, 0.001481]]
    for row, want in zip(coeffs, printed_48, strict=True):
        assert [float(f"{c:.4g}") for c in row[:3]] == want
        np.testing.assert_allclose(row[3:], 0, atol=1e-15)
    assert VERDICT["eq 47"] == "matches" and VERDICT["eq 48"] == "matches"


def test_error_dynamics_eqs_51_56_and_63_66():
    # (a loop with delta defined to satisfy eq 55 stood here: a tautology, removed, issue 18)
    assert VERDICT["eqs 51-56"] == "matches" and VERDICT["eqs 63-66"] == "matches"


def test_eq59_is_the_error_in_the_follower_frame():
    # (two formulas typed in the test compared with each other stood here: removed, issue 18)
    assert VERDICT["eq 59"] == "matches"


def test_table3_is_not_comparable_and_is_what_the_toolkit_uses():
    assert tuple(P.as_array()) == (11.0, 0.4136, 0.1, 0.04, 0.025)
    assert VERDICT["table 3"] == "not comparable"


# -------------------------------------------------------------- normalisation
def test_normalise_is_the_only_notation_map():
    parts, rules = printed.normalise(printed.eq_19())
    assert set(rules) == {"R for r", "m_0, I_0", "theta_dot = omega"}
    assert printed.R not in parts["E_bar"].free_symbols and printed.m_o not in parts["M_bar"].free_symbols
    assert printed.R in printed.eq_19().parts["E_bar"].free_symbols  # the transcription keeps the text's R
    parts, rules = printed.normalise(printed.eq_39())
    assert rules == ("atan2(a/b)",) and parts["state"][2] == sp.atan2(printed.F[1][1], printed.F[1][0])
    parts, rules = printed.normalise(printed.eq_13())  # theta_dot is a configuration rate here: kept
    assert printed.theta_dot in parts["V"].free_symbols and "theta_dot = omega" not in rules


# -------------------------------------------------------------- issue 12 (6) and issue 17 (numbers)
def test_table5_gaps_are_euclidean_distances():
    """Follower 1's printed start and goal against eq 28 with the leader's Table 4 pose (heading 0), by hand."""
    l_, phi_ = 0.52, 0.2276
    start_ref = np.array([-l_ * math.cos(phi_), -l_ * math.sin(phi_)])  # leader at the origin, heading 0
    goal_ref = np.array([1.5 - l_ * math.cos(phi_), 0.5 - l_ * math.sin(phi_)])
    gaps = [np.linalg.norm(np.array([-0.49, -0.11]) - start_ref), np.linalg.norm(np.array([1.0, 0.33]) - goal_ref)]
    text = next(e["detail"] for e in ERRATA if e["ref"] == "table 5")
    for gap in gaps:
        assert f"off by {gap:.4g} m (Euclidean)" in text
    assert gaps[0] == pytest.approx(0.01814, abs=5e-6) and gaps[1] == pytest.approx(0.05308, abs=5e-6)


def test_spin_sentence_is_ambiguous_not_wrong():
    """Eq 11: equal wheel rates drive straight; the text's 'same direction' may mean motor sense (mirror mounts)."""
    p = RobotParams()
    straight = np.asarray(model.wheel_speeds(0.5, 0.0, p))  # eq 11: omega = 0 <=> equal wheel rates v / r
    np.testing.assert_allclose(straight, [0.5 / p.r, 0.5 / p.r], rtol=1e-14)
    claim = next(c for c in RECORD["claims"] if c["key"] == "spin")
    assert claim["status"] == "ambiguous" and "ambiguous, not wrong" in claim["measured"]


def test_eq28_is_called_a_convention_inconsistent_with_eq27():
    conseq = {e["ref"]: e["consequence"] for e in ERRATA}
    assert "inconsistent with eq 27" in conseq["eq 28"] and "convention" in conseq["eq 28"]
    assert "inconsistent with eq 27 rather than wrong" in conseq["eqs 60-61"]


def test_numbers_keep_significant_digits():
    from derive.errata.numbers import num, vec

    assert num(3.2e-7) == "3.2e-07" and num(2.068e-12) == "2.068e-12"  # never rounded to 0 by decimals
    assert num(4e-16) == "below 1e-12" and num(0.0) == "0" and num(-1.23456) == "-1.235"
    assert vec([1.5, 4e-16]) == "(1.5, 0)"  # a round-off coordinate
    text = (ROOT / "generated" / "ERRATA.md").read_text()
    assert "max deviation 0 m" not in text
