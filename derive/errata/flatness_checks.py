"""Checks of the flatness chapter: flat outputs, planning and tracking laws (eqs 36-40, 47-48, 51-56, 63-66)."""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy as sp

from derive import flatness as fl
from derive import printed as pr
from derive.errata.judge import normalised, symbolic_verdict
from derive.errata.latex import LABELS, plain, tex, tex_parts
from derive.errata.numbers import decimals, num
from derive.errata.plans import derived_eq47, plan_states, thesis_plan
from derive.errata.record import DIFFERS, MATCHES, Verdict
from derive.symbols import F, omega, theta, u_bar, v


def check_eq_36() -> Verdict:
    """Eq 36 against the derived ``F' = d/dt (x, y)`` on eq 37."""
    return symbolic_verdict("eq 36", {"F_dot": fl.flat_velocity()})


def check_eq_37() -> Verdict:
    """Eq 37 (printed order x, y, v, theta) against the derived extended kinematic model."""
    k = fl.kinematic_dynamics()
    return symbolic_verdict("eq 37", {"rates": sp.Matrix([k[0], k[1], k[3], k[2]])})


def check_eq_38() -> Verdict:
    """Eq 38 against ``F'' = J [u_bar, omega]`` derived by differentiating eq 36."""
    return symbolic_verdict("eq 38", {"F_ddot": fl.decoupling_matrix() * fl.kin_input},
                            note=f"det J = {plain(sp.simplify(fl.decoupling_matrix().det()))}.")


def check_eq_39() -> Verdict:
    """Eq 39 against the derived flat-to-state map (forward branch ``v > 0``)."""
    ks, ki = fl.kinematic_flat_to_state()
    F1d, F2d = F[1]
    pt = {F1d: sp.Rational(-1, 10), F2d: sp.Rational(1, 20)}
    one_arg = float(sp.atan(F2d / F1d).subs(pt))
    two_arg = float(sp.atan2(F2d, F1d).subs(pt))
    note = (f"Read literally, a one-argument atan of F2'/F1' loses the quadrant: at F1' = -0.1, F2' = 0.05 it gives "
            f"{num(one_arg)} rad where the heading is {num(two_arg)} rad (differs by pi).")
    return symbolic_verdict("eq 39", {"state": ks, "inputs": ki}, note=note)


def consequence_eq_40() -> str:
    """Eq 40's consequence: size of the wrong term ``2 v omega cos(theta)`` along the plans."""
    out = []
    for name in ("thesis", "turning"):
        st = plan_states(name)
        out.append(float(np.max(np.abs(2 * st[:, 3] * st[:, 4] * np.cos(st[:, 2])))))
    return (f"The printed F2'' is off by 2 v omega cos(theta): at most {num(out[0])} m/s^2 on the Table 4 plan "
            f"(omega = 0 on its straight line, so no plotted result changes) and up to {num(out[1])} m/s^2 on the "
            "90 degree turn, where a reconstruction of F'' with it has the wrong curvature sign in y.")


def check_eq_40() -> Verdict:
    """Eq 40 against the derived state-to-flat map; also against printed eq 38."""
    item, parts, rules = normalised("eq 40")
    eq38 = pr.eq_38().parts["F_ddot"]
    vs38 = (parts["rows"][2, :].T - eq38).applyfunc(sp.simplify)
    note = ("Its F'' row also contradicts eq 38 as printed (difference " + plain(vs38.T) + ")."
            if any(e != 0 for e in vs38) else "Its F'' row agrees with eq 38.")
    chosen = {theta: sp.atan(sp.Rational(1, 3)), v: sp.Rational(1, 5), omega: sp.Rational(1, 10),
              u_bar: sp.Rational(1, 20)}
    return symbolic_verdict("eq 40", {"rows": fl.kinematic_state_to_flat()}, chosen=chosen, note=note,
                            consequence=consequence_eq_40)


def check_eq_47() -> Verdict:
    """Eq 47 against the boundary rows of the quintic of eq 43 (eqs 44-46)."""
    return symbolic_verdict("eq 47", {"M": derived_eq47()})


