"""``generated/EQUATIONS.md``: every derived equation in LaTeX, for a human reviewer.

Equations are numbered (G1), (G2), ... and each names the dissertation equation it
derives, so the document can be read side by side with the text. The identity checks of
eq 34 are evaluated here, by the derivation, and their results printed.
"""

from __future__ import annotations

import sympy as sp

from derive import flatness as fl
from derive import formation as fm
from derive import lagrangian as lg
from derive import projection as pj
from derive.catalog import Spec
from derive.symbols import latex_names, tau_l, tau_r

_NAMES = latex_names()


def tex(expr) -> str:
    """LaTeX of ``expr`` with the dissertation's symbol names."""
    return sp.latex(expr, symbol_names=_NAMES, mat_delim="", mat_str="bmatrix")


def _eq(n: int, lhs: str, rhs, ref: str) -> str:
    body = rhs if isinstance(rhs, str) else tex(rhs)
    return f"$$\n{lhs} = {body} \\qquad \\text{{(G{n})}}\n$$\n\n*{ref}*\n"


def _sections() -> list[tuple[str, str, list[tuple[str, object, str]]]]:
    """(title, introduction, [(lhs, rhs, reference)]) for each section."""
    s5, tau5 = fl.flat_to_state()
    ks, ki = fl.kinematic_flat_to_state()
    residuals = fl.identity_residuals()
    identity_lines = "\n".join(
        f"- {name}: residual {'is identically zero' if all(e == 0 for e in res) else 'NONZERO: ' + str(res)}"
        for name, res in residuals.items()
    )
    return [
        (
            "Euler-Lagrange model (dissertation eqs 1-13)",
            "Configuration $q = [x, y, \\theta]^T$ of the axle midpoint; centre of mass a "
            "distance $d$ ahead on the heading; wheel tractions $\\tau_w / r$ at the "
            "contact points $b$ to either side.",
            [
                ("T", lg.kinetic_energy(), "kinetic energy: starting point of eq 12"),
                ("M(q)", lg.mass_matrix(), "inertia matrix, eq 13 (Hessian of T)"),
                ("V(q, \\dot{q})", lg.coriolis_matrix(), "centripetal/Coriolis matrix, eq 13"),
                ("E(q)", lg.input_matrix(), "actuation matrix, eq 13 (virtual work)"),
                ("A(q)", lg.constraint_matrix(), "no-side-slip constraint, eqs 1-2"),
                ("\\lambda", pj.constraint_multiplier(), "constraint force of eq 12 on the admissible motion"),
            ],
        ),
        (
            "Null-space projection and reduced model (eqs 9-11, 14-24)",
            "Admissible velocities $\\dot q = S(q) \\bar v$ with $\\bar v = [v, \\omega]^T$.",
            [
                ("S(q)", pj.null_space(), "eq 9"),
                ("A(q) S(q)", pj.constraint_check(), "eq 10: vanishes identically"),
                ("\\bar{M}", pj.reduced_mass_matrix(), "eqs 14-15, 19"),
                ("\\bar{V}", pj.reduced_velocity_terms(), "eqs 18-19"),
                ("\\bar{E}", pj.reduced_input_matrix(), "eqs 14-15, 19"),
                ("\\frac{d}{dt}[x, y, \\theta, v, \\omega]^T", pj.reduced_dynamics(), "eqs 20-24 (compare eq 23)"),
                ("[\\tau_r, \\tau_l]^T", pj.torque_from_rates(), "eq 19 solved for the torques"),
                ("[\\dot\\theta_r, \\dot\\theta_l]^T", pj.wheel_speeds(), "eq 11"),
            ],
        ),
        (
            "Flatness of the extended kinematic model (eqs 35-40)",
            "Flat outputs $F = (x, y)$ (eq 35); $v$ extended as a state (eq 37). "
            "Forward branch $v = |\\dot F| > 0$.",
            [
                ("\\frac{d}{dt}[x, y, \\theta, v]^T", fl.kinematic_dynamics(), "eq 37"),
                ("J", fl.decoupling_matrix(), "eq 38: $\\ddot F = J [\\bar u, \\omega]^T$, $\\det J = v$"),
                ("[x, y, \\theta, v]^T", ks, "eq 39 (state)"),
                ("[\\bar u, \\omega]^T", ki, "eq 39 (inputs)"),
                ("[F, \\dot F, \\ddot F]", fl.kinematic_state_to_flat(), "eq 40 (derived)"),
                ("[\\bar u, \\omega]^T_{\\epsilon}", fl.decouple_inverse(), "eq 38 inverted, $1/v$ regularised"),
            ],
        ),
        (
            "Flatness of the torque model (extension of eqs 39-40)",
            "The torques need $\\dddot F$: $\\dot\\omega$ is the time derivative of "
            "$\\omega(\\dot F, \\ddot F)$ and the torques follow from eq 19.",
            [
                ("[x, y, \\theta, v, \\omega]^T", s5, "eq 39 extended"),
                ("[\\tau_r, \\tau_l]^T", tau5, "eq 19 with the flat rates"),
                ("[F, \\dot F, \\ddot F]", fl.state_to_flat(), "eq 40 with $\\dot v$ from the reduced model"),
            ],
        ),
        (
            "Leader-follower reference (eqs 27-30, 60-61)",
            "Follower reference from the leader's flat jet and heading $\\theta_j$ "
            "(eq 28 prints $\\theta_i$; see ERRATA.md). The bearing is measured with the "
            "convention that inverts the reference.",
            [
                ("[F^{ref}, \\dot F^{ref}, \\ddot F^{ref}]", fm.reference_from_heading(), "eqs 28-30 with $\\theta_j$"),
                ("[l, \\phi]^T", fm.measure(), "eq 27, consistent with eq 28"),
                ("F^{ref}", fm.reference_from_flat()[0, :], "eqs 60-61 (row 0; higher rows in the code)"),
            ],
        ),
    ] + [("Identity checks (eq 34)", identity_lines, [])]


def equations_markdown(specs: list[Spec]) -> str:
    """Render ``EQUATIONS.md``."""
    out = [
        "<!-- generated by `make derive` from derive/ (derive/document.py); do not edit. -->",
        "# Derived equations",
        "",
        "Every equation below is computed by `derive/` with SymPy from the kinetic energy, the",
        "virtual work of the wheel tractions and the no-side-slip constraint. Italic lines",
        "name the dissertation equation each one derives; `ERRATA.md` compares the printed",
        "forms. Symbols: mass $m$, inertia $I$ about the CM, half axle $b$, CM offset $d$,",
        f"wheel radius $r$, torques ${tex(tau_r)}$, ${tex(tau_l)}$.",
        "",
    ]
    n = 0
    for title, intro, eqs in _sections():
        out += [f"## {title}", "", intro, ""]
        for lhs, rhs, ref in eqs:
            n += 1
            out.append(_eq(n, lhs, rhs, ref))
    out += ["## Generated functions", "", "| function | computes | dissertation |", "|---|---|---|"]
    out += [f"| `{s.name}` | {s.summary} | {s.refs} |" for s in specs]
    return "\n".join(out) + "\n"
