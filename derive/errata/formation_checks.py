"""Checks of the formation geometry: measurement and reference (eqs 27-30, 60-61).

Also the reference geometry the table checks evaluate (Table 5, the plan's heading).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import sympy as sp

from derive import formation as fm
from derive import printed as pr
from derive.errata.compare import mod_2pi, reduce_angles, wrap
from derive.errata.judge import normalised, symbolic_verdict
from derive.errata.latex import plain, tex
from derive.errata.numbers import num
from derive.errata.record import Verdict
from derive.symbols import F, d_dt, l_ref, phi_ref

lpos = sp.Symbol("l", positive=True)



def _jet_L_to_xj(expr):
    """Leader flat jet ``L`` of :mod:`derive.formation` written with eq 29-30's ``x_j`` names."""
    return expr.subs({fm.L[0][0]: pr.x_j, fm.L[0][1]: pr.y_j, fm.L[1][0]: pr.x_j_dot, fm.L[1][1]: pr.y_j_dot,
                      fm.L[2][0]: pr.x_j_ddot, fm.L[2][1]: pr.y_j_ddot})


def table5_geometry() -> dict[str, tuple[float, float]]:
    rows = pr.table_5().data["rows"]
    return {name: (float(row[4]), float(row[5])) for name, row in rows.items()}


def reference_point(leader_xy, theta_lead: float, l_: float, phi_: float, theta_in_ref: float | None = None):
    """Follower reference point; derived form (eq 28 with theta_j) unless ``theta_in_ref`` given."""
    a = (theta_lead if theta_in_ref is None else theta_in_ref) + phi_
    return np.array([leader_xy[0] - l_ * math.cos(a), leader_xy[1] - l_ * math.sin(a)])


@cache
def derived_reference_fn():
    """Lambdified derived reference point (row 0 of eqs 28-30 with theta_j)."""
    row0 = fm.reference_from_heading()[0, :]
    return sp.lambdify([fm.L[0][0], fm.L[0][1], fm.theta_j[0], l_ref, phi_ref], list(row0), "numpy")


@cache
def measure_fn():
    return sp.lambdify([fm.x_j, fm.y_j, fm.theta_j[0], fm.x_i, fm.y_i], list(fm.measure()), "numpy")


@cache
def printed27_fn():
    return sp.lambdify([pr.x_j, pr.y_j, pr.theta_j, pr.x_i, pr.y_i], list(pr.eq_27().parts["l_phi"]), "numpy")


THETA_PLAN = math.atan2(0.5, 1.5)


def consequence_eq_27() -> str:
    """Eq 27's consequence: bearing read at Table 5's starting positions."""
    rows = pr.table_5().data["rows"]
    out = []
    for name, row in rows.items():
        pos = (float(row[0]), float(row[2]))
        l_p, phi_p = printed27_fn()(0.0, 0.0, 0.0, *pos)
        _, phi_d = measure_fn()(0.0, 0.0, 0.0, *pos)
        out.append(f"{name} reads phi = {num(wrap(np.array(phi_p)))} (printed) vs {num(phi_d)} (derived) "
                   f"against Table 5's {row[5]}")
    return ("At Table 5's starting positions (leader at rest at the origin, heading 0): " + "; ".join(out)
            + ": the printed formula mirrors the bearing, an apparent error of about 2 phi.")


def check_eq_27() -> Verdict:
    """Eq 27 against the derived measurement (the inverse of the derived eq 28)."""
    item, parts, rules = normalised("eq 27")
    pp = {"l": parts["l_phi"][0], "phi": parts["l_phi"][1]}
    dd = {"l": fm.measure()[0], "phi": fm.measure()[1]}
    chosen = {pr.x_i: sp.Rational(-49, 100), pr.y_i: sp.Rational(-11, 100), pr.x_j: 0, pr.y_j: 0, pr.theta_j: 0}
    return symbolic_verdict("eq 27", dd, printed_parts=pp, chosen=chosen, angles=("phi",),
                            consequence=consequence_eq_27,
                            note="Angles are compared modulo 2 pi (derived phi wrapped to (-pi, pi]).",
                            derived_tex=tex(fm.measure()))


