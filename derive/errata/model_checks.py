"""Checks of the model chapter: constraint, kinematics, Lagrangian and reduced model (eqs 1-24).

The consequences of eqs 23-24 (open-loop runs of the printed and derived models) need an
integration and are measured by the review stage.
"""

from __future__ import annotations

import sympy as sp

from derive import lagrangian as lg
from derive import printed as pr
from derive import projection as pj
from derive.errata.judge import normalised, symbolic_verdict
from derive.errata.latex import plain, tex
from derive.errata.record import DIFFERS, MATCHES, NOT_COMPARABLE, Verdict
from derive.symbols import I, d, d_dt, m, omega, tau_l, tau_r, theta, theta_dot, v, x_dot, y_dot


def check_eq_1() -> Verdict:
    """Eq 1 against the derived constraint ``A(q) q_dot`` (minus the lateral velocity)."""
    derived = (lg.constraint_matrix() * lg.q_dot)[0]
    is_minus_vy = sp.simplify(derived + lg.lateral_velocity()) == 0
    note = "The derived constraint is minus the lateral velocity of the axle midpoint." if is_minus_vy else ""
    return symbolic_verdict("eq 1", {"lhs": derived}, note=note)


def check_eq_2() -> Verdict:
    """Eq 2 against the derived constraint matrix."""
    return symbolic_verdict("eq 2", {"A": lg.constraint_matrix()})


def check_eqs_3_5() -> Verdict:
    """Eqs 3-5: world velocity from forward speed ``v`` and lateral speed ``v_y``."""
    p_dot = sp.Matrix([x_dot, y_dot])
    sol = sp.solve([(lg.heading.T * p_dot)[0] - v, (lg.normal.T * p_dot)[0] - pr.v_y], [x_dot, y_dot], dict=True)[0]
    derived = sp.Matrix([sp.simplify(sol[x_dot]), sp.simplify(sol[y_dot]), omega])
    return symbolic_verdict("eqs 3-5", {"q_dot": derived})


def check_eqs_6_8() -> Verdict:
    """Eqs 6-8 against ``S(q) v_bar`` of the derivation."""
    return symbolic_verdict("eqs 6-8", {"q_dot": pj.null_space() * pj.v_bar})


def check_eq_9() -> Verdict:
    """Eq 9 against the derived null space ``S(q)``."""
    return symbolic_verdict("eq 9", {"S": pj.null_space()})


def check_eq_10() -> Verdict:
    """Eq 10: the printed ``A`` (eq 2) times the printed ``S`` (eq 9) must vanish."""
    item, parts, rules = normalised("eq 10")
    product = parts["A"] * parts["S"]
    derived_zero = all(e == 0 for e in pj.constraint_check())
    note = "The derived A S vanishes identically too." if derived_zero else "The derived A S does NOT vanish."
    return symbolic_verdict("eq 10", {"A S": sp.zeros(1, 2)}, printed_parts={"A S": product}, note=note,
                            printed_tex=tex(parts["A"]) + tex(parts["S"]) + " = " + tex(product),
                            derived_tex=r"A S = " + tex(pj.constraint_check()))


def check_eq_11() -> Verdict:
    """Eq 11 against the derived wheel spin rates (rolling without slip)."""
    return symbolic_verdict("eq 11", {"wheel_rates": pj.wheel_speeds()})


def check_eq_13() -> Verdict:
    """Eq 13: ``M``, ``V``, ``E`` and the constraint term against the Lagrangian derivation."""
    item = pr.eq_13()
    as_printed = item.parts["A^T"].doit().shape
    e_tau = (item.parts["E"] * sp.Matrix([tau_r, tau_l])).shape
    note = (f"As printed the constraint term is a {as_printed[0]}x{as_printed[1]} row, which cannot be subtracted "
            f"from the {e_tau[0]}x{e_tau[1]} E tau; read as A^T (eq 12) it is the derived constraint direction.")
    derived = {"M": lg.mass_matrix(), "V": lg.coriolis_matrix(), "E": lg.input_matrix(),
               "A^T": lg.constraint_matrix().T}
    return symbolic_verdict("eq 13", derived, note=note)


