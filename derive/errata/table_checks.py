"""Checks of the printed tables 3-6.

Table 6 holds simulated results: no derivation produces them, so here it is ``not
comparable`` and marked for the review stage, which runs the thesis scenario and decides
(its printed numbers are read there from :mod:`flatsim.thesis`).
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from derive import printed as pr
from derive.errata.formation_checks import THETA_PLAN, derived_reference_fn, measure_fn
from derive.errata.latex import plain
from derive.errata.numbers import num, tolerance, vec
from derive.errata.plans import thesis_plan
from derive.errata.record import DIFFERS, MATCHES, NOT_COMPARABLE, Verdict


def check_table_3() -> Verdict:
    """Table 3: physical data; nothing derives it. Reports the quantities the model uses."""
    item = pr.table_3()
    vals = {k: float(v_) for k, v_ in item.data.items()}
    inertia_axle = vals["I"] + vals["d"] ** 2 * vals["m"]
    detail = (f"Physical data: no derivation produces these numbers, so there is nothing to compare; the derivation "
              f"uses them as given (m = m_o, I = I_o). The yaw inertia about the axle midpoint is d^2 m + I = "
              f"{num(inertia_axle)} kg m^2 (eq 19); the radius of gyration sqrt(I/m) = "
              f"{num(math.sqrt(vals['I'] / vals['m']))}"
              f" m against a half axle b = {num(vals['b'])} m. Table 3 calls I_o the 'total equivalent' inertia while "
              f"eq 13 calls it the inertia about the CM; if it were about the axle midpoint, the inertia about the CM "
              f"would be I - d^2 m = {num(vals['I'] - vals['d'] ** 2 * vals['m'])} kg m^2.")
    printed = ", ".join(f"{k} = {v_}" for k, v_ in item.data.items())
    return Verdict("table 3", NOT_COMPARABLE, item.quote, item.line, printed, "(data: not derived)", detail)


def _leading_direction(F1, F2, t0, side: int) -> tuple[int, sp.Expr]:
    """Order and heading of the first nonzero derivative of ``F'`` at ``t0`` (rest limit)."""
    for k in range(1, 6):
        d1, d2 = sp.diff(F1, pr.t, k).subs(pr.t, t0), sp.diff(F2, pr.t, k).subs(pr.t, t0)
        if d1 != 0 or d2 != 0:
            sign = side ** (k - 1)
            return k, sp.atan2(sign * d2, sign * d1)
    raise ValueError("the plan does not move")


def plan_terminal_values() -> dict[str, tuple[sp.Expr, sp.Expr]]:
    """The six Table 4 states of the derived plan at ``t = 0+`` and ``t = T-`` (eq 39 limits)."""
    F1, F2 = thesis_plan()
    T = sp.Rational(pr.table_4().data["T"])
    t_ = pr.t
    d1, d2 = sp.diff(F1, t_), sp.diff(F2, t_)
    speed = sp.sqrt(d1**2 + d2**2)
    cross = sp.simplify(d1 * sp.diff(F2, t_, 2) - d2 * sp.diff(F1, t_, 2))
    u_expr = (d1 * sp.diff(F1, t_, 2) + d2 * sp.diff(F2, t_, 2)) / speed
    out: dict[str, list] = {k: [] for k in ("x", "y", "theta", "v", "omega", "u_bar")}
    for t0, side, direction in ((0, 1, "+"), (T, -1, "-")):
        out["x"].append(F1.subs(t_, t0))
        out["y"].append(F2.subs(t_, t0))
        order, heading = _leading_direction(F1, F2, t0, side)
        out["theta"].append(heading)
        out["v"].append(speed.subs(t_, t0))
        out["omega"].append(sp.Integer(0) if cross == 0 else sp.limit(cross / speed**2, t_, t0, direction))
        if order == 1:  # moving: eq 39 directly
            out["u_bar"].append(sp.simplify(u_expr.subs(t_, t0)))
        elif order == 2:  # |F'| grows like |F''| |s|: u_bar -> side |F''|
            acc = [sp.diff(F1, t_, 2).subs(t_, t0), sp.diff(F2, t_, 2).subs(t_, t0)]
            out["u_bar"].append(side * sp.sqrt(acc[0] ** 2 + acc[1] ** 2))
        else:  # |F'| ~ |s|^(order - 1), so its rate vanishes at rest
            out["u_bar"].append(sp.Integer(0))
    return {k: (v_[0], v_[1]) for k, v_ in out.items()}


def check_table_4() -> Verdict:
    """Does the eq 47 plan meet all six Table 4 conditions at both ends (heading included)?

    The consequence (open-loop and closed-loop runs from heading 0) is the review stage's.
    """
    item = pr.table_4()
    cond = item.data["conditions"]
    values = plan_terminal_values()
    bad, lines = [], []
    for state, (p0, pT) in cond.items():
        for when, printed_v, got in (("t = 0", p0, values[state][0]), ("t = T", pT, values[state][1])):
            gap = abs(float(sp.N(got)) - float(sp.Rational(printed_v)))
            ok = gap <= tolerance([printed_v])
            if not ok:
                bad.append(f"{state}({when}): printed {printed_v}, plan {plain(got)} = {num(float(sp.N(got)))}")
        lines.append(f"{state}: {plain(values[state][0])} -> {plain(values[state][1])}")
    T = item.data["T"]
    if bad:
        detail = (f"The plan of eq 47 through the Table 4 positions in T = {T} s misses {len(bad)} of 12 conditions: "
                  + "; ".join(bad) + ". At rest the heading is the direction of the first nonzero derivative of F "
                  "(eq 39 has 0/0 there); a quintic per flat output fixes F, F', F'' at both ends, not the heading, "
                  "and "
                  "this plan is the straight line from (0, 0) to (1.5, 0.5). The other conditions hold exactly.")
        verdict = DIFFERS
    else:
        detail, verdict = "All 12 conditions hold exactly.", MATCHES
    printed = "; ".join(f"{k}: {a} -> {b_}" for k, (a, b_) in cond.items()) + f"; T = {T} s"
    return Verdict("table 4", verdict, item.quote, item.line, printed,
                   "plan (eq 47): " + "; ".join(lines), detail, measured_by_review=bool(bad))


