"""Checks of the formation errors and laws (eqs 57-59, 59, 62, 68).

The consequence of eq 68 (printed PID against PID with feedforward in the thesis scenario)
needs a simulation and is measured by the review stage.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from derive import lagrangian as lg
from derive import printed as pr
from derive.errata.formation_checks import THETA_PLAN
from derive.errata.judge import normalised, symbolic_verdict
from derive.errata.latex import plain, tex
from derive.errata.numbers import num, vec
from derive.errata.plans import plan_states
from derive.errata.record import DIFFERS, MATCHES, Verdict
from derive.symbols import theta


def consequence_eqs_57_59() -> str:
    """The two error frames on the plan's heading."""
    c_, s_ = math.cos(THETA_PLAN), math.sin(THETA_PLAN)
    lag = 0.01
    world = np.array([lag * c_, lag * s_])
    body = np.array([c_ * world[0] + s_ * world[1], -s_ * world[0] + c_ * world[1]])
    k_py = float(pr.eq_68().data["gains"]["follower1"]["kp_y"])
    return (f"On the Table 4 heading ({num(THETA_PLAN)} rad) a follower 1 cm behind its reference along the path has "
            f"world errors {vec(world)} m (eq 57) but body errors {vec(body)} m (eq 59); eq 68's omega channel "
            f"(k_py = {num(k_py)}) turns at {num(k_py * world[1])} rad/s with the first and {num(k_py * body[1])} "
            "rad/s with the second.")


def check_eqs_57_59() -> Verdict:
    """Eqs 57 and 59 define the same names; do the two definitions agree?"""
    item = pr.eqs_57_59()
    chosen = {pr.theta_i: sp.atan(sp.Rational(1, 3)), pr.x_ref: sp.Rational(1, 100), pr.x_i: 0, pr.y_ref: 0,
              pr.y_i: 0, pr.theta_ref: 0}
    v_ = symbolic_verdict("eqs 57-59", {"e": item.parts["eq 59"]}, printed_parts={"e": item.parts["eq 57"]},
                          chosen=chosen, consequence=consequence_eqs_57_59,
                          note="(Here 'printed' is eq 57 and 'derived' eq 59; the two cannot both define e_x, e_y.)",
                          derived_tex=r"e^{w} = q_{ref} - q_i\ (57),\quad e^{b} = R(\theta_i)^T e^{w} = "
                          + tex(item.parts["eq 59"]) + r"\ (59)")
    return v_


def check_eq_59() -> Verdict:
    """Eq 59 against the error projected on the follower's heading and left normal."""
    dp = sp.Matrix([pr.x_ref - pr.x_i, pr.y_ref - pr.y_i])
    h, n = lg.heading.subs(theta, pr.theta_i), lg.normal.subs(theta, pr.theta_i)
    derived = sp.Matrix([(h.T * dp)[0], (n.T * dp)[0], pr.theta_ref - pr.theta_i])
    return symbolic_verdict("eq 59", {"e": derived})


def check_eq_62() -> Verdict:
    """Eq 62: one definition for each of the errors that eqs 63-64 use?"""
    item = pr.eq_62()
    lines = item.parts["lines"]
    lhs = [a for a, _ in lines]
    needed = [pr.e1_f1, pr.e2_f1, pr.e1_f2, pr.e2_f2]
    repeated = sorted({a for a in lhs if lhs.count(a) > 1}, key=lambda s_: s_.name)
    missing = [a for a in needed if a not in lhs]
    fixed = tuple((needed[k], rhs) for k, (_, rhs) in enumerate(lines))
    if repeated or missing:
        defs = [rhs for a, rhs in lines if a == repeated[0]] if repeated else []
        pt = {pr.F1_f2_ref: sp.Rational(1, 100), pr.F1_f2: 0, pr.F2_f2_ref: sp.Rational(-2, 100), pr.F2_f2: 0}
        vals = [num(float(dfn.subs(pt))) for dfn in defs]
        detail = (f"Left sides {', '.join(a.name for a in lhs)}: {', '.join(a.name for a in repeated)} defined "
                  f"{len(defs)} times, {', '.join(a.name for a in missing)} never (eqs 63-64 need e_1^{{fs}}, "
                  f"e_2^{{fs}} for s = 1, 2). Counterexample: with F1_ref - F1 = 0.01 and F2_ref - F2 = -0.02 for "
                  f"follower 2 the printed lines give {repeated[0].name} = {' and '.join(vals)}.")
        verdict = DIFFERS
        conseq = ("None if read as intended (the toolkit uses e_2^{f2} = F_2^{f2}_ref - F_2^{f2}); as printed, "
                  "follower "
                  "2's y-channel law (eq 64, s = 2) has no error signal.")
    else:
        detail, verdict, conseq = "One definition per error.", MATCHES, ""
    return Verdict("eq 62", verdict, item.quote, item.line, tex(lines), tex(fixed), detail, conseq)


v_ref_s, omega_ref_s = sp.symbols("v_ref omega_ref", real=True)


def check_eq_68() -> Verdict:
    """Eq 68 at zero error against the feedforward that keeps a follower on a moving reference."""
    item, parts, rules = normalised("eq 68")
    zero = {pr.e_x: 0, pr.e_y: 0, pr.int_e_x: 0, pr.int_e_y: 0, pr.e_x_dot: 0, pr.e_y_dot: 0}
    at_zero = parts["commands"].subs(zero)
    required = sp.Matrix([v_ref_s, omega_ref_s])
    peak = plan_states("thesis")[:, 3].max()
    chosen = {v_ref_s: sp.Float(peak, 15), omega_ref_s: 0, pr.v_j: sp.Float(peak, 15)}
    corrected = sp.Matrix([v_ref_s + (parts["commands"][0] / pr.v_j), omega_ref_s + parts["commands"][1]])
    v_ = symbolic_verdict(
        "eq 68", {"commands at zero error": required}, printed_parts={"commands at zero error": at_zero},
        chosen=chosen, measured=True,
        note=("With every error, integral and rate zero (the follower exactly on its reference) eq 68 commands "
              f"{plain(at_zero.T)}, but eqs 6-8 keep e = 0 only with v_i = v_ref = |F_ref'|, omega_i = omega_ref "
              "(eq 39 on the reference)."
              + (" The whole x channel is multiplied by v_j: with the leader at rest (t = 0) eq 68 commands v_i = 0 "
                 "whatever the error." if parts["commands"][0].subs(pr.v_j, 0) == 0 else "")
              + " Counterexample at t = 7.5 s of the Table 4 plan."),
        derived_tex=r"[v_i, \omega_i]^T = " + tex(corrected) + r",\ v_{ref} = |\dot F_{ref}|")
    return v_