def consequence_eq_28() -> str:
    """Eq 28's consequence: how far the printed reference moves when the headings differ."""
    geo = table5_geometry()
    shifts = []
    for name, (l_, phi_) in geo.items():
        a = reference_point((0.0, 0.0), THETA_PLAN, l_, phi_)
        p = reference_point((0.0, 0.0), THETA_PLAN, l_, phi_, theta_in_ref=0.0)
        shifts.append(f"{name} {num(np.linalg.norm(a - p))} m")
    return ("Using theta_i or theta_j in the reference is a convention, not an error in itself; eq 28's theta_i "
            "is inconsistent with eq 27 (see eqs 27-28), and the printed reference turns with the follower's own "
            "heading. At t = 0 the followers start with heading 0 "
            f"(Table 4/5) while the planned leader heading is {num(THETA_PLAN)} rad: the printed reference point lies "
            f"{', '.join(shifts)} away from the derived one. Once a follower's heading equals the leader's (formation "
            "kept on the straight Table 4 path) the two coincide; theta_ref = theta_i also makes e_theta of eqs 57-59 "
            "identically zero.")


def check_eq_28() -> Verdict:
    """Eq 28 against the derived reference (leader heading ``theta_j``)."""
    ref0 = _jet_L_to_xj(fm.reference_from_heading()[0, :].T)
    derived = sp.Matrix([ref0[0], ref0[1], pr.theta_j])
    item, parts, rules = normalised("eq 28")
    diff_at_equal = (parts["q_ref"] - derived).subs(pr.theta_i, pr.theta_j).applyfunc(sp.simplify)
    note = ("With theta_i = theta_j the two are identical." if all(e == 0 for e in diff_at_equal)
            else "They differ even for theta_i = theta_j.")
    vj = sp.Symbol("v_j", positive=True)
    row1 = fm.reference_from_heading()[1, :].T.subs(
        {fm.theta_j[1]: 0, fm.L[1][0]: vj * sp.cos(fm.theta_j[0]), fm.L[1][1]: vj * sp.sin(fm.theta_j[0])})
    along = (row1 - vj * sp.Matrix([sp.cos(fm.theta_j[0]), sp.sin(fm.theta_j[0])])).applyfunc(sp.simplify)
    if all(e == 0 for e in along):
        note += (" The derived theta_ref = theta_j is the heading of the derived reference point's own motion "
                 "whenever the leader does not turn (its velocity is v_j [cos theta_j, sin theta_j]).")
    chosen = {pr.theta_i: 0, pr.theta_j: sp.atan(sp.Rational(1, 3)), l_ref: sp.Rational(52, 100),
              phi_ref: sp.Rational(2276, 10000), pr.x_j: 0, pr.y_j: 0}
    return symbolic_verdict("eq 28", {"q_ref": derived}, chosen=chosen, note=note, consequence=consequence_eq_28)


def consequence_eqs_27_28() -> str:
    """The round trip's consequence on the Table 4 plan with the formation kept exactly."""
    out = []
    for name, (l_, phi_) in table5_geometry().items():
        lead = (0.75, 0.25)
        pos = reference_point(lead, THETA_PLAN, l_, phi_, theta_in_ref=THETA_PLAN)
        _, phi_p = printed27_fn()(*lead, THETA_PLAN, *pos)
        out.append(f"{name} reads {num(wrap(np.array(phi_p)))} rad for phi = {num(phi_)} "
                   f"(apparent error {num(wrap(np.array(phi_ - phi_p)))} rad)")
    return ("With the formation kept exactly on the Table 4 plan (theta_i = theta_j = "
            f"{num(THETA_PLAN)} rad, t = 7.5 s): " + "; ".join(out) + ", far outside Table 6's bearing ranges.")