def check_table_5() -> Verdict:
    """Table 5: are the followers' start and goal positions where ``(l, phi)`` and Table 4 put them?"""
    item = pr.table_5()
    rows = item.data["rows"]
    tol = tolerance([s_ for row in rows.values() for s_ in row[:4]])
    cond = pr.table_4().data["conditions"]
    leader = {"initial": ((float(cond["x"][0]), float(cond["y"][0])), float(cond["theta"][0])),
              "final": ((float(cond["x"][1]), float(cond["y"][1])), float(cond["theta"][1]))}
    ref = derived_reference_fn()
    meas = measure_fn()
    parts, bad, derived_txt = [], 0, []
    for name, row in rows.items():
        l_, phi_ = float(row[4]), float(row[5])
        for when, printed_xy in (("initial", (row[0], row[2])), ("final", (row[1], row[3]))):
            p = np.array([float(printed_xy[0]), float(printed_xy[1])])
            (lx, ly), th = leader[when]
            dpos = np.array(ref(lx, ly, th, l_, phi_), dtype=float)
            dplan = np.array(ref(lx, ly, THETA_PLAN, l_, phi_), dtype=float)
            gap = float(np.linalg.norm(p - dpos))  # Euclidean, like every distance of the errata
            ok = gap <= tol * math.sqrt(2)  # each coordinate rounded to the printed precision
            bad += not ok
            lm, pm = meas(lx, ly, th, *p)
            beyond = "" if ok else f", beyond the printed precision {num(tol)} m per coordinate"
            parts.append(f"{name} {when}: printed {vec(p)}, derived {vec(dpos)} ({'within' if ok else 'off by'} "
                         f"{num(gap)} m (Euclidean){beyond}); the printed point "
                         f"measures l = {num(lm)}, phi = {num(pm)}; with the plan's heading {num(THETA_PLAN)} the "
                         f"reference is {vec(dplan)}")
            derived_txt.append(f"{name} {when} {vec(dpos)}")
    goal = np.array([float(cond["x"][1]), float(cond["y"][1])])
    ratios = []
    for name, row in rows.items():
        p = np.array([float(row[1]), float(row[3])])
        c_ = float(p @ goal / (goal @ goal))
        ratios.append(f"{name} final = {num(c_, 3)} x leader goal (residual {num(np.linalg.norm(p - c_ * goal))} m)")
    detail = (f"{bad} of {2 * len(rows)} positions are not where eq 28 (derived, leader heading from Table 4) puts "
              "them "
              f"(Euclidean distance, tolerance {num(tol)} m per coordinate, the printed precision). "
              + "; ".join(parts) + ". The final positions lie on the leader's line: " + "; ".join(ratios)
              + ". (Table 5 heads the distance column d^{ref}; it is "
                                                          "l^{ref}.)")
    verdict = DIFFERS if bad else MATCHES
    conseq = consequence_table_5() if bad else ""
    printed = "; ".join(f"{k}: ({r_[0]}, {r_[2]}) -> ({r_[1]}, {r_[3]}), l = {r_[4]}, phi = "
                        f"{r_[5]}" for k, r_ in rows.items())
    return Verdict("table 5", verdict, item.quote, item.line, printed, "eq 28 (derived): " + "; ".join(derived_txt),
                   detail, conseq)


def consequence_table_5() -> str:
    """Initial formation error from Table 5's starts; final conditions a tracking follower cannot meet."""
    rows = pr.table_5().data["rows"]
    meas = measure_fn()
    ref = derived_reference_fn()
    starts, ends = [], []
    for name, row in rows.items():
        l_, phi_ = float(row[4]), float(row[5])
        lm, _ = meas(0.0, 0.0, 0.0, float(row[0]), float(row[2]))
        starts.append(f"{name} {num(l_ - lm)} m")
        goal_ref = np.array(ref(1.5, 0.5, THETA_PLAN, l_, phi_), dtype=float)
        ends.append(f"{name} {num(np.linalg.norm(goal_ref - np.array([float(row[1]), float(row[3])])))} m (Euclidean)")
    return ("Started at Table 5's positions the followers begin with distance errors l_ref - l of "
            + ", ".join(starts) + " (follower 1's is the 0.018 m of Table 6's flatness row). A follower that tracks "
                                  "its "
            "eq 28 reference ends where the leader's final pose (heading as planned) puts it, "
            + ", ".join(ends) + " from Table 5's final conditions, so 'the reference final coordinates are "
                                "successfully "
            "reached' cannot hold for both.")


def check_table_6() -> Verdict:
    """Table 6 (simulated error ranges): not comparable with a derivation; the review stage decides."""
    item = pr.table_6()
    return Verdict("table 6", NOT_COMPARABLE, item.quote, item.line,
                   "(simulated error ranges, measured by the review stage)", "(data: not derived)",
                   "Simulation results: no derivation produces them, so SymPy has nothing to compare. The review "
                   "stage (`make review`) holds them against the thesis scenario simulated by flatsim.",
                   measured_by_review=True)