def check_eq_18() -> Verdict:
    """Eq 18's bracket ``S^T (M S_dot + V S v_bar)``: are its two terms addable?"""
    item = pr.eq_18()
    terms = item.parts["bracket terms"]
    shapes = [tm.shape for tm in terms]
    S = pj.null_space()
    S_dot = pj.on_manifold(d_dt(S, {theta: theta_dot}))
    M, V = lg.mass_matrix(), pj.on_manifold(lg.coriolis_matrix())
    repaired = (S.T * (M * S_dot * pj.v_bar + V * S * pj.v_bar)).applyfunc(sp.simplify)
    same = all(e == 0 for e in (repaired - pj.reduced_velocity_terms()).applyfunc(sp.simplify))
    if len(set(shapes)) > 1:
        verdict = NOT_COMPARABLE
        detail = (f"Not well formed: the bracket adds M S_dot ({shapes[0][0]}x{shapes[0][1]}) to V S v_bar "
                  f"({shapes[1][0]}x{shapes[1][1]}). With v_bar applied to both terms, S^T (M S_dot v_bar + V S v_bar) "
                  "as in the line before eq 18, it "
                  + ("equals the derived V_bar." if same else "does NOT equal the derived V_bar."))
    else:
        verdict = MATCHES if same else DIFFERS
        detail = "The bracket is well formed."
    return Verdict("eq 18", verdict, item.quote, item.line,
                   r"S^T M S \dot{\bar v} + S^T (M \dot S + V S \bar v) = S^T E \tau",
                   r"\bar V = S^T (M \dot S + V S)\,\bar v = " + tex(pj.reduced_velocity_terms()), detail)


def check_eq_19() -> Verdict:
    """Eq 19 against the projected model ``M_bar, V_bar, E_bar``."""
    derived = {"M_bar": pj.reduced_mass_matrix(), "V_bar": pj.reduced_velocity_terms(),
               "E_bar": pj.reduced_input_matrix()}
    return symbolic_verdict("eq 19", derived)



def check_eq_23() -> Verdict:
    """Eq 23 (both printed forms) against the derived reduced dynamics (eqs 20-24)."""
    item, parts, rules = normalised("eq 23")
    internal = all(e == 0 for e in (parts["theta form"] - parts["state form"]).applyfunc(sp.simplify))
    note = ("Its two printed forms (theta_dot and x_k) agree with each other." if internal
            else "Its two printed forms (theta_dot and x_k) do NOT agree with each other.")
    p19, _ = pr.normalise(pr.eq_19())
    from_19 = (p19["M_bar"].inv() * (p19["E_bar"] * pj.torque - p19["V_bar"])).applyfunc(sp.simplify)
    vs19 = (parts["state form"][3:, 0] - from_19).applyfunc(sp.simplify)
    if any(e != 0 for e in vs19):
        note += (" Eq 19 as printed, solved for [v_dot, omega_dot], gives " + plain(from_19.T)
                 + ": eq 23 does not follow from the printed eq 19 either (the error is in that step).")
    chosen = {v: sp.Rational(1, 5), omega: sp.Rational(1, 10), theta: sp.atan(sp.Rational(1, 3)),
              tau_r: sp.Rational(1, 50), tau_l: sp.Rational(1, 100)}
    return symbolic_verdict("eq 23", {"state form": pj.reduced_dynamics()},
                            printed_parts={"state form": parts["state form"]}, chosen=chosen, note=note,
                            measured=True,
                            derived_tex=r"\dot{[x, y, \theta, v, \omega]}^T = " + tex(pj.reduced_dynamics()))



def check_eq_24() -> Verdict:
    """Eq 24: drift ``A(x) x`` and input matrix against the derived reduced dynamics."""
    item, parts, rules = normalised("eq 24")
    f = pj.reduced_dynamics()
    drift = f.subs({tau_r: 0, tau_l: 0})
    B = f.jacobian(pj.torque).applyfunc(sp.simplify)
    printed_parts = {"A(x) x": parts["A(x)"] * parts["x"], "input matrix": parts["input matrix"]}
    chosen = {v: sp.Rational(1, 5), omega: sp.Rational(1, 10), theta: sp.atan(sp.Rational(1, 3))}
    p23, _ = pr.normalise(pr.eq_23())
    B23 = p23["state form"].jacobian(pj.torque).applyfunc(sp.simplify)
    vs23 = (printed_parts["input matrix"] - B23).applyfunc(sp.simplify)
    dropped = all(sp.simplify(e) == 0 for e in (printed_parts["input matrix"][4, :] / (d**2 * m + I) - B23[4, :]))
    note = ("Its input matrix also disagrees with eq 23 as printed: difference " + plain(vs23)
            + (" (its omega row is eq 23's times d^2 m_0 + I_0: the factor 1/(d^2 m_0 + I_0) is dropped)."
               if dropped else ".") if any(e != 0 for e in vs23)
            else "Its input matrix agrees with eq 23 as printed.")
    v_ = symbolic_verdict("eq 24", {"A(x) x": drift, "input matrix": B}, printed_parts=printed_parts,
                          chosen=chosen, measured=True, note=note,
                          derived_tex=r"A(x)\,x = " + tex(drift) + r",\quad B = " + tex(B))
    return v_