def check_eqs_27_28() -> Verdict:
    """Consistency: eq 27 applied to the reference of eq 28 returns the ``(l, phi)`` put in?"""
    q = pr.eq_28().parts["q_ref"]
    back = pr.eq_27().parts["l_phi"].subs({pr.x_i: q[0], pr.y_i: q[1]}, simultaneous=True).subs(l_ref, lpos)
    printed_parts = {"l": back[0], "phi": back[1]}
    derived = {"l": lpos, "phi": phi_ref}
    res = fm.measure_residual().subs(l_ref, lpos)
    derived_round_trip = [sp.simplify(res[0]), mod_2pi(sp.simplify(reduce_angles(res[1])))]
    note = ("The derived pair (eq 27 and eq 28 with theta_j, derive/formation.py) returns (l, phi) exactly: residual "
            f"({plain(derived_round_trip[0])}, {plain(derived_round_trip[1])}) modulo 2 pi.")
    chosen = {phi_ref: sp.Rational(2276, 10000), pr.theta_i: sp.atan(sp.Rational(1, 3)),
              pr.theta_j: sp.atan(sp.Rational(1, 3)), lpos: sp.Rational(52, 100), pr.x_j: 0, pr.y_j: 0}
    item = pr.by_ref("eq 27")
    v_ = symbolic_verdict("eq 27", derived, printed_parts=printed_parts, chosen=chosen, angles=("phi",), note=note,
                          consequence=consequence_eqs_27_28,
                          printed_tex=r"[l, \phi]^T_{(27)}\big(q_{ref}^{(28)}\big) = " + tex(back),
                          derived_tex=r"[l^{ref}, \phi^{ref}]^T")
    return Verdict("eqs 27-28", v_.verdict, "measuring the reference of eq 28 with eq 27 returns the (l, phi) put in",
                   item.line, v_.printed, v_.derived, v_.detail, v_.consequence, v_.rules, v_.difference)


def _dt_printed(expr, order: int):
    jets = [{pr.x_j: pr.x_j_dot, pr.y_j: pr.y_j_dot, pr.theta_i: pr.theta_i_dot},
            {pr.x_j_dot: pr.x_j_ddot, pr.y_j_dot: pr.y_j_ddot, pr.theta_i_dot: pr.theta_i_ddot}]
    out = expr
    for k in range(order):
        jet = {**jets[0], **jets[1]} if k else jets[0]
        out = d_dt(out, jet, constants=(l_ref, phi_ref))
    return out


def check_eq_29() -> Verdict:
    """Eq 29 against the time derivative of eq 28 as printed."""
    derived = _dt_printed(pr.eq_28().parts["q_ref"], 1)
    return symbolic_verdict("eq 29", {"q_ref_dot": derived},
                            note="The derivative is taken of eq 28 as printed, so eq 29 inherits its theta_i "
                                 "(see eq 28).")


def check_eq_30() -> Verdict:
    """Eq 30 against the second time derivative of eq 28 as printed."""
    derived = _dt_printed(pr.eq_28().parts["q_ref"], 2)
    return symbolic_verdict("eq 30", {"q_ref_ddot": derived},
                            note="Taken of eq 28 as printed (theta_i; see eq 28).")



def consequence_eqs_60_61() -> str:
    """As eq 28, in flat output space."""
    return ("As for eq 28 (a convention, inconsistent with eq 27 rather than wrong): "
            + consequence_eq_28().split("heading. ", 1)[1] + " In flat output space theta_i is the "
            "follower's own flat heading atan2(F2^{fs}', F1^{fs}'), so eqs 60-61 define each reference through the "
            "motion of the robot that is to track it.")


def check_eqs_60_61() -> Verdict:
    """Eqs 60-61 against the derived reference from the leader's flat outputs alone."""
    row0 = fm.reference_from_flat()[0, :].T
    sub = {fm.L[0][0]: F[0][0], fm.L[0][1]: F[0][1], fm.L[1][0]: F[1][0], fm.L[1][1]: F[1][1]}
    derived = {
        "follower 1": row0.subs({l_ref: pr.l_ref1, phi_ref: pr.phi_ref1}).subs(sub),
        "follower 2": row0.subs({l_ref: pr.l_ref2, phi_ref: pr.phi_ref2}).subs(sub),
    }
    geo = table5_geometry()
    chosen = {F[0][0]: 0, F[0][1]: 0, F[1][0]: sp.Rational(3, 20), F[1][1]: sp.Rational(1, 20),
              pr.theta_i1: 0, pr.theta_i2: 0,
              pr.l_ref1: sp.Rational(str(geo["follower 1"][0])), pr.phi_ref1: sp.Rational(str(geo["follower 1"][1])),
              pr.l_ref2: sp.Rational(str(geo["follower 2"][0])), pr.phi_ref2: sp.Rational(str(geo["follower 2"][1]))}
    return symbolic_verdict("eqs 60-61", derived, chosen=chosen, consequence=consequence_eqs_60_61,
                            note="The derived reference uses the leader's heading atan2(F2', F1') (eq 39 on the "
                                 "leader).")