def check_eq_48() -> Verdict:
    """Eq 48 against eq 47 solved with the Table 4 conditions (exact rationals)."""
    item = pr.eq_48()
    plan = thesis_plan()
    lines, ok = [], True
    for name, poly in zip(("F1", "F2"), plan, strict=True):
        P = sp.Poly(poly, pr.t)
        exact = {5 - k: P.coeff_monomial(pr.t ** (5 - k)) for k in range(6)}
        for text, power in zip(item.data["coefficients"][name], (5, 4, 3), strict=True):
            tol = sp.Rational(1, 2) * sp.Rational(10) ** (-decimals(text))
            good = abs(sp.Rational(text) - exact[power]) <= tol
            ok &= bool(good)
            lines.append(f"{name} t^{power}: printed {text}, derived {exact[power]} = {num(float(exact[power]), 6)}"
                         f"{'' if good else ' (WRONG at the printed precision)'}")
        rest = [exact[k] for k in (2, 1, 0)]
        ok &= all(c_ == 0 for c_ in rest)
        lines.append(f"{name} t^2, t, 1: derived {', '.join(str(c_) for c_ in rest)} (not printed)")
    detail = ("Every printed digit is right: " if ok else "Not every printed digit is right: ") + "; ".join(lines) + "."
    printed_tex = r",\quad ".join(
        f"{LABELS[name]} = " + " ".join(f"{'+' if not c_.startswith('-') and k else ''}{c_}\\,t^{p_}"
                                          for k, (c_, p_) in enumerate(zip(coeffs, (5, 4, 3), strict=True)))
        for name, coeffs in item.data["coefficients"].items())
    return Verdict("eq 48", MATCHES if ok else DIFFERS, item.quote, item.line, printed_tex,
                   tex_parts({"F1": plan[0], "F2": plan[1]}), detail)


def _closed_loop_residual(parts: dict[str, Any]) -> sp.Matrix:
    """``e_ddot + rho_1 e_dot + rho_0 e`` with ``e_ddot`` from eq 53 and ``delta`` from eq 51."""
    e_ddot = parts["error acceleration"].subs({pr.delta1: parts["laws"][0], pr.delta2: parts["laws"][1]})
    return parts["error dynamics"].subs({pr.e1_ddot: e_ddot[0], pr.e2_ddot: e_ddot[1]}).applyfunc(sp.simplify)


def _decoupling_exact_note() -> str:
    J = fl.decoupling_matrix()
    realised = (J * fl.decouple_inverse().subs(fl.eps, 0)).applyfunc(sp.simplify) - fl.delta
    exact = all(sp.simplify(e) == 0 for e in realised)
    return ("F'' = delta (eqs 53-54) is what eq 38 inverted delivers, exactly for v != 0." if exact
            else "F'' = delta is NOT delivered by eq 38 inverted.")


def check_eqs_51_56() -> Verdict:
    """Eqs 51-56: with ``F'' = delta``, the laws 51-52 give the error dynamics 55-56?"""
    item, parts, rules = normalised("eqs 51-56")
    residual = _closed_loop_residual(parts)
    return symbolic_verdict("eqs 51-56", {"closed loop": residual}, printed_parts={"closed loop": sp.zeros(2, 1)},
                            note=_decoupling_exact_note(), printed_tex=tex_parts(item.parts),
                            derived_tex=r"\ddot e + \rho_1 \dot e + \rho_0 e \,\big|_{(51),(53)} = " + tex(residual))


def check_eqs_63_66() -> Verdict:
    """Eqs 63-66: the followers' laws give their error dynamics (as eqs 51-56)."""
    item, parts, rules = normalised("eqs 63-66")
    residual = _closed_loop_residual(parts)
    return symbolic_verdict("eqs 63-66", {"closed loop": residual}, printed_parts={"closed loop": sp.zeros(2, 1)},
                            note="Eq 65 writes F_1'' for the follower's F_1^{fs}''. " + _decoupling_exact_note(),
                            printed_tex=tex_parts(item.parts),
                            derived_tex=r"\ddot e + \rho_1 \dot e + \rho_0 e \,\big|_{(63),(65)} = " + tex(residual))
