"""The dissertation's printed equations and tables, transcribed exactly as printed.

One function per printed item (``eq_23``, ``table_5``, ...), each returning a
:class:`Printed` that holds the item as SymPy objects with the text's own signs, factors
and notation: ``R`` where the text writes ``R`` for the wheel radius, ``m_0``/``I_0`` (eq 13,
eqs 23-24) and ``m_o``/``I_o`` (eq 19, Table 3) for the mass and inertia, ``x_1 .. x_5`` and
``u_1, u_2`` in eqs 23-24, ``theta_dot`` where eqs 19 and 23 write it for ``omega``, the
one-argument ``atan2(F2'/F1')`` of eq 39, the transposed column of eq 13. Numbers of the
tables and of eq 48 are kept as the printed decimal strings (their last digit sets the
precision a comparison may ask for).

Every notation difference is mapped to the derivation's notation in exactly one place,
:func:`normalise`, driven by the table :data:`NOTATION`. Nothing here is compared or
judged: :mod:`derive.errata` does that. The claims of the text are quoted in
:mod:`derive.claims_text`. Symbols shared with the derivation are imported
from :mod:`derive.symbols` and :mod:`derive.formation`, so a transcription and a derived
expression can be subtracted directly once normalised.

Line numbers refer to the dissertation text file (``/work/shared/seed/...``); the
``quote`` of each item is a one-line quotation of what the text claims.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from typing import Any

import sympy as sp

from derive import formation as fm
from derive.claims_text import CLAIMS, Claim
from derive.symbols import (
    F,
    I,
    b,
    d,
    l_ref,
    lam,
    m,
    omega,
    omega_dot,
    phi_ref,
    r,
    tau_l,
    tau_r,
    theta,
    theta_ddot,
    theta_dot,
    u_bar,
    v,
    v_dot,
    x,
    x_ddot,
    x_dot,
    y,
    y_ddot,
    y_dot,
)
from derive.symbols import latex_names as _base_latex_names

# --------------------------------------------------------------------------- symbols
#: wheel radius as eqs 19, 23 and 24 write it (Table 3 and eqs 11, 13 write ``r``)
R = sp.Symbol("R", positive=True)
#: mass and inertia about the CM as eq 13 and eqs 23-24 write them
m_0, I_0 = sp.symbols("m_0 I_0", positive=True)
#: ... and as eq 19 and Table 3 write them
m_o, I_o = sp.symbols("m_o I_o", positive=True)
#: state and input names of eqs 22-24
x1, x2, x3, x4, x5 = sp.symbols("x_1:6", real=True)
u1, u2 = sp.symbols("u_1 u_2", real=True)
#: lateral velocity of eqs 3-4
v_y = sp.Symbol("v_y", real=True)
#: follower heading jet of eqs 28-30 (``theta_i``)
theta_i, theta_i_dot, theta_i_ddot = sp.symbols("theta_i theta_i_dot theta_i_ddot", real=True)
#: leader heading (eq 27), shared with the derivation
theta_j = fm.theta_j[0]
#: leader and follower positions (eq 27), shared with the derivation
x_i, y_i, x_j, y_j = fm.x_i, fm.y_i, fm.x_j, fm.y_j
#: leader velocity and acceleration (eqs 29-30)
x_j_dot, y_j_dot, x_j_ddot, y_j_ddot = sp.symbols("x_j_dot y_j_dot x_j_ddot y_j_ddot", real=True)
#: reference pose of eq 28 and follower pose of eqs 57-59
x_ref, y_ref, theta_ref = sp.symbols("x_ref y_ref theta_ref", real=True)
#: final time of the plan (eqs 44-47) and the time variable
T = sp.Symbol("T", positive=True)
t = sp.Symbol("t", real=True)
#: eqs 49-56: errors, their rates, desired second derivatives, new inputs, gains
e1, e2, e1_dot, e2_dot, e1_ddot, e2_ddot = sp.symbols("e_1 e_2 e_1_dot e_2_dot e_1_ddot e_2_ddot", real=True)
F1d_ddot, F2d_ddot = sp.symbols("F1d_ddot F2d_ddot", real=True)
delta1, delta2 = sp.symbols("delta_1 delta_2", real=True)
rho0, rho1, rho0t, rho1t = sp.symbols("rho_0 rho_1 rhot_0 rhot_1", real=True)
#: eqs 60-62: per-follower geometry and headings, follower flat outputs and references
l_ref1, phi_ref1, l_ref2, phi_ref2 = sp.symbols("l_ref1 phi_ref1 l_ref2 phi_ref2", real=True)
theta_i1, theta_i2 = sp.symbols("theta_i1 theta_i2", real=True)
F1_f1, F2_f1, F1_f2, F2_f2 = sp.symbols("F1_f1 F2_f1 F1_f2 F2_f2", real=True)
F1_f1_ref, F2_f1_ref, F1_f2_ref, F2_f2_ref = sp.symbols("F1_f1_ref F2_f1_ref F1_f2_ref F2_f2_ref", real=True)
e1_f1, e2_f1, e1_f2, e2_f2 = sp.symbols("e1_f1 e2_f1 e1_f2 e2_f2", real=True)
#: eq 68: leader speed, follower commands, error channels (value, integral, rate), gains
v_i, omega_i, v_j = sp.symbols("v_i omega_i v_j", real=True)
e_x, e_y, e_theta = sp.symbols("e_x e_y e_theta", real=True)
int_e_x, int_e_y, e_x_dot, e_y_dot = sp.symbols("int_e_x int_e_y e_x_dot e_y_dot", real=True)
k_px, k_ix, k_dx, k_py, k_iy, k_dy = sp.symbols("k_px k_ix k_dx k_py k_iy k_dy", real=True)


class Atan2Ratio(sp.Function):
    """``atan2(a/b)``: the one-argument atan2 of eq 39, whose argument is a ratio.

    Kept unevaluated so that the transcription shows what is printed; :func:`normalise`
    reads it as the two-argument ``atan2(a, b)`` of numerator and denominator.
    """

    nargs = 1

    def _latex(self, printer, exp=None) -> str:
        body = r"\operatorname{atan2}\left(" + printer._print(self.args[0]) + r"\right)"
        return body if exp is None else f"{body}^{{{exp}}}"


@dataclass(frozen=True)
class Printed:
    """One printed item of the dissertation.

    Parameters
    ----------
    ref : str
        ``"eq N"``, ``"eqs N-M"`` or ``"table N"``.
    quote : str
        One-line quotation of what the text claims.
    parts : dict
        Named SymPy objects exactly as printed (matrices, expressions, or tuples of
        ``(lhs, rhs)`` pairs where a left side may repeat, as in eq 62).
    line : int
        Line of the dissertation text file where the item is printed.
    reduced : bool
        Written in the reduced coordinates of eq 9, where eq 8 makes ``theta_dot``
        another name for ``omega`` (eqs 19 and 23 use both).
    data : dict
        Printed numbers as strings (tables, eq 48 coefficients, gains).
    """

    ref: str
    quote: str
    parts: dict[str, Any]
    line: int
    reduced: bool = False
    data: dict[str, Any] = field(default_factory=dict)


# ------------------------------------------------------------------ normalisation
#: Every notation difference between the text and the derivation, in one table:
#: ``name -> (what the text writes, how the derivation reads it)``. Applied by
#: :func:`normalise` and nowhere else; the errata list the rules each item needed.
NOTATION: dict[str, tuple[str, str]] = {
    "R for r": ("$R$ for the wheel radius (eqs 19, 23, 24)", "$r$ of Table 3 and eqs 11, 13"),
    "m_0, I_0": ("$m_0, I_0$ (eqs 13, 23, 24) and $m_o, I_o$ (eq 19, Table 3)", "$m$, $I$"),
    "x_1..x_5": (
        "state names $x_1..x_5$ and inputs $u_1, u_2$ of eqs 22-24",
        r"$x, y, \theta, v, \omega$ and $\tau_r, \tau_l$ (eq 22)",
    ),
    "theta_dot = omega": (
        r"$\dot\theta$ in the reduced model (eqs 19, 23)",
        r"$\omega$ (eq 8: $\dot\theta = \omega$)",
    ),
    "atan2(a/b)": (r"one-argument $\operatorname{atan2}(a/b)$ (eq 39)", r"$\operatorname{atan2}(a, b)$"),
    "[col]^T for A^T": (
        r"$[\sin\theta, -\cos\theta, 0]^T\lambda$ written as a column and transposed (eq 13), a 1x3 row",
        r"$A^T\lambda$ of eq 12, the column $A(q)^T$ with $A$ the row of eq 2",
    ),
}


def _rule_substitutions(rule: str) -> dict:
    if rule == "R for r":
        return {R: r}
    if rule == "m_0, I_0":
        return {m_0: m, m_o: m, I_0: I, I_o: I}
    if rule == "x_1..x_5":
        return {x1: x, x2: y, x3: theta, x4: v, x5: omega, u1: tau_r, u2: tau_l}
    if rule == "theta_dot = omega":
        return {theta_dot: omega}
    raise KeyError(rule)


def _apply(rule: str, obj):
    """Apply one rule of :data:`NOTATION` to a SymPy object (or a tuple of them)."""
    if isinstance(obj, tuple):
        return tuple(_apply(rule, o) for o in obj)
    if rule == "atan2(a/b)":

        def to_two_args(e):
            num, den = sp.fraction(sp.together(e.args[0]))
            return sp.atan2(num, den)

        return obj.replace(lambda e: isinstance(e, Atan2Ratio), to_two_args)
    if rule == "[col]^T for A^T":
        return obj.replace(
            lambda e: isinstance(e, sp.Transpose) and e.arg.shape[1] == 1, lambda e: sp.Matrix(e.arg)
        )
    return obj.subs(_rule_substitutions(rule))


def normalise(item: Printed) -> tuple[dict[str, Any], tuple[str, ...]]:
    """The parts of ``item`` in the derivation's notation, and the rules that changed them.

    The one place where notation is normalised (see :data:`NOTATION`): ``R -> r``,
    ``m_0, m_o -> m``, ``I_0, I_o -> I``, ``x_1..x_5, u_1, u_2 -> x, y, theta, v, omega,
    tau_r, tau_l`` (eq 22), ``atan2(a/b) -> atan2(a, b)`` (eq 39), the transposed column
    of eq 13 read as ``A^T``, and, for items written in reduced coordinates only,
    ``theta_dot -> omega`` (eq 8). Signs, factors and structure are never touched.
    """
    rules = [name for name in NOTATION if name != "theta_dot = omega" or item.reduced]
    parts = dict(item.parts)
    used: list[str] = []
    for rule in rules:
        changed = False
        for key, obj in parts.items():
            new = _apply(rule, obj)
            if new != obj:
                parts[key], changed = new, True
        if changed:
            used.append(rule)
    return parts, tuple(used)


# --------------------------------------------------------------- LaTeX names
def latex_names() -> dict[sp.Symbol, str]:
    """LaTeX names of the transcription's symbols (the text's notation)."""
    names = dict(_base_latex_names())
    names.update(
        {
            m_0: "m_0", I_0: "I_0", m_o: "m_o", I_o: "I_o", v_y: "v_y",
            theta_i: r"\theta_i", theta_i_dot: r"\dot\theta_i", theta_i_ddot: r"\ddot\theta_i",
            theta_j: r"\theta_j", x_i: "x_i", y_i: "y_i", x_j: "x_j", y_j: "y_j",
            x_j_dot: r"\dot x_j", y_j_dot: r"\dot y_j", x_j_ddot: r"\ddot x_j", y_j_ddot: r"\ddot y_j",
            x_ref: "x_{ref}", y_ref: "y_{ref}", theta_ref: r"\theta_{ref}",
            e1_dot: r"\dot e_1", e2_dot: r"\dot e_2", e1_ddot: r"\ddot e_1", e2_ddot: r"\ddot e_2",
            F1d_ddot: r"\ddot F_1^d", F2d_ddot: r"\ddot F_2^d",
            rho0: r"\rho_0", rho1: r"\rho_1", rho0t: r"\tilde\rho_0", rho1t: r"\tilde\rho_1",
            l_ref1: "l^{ref1}", phi_ref1: r"\phi^{ref1}", l_ref2: "l^{ref2}", phi_ref2: r"\phi^{ref2}",
            theta_i1: r"\theta_{i1}", theta_i2: r"\theta_{i2}",
            F1_f1: "F_1^{f1}", F2_f1: "F_2^{f1}", F1_f2: "F_1^{f2}", F2_f2: "F_2^{f2}",
            F1_f1_ref: "F_{1,ref}^{f1}", F2_f1_ref: "F_{2,ref}^{f1}",
            F1_f2_ref: "F_{1,ref}^{f2}", F2_f2_ref: "F_{2,ref}^{f2}",
            e1_f1: "e_1^{f1}", e2_f1: "e_2^{f1}", e1_f2: "e_1^{f2}", e2_f2: "e_2^{f2}",
            v_i: "v_i", omega_i: r"\omega_i", v_j: "v_j", e_x: "e_x", e_y: "e_y", e_theta: r"e_\theta",
            int_e_x: r"\int_0^t e_x", int_e_y: r"\int_0^t e_y", e_x_dot: r"\dot e_x", e_y_dot: r"\dot e_y",
            k_px: "k_{px}", k_ix: "k_{ix}", k_dx: "k_{dx}", k_py: "k_{py}", k_iy: "k_{iy}", k_dy: "k_{dy}",
        }
    )
    return names


# -------------------------------------------------------------- transcriptions
c, s = sp.cos(theta), sp.sin(theta)


def eq_1() -> Printed:
    """Eq 1: the no-side-slip constraint ``x_dot sin(theta) - y_dot cos(theta) = 0``."""
    return Printed("eq 1", "no side sliding: x_dot sin(theta) - y_dot cos(theta) = 0",
                   {"lhs": x_dot * s - y_dot * c}, 328)


def eq_2() -> Printed:
    """Eq 2: the constraint in matrix form, ``A(q) = [sin theta, -cos theta, 0]``."""
    return Printed("eq 2", "A(q) = [sin theta, -cos theta, 0]", {"A": sp.Matrix([[s, -c, 0]])}, 332)


def eqs_3_5() -> Printed:
    """Eqs 3-5: general planar motion with a lateral velocity ``v_y``."""
    return Printed("eqs 3-5", "x_dot = v cos - v_y sin, y_dot = v sin + v_y cos, theta_dot = omega",
                   {"q_dot": sp.Matrix([v * c - v_y * s, v * s + v_y * c, omega])}, 336)


def eqs_6_8() -> Printed:
    """Eqs 6-8: the kinematic model with ``v_y = 0``."""
    return Printed("eqs 6-8", "with v_y = 0: x_dot = v cos(theta), y_dot = v sin(theta), theta_dot = omega",
                   {"q_dot": sp.Matrix([v * c, v * s, omega])}, 352)


def eq_9() -> Printed:
    """Eq 9: ``q_dot = S(q) v_bar`` with ``S = [[cos, 0], [sin, 0], [0, 1]]``."""
    return Printed("eq 9", "q_dot = S(q) v_bar, S = [[cos theta, 0], [sin theta, 0], [0, 1]]",
                   {"S": sp.Matrix([[c, 0], [s, 0], [0, 1]])}, 360)


def eq_10() -> Printed:
    """Eq 10: ``A(q) S(q) = 0`` with ``A`` of eq 2 and ``S`` of eq 9."""
    return Printed("eq 10", "S(q) is the null space of A(q): A(q) S(q) = 0",
                   {"A": eq_2().parts["A"], "S": eq_9().parts["S"]}, 368)


def eq_11() -> Printed:
    """Eq 11: wheel rates ``[theta_r_dot, theta_l_dot] = (1/r) [[1, b], [1, -b]] [v, omega]``."""
    return Printed("eq 11", "[theta_r_dot, theta_l_dot] = (1/r) [[1, b], [1, -b]] [v, omega]",
                   {"wheel_rates": (1 / r) * sp.Matrix([[1, b], [1, -b]]) * sp.Matrix([v, omega])}, 372)


def eq_13() -> Printed:
    """Eq 13: ``M q_ddot + V q_dot = (1/r) E' tau - [sin, -cos, 0]^T lambda`` as printed."""
    M = sp.Matrix([[m_0, 0, -d * m_0 * s], [0, m_0, d * m_0 * c], [-d * m_0 * s, d * m_0 * c, d**2 * m_0 + I_0]])
    V = sp.Matrix([[0, 0, -d * m_0 * theta_dot * c], [0, 0, -d * m_0 * theta_dot * s], [0, 0, 0]])
    E = (1 / r) * sp.Matrix([[c, c], [s, s], [b, -b]])
    AT = sp.Transpose(sp.ImmutableMatrix([s, -c, 0]))
    return Printed("eq 13", "the Euler-Lagrange model M(q) q_ddot + V q_dot = E tau - A^T lambda with these M, V, E",
                   {"M": M, "V": V, "E": E, "A^T": AT}, 388)


def eq_18() -> Printed:
    """Eq 18: ``S^T M S v_bar_dot + S^T (M S_dot + V S v_bar) = S^T E tau``.

    Kept as the printed factors: ``S^T`` and the two terms the bracket adds, with the
    dimensions of eqs 9 and 13 (``S`` 3x2, ``M``, ``V`` 3x3, ``v_bar`` 2x1).
    """
    S, S_dot = sp.MatrixSymbol("S", 3, 2), sp.MatrixSymbol("S_dot", 3, 2)
    M, V = sp.MatrixSymbol("M", 3, 3), sp.MatrixSymbol("V", 3, 3)
    vb = sp.MatrixSymbol("v_bar", 2, 1)
    return Printed("eq 18", "S^T M S v_bar_dot + S^T (M S_dot + V S v_bar) = S^T E tau, i.e. V_bar = S^T(M S_dot + "
                            "V S v_bar)",
                   {"outer": S.T, "bracket terms": (M * S_dot, V * S * vb)}, 408)


def eq_19() -> Printed:
    """Eq 19: the reduced model ``M_bar v_bar_dot + V_bar = E_bar tau`` as printed."""
    Mb = sp.Matrix([[m_o, 0], [0, d**2 * m_o + I_o]])
    Vb = sp.Matrix([-d * m_o * theta_dot**2, d * m_o * v * theta_dot])
    Eb = (1 / R) * sp.Matrix([[1, 1], [b, -b]])
    return Printed("eq 19", "M_bar = diag(m_o, d^2 m_o + I_o), V_bar = [-d m_o theta_dot^2, d m_o v theta_dot], "
                            "E_bar = (1/R)[[1, 1], [b, -b]]",
                   {"M_bar": Mb, "V_bar": Vb, "E_bar": Eb}, 414, reduced=True)


def eq_23() -> Printed:
    """Eq 23: the state equations, in both printed forms (``theta_dot`` and ``x_k``)."""
    k = 1 / (d**2 * m_0 + I_0)
    theta_form = sp.Matrix([
        v * c, v * s, omega,
        d * theta_dot**2 - (tau_r + tau_l) / (R * m_0),
        k * (-d * m_0 * v * theta_dot - (b / R) * (tau_r - tau_l)),
    ])
    state_form = sp.Matrix([
        x4 * sp.cos(x3), x4 * sp.sin(x3), x5,
        d * x5**2 - (u1 + u2) / (R * m_0),
        k * (-d * m_0 * x4 * x5 - (b / R) * (u1 - u2)),
    ])
    return Printed("eq 23", "v_dot = d theta_dot^2 - (tau_r + tau_l)/(R m_0), omega_dot = [-d m_0 v theta_dot - "
                            "(b/R)(tau_r - tau_l)]/(d^2 m_0 + I_0)",
                   {"theta form": theta_form, "state form": state_form}, 436, reduced=True)


def eq_24() -> Printed:
    """Eq 24: ``x_dot = A(x) x + (1/R) B u`` as printed."""
    A = sp.zeros(5, 5)
    A[0, 3], A[1, 3], A[2, 4] = sp.cos(x3), sp.sin(x3), 1
    A[3, 4] = d * x5
    A[4, 3] = -d * m_0 * x5 / (d**2 * m_0 + I_0)
    B = sp.Matrix([[0, 0], [0, 0], [0, 0], [-1 / m_0, -1 / m_0], [-b, b]])
    return Printed("eq 24", "x_dot = A(x) x + (1/R) [[0,0],[0,0],[0,0],[-1/m_0,-1/m_0],[-b,b]] u",
                   {"A(x)": A, "input matrix": (1 / R) * B, "x": sp.Matrix([x1, x2, x3, x4, x5]),
                    "u": sp.Matrix([u1, u2])}, 442)


def eq_27() -> Printed:
    """Eq 27: separation ``l`` and bearing ``phi = pi - atan2(y_i - y_j, x_i - x_j) - theta_j``."""
    return Printed("eq 27", "l = sqrt((x_j - x_i)^2 + (y_j - y_i)^2), phi = pi - arctan2(y_i - y_j, x_i - x_j) - "
                            "theta_j",
                   {"l_phi": sp.Matrix([sp.sqrt((x_j - x_i) ** 2 + (y_j - y_i) ** 2),
                                        sp.pi - sp.atan2(y_i - y_j, x_i - x_j) - theta_j])}, 461)


def eq_28() -> Printed:
    """Eq 28: reference ``[x_j - l cos(phi + theta_i), y_j - l sin(phi + theta_i), theta_i]``."""
    a = phi_ref + theta_i
    return Printed("eq 28", "q_ref = [x_j - l cos(phi + theta_i), y_j - l sin(phi + theta_i), theta_i]",
                   {"q_ref": sp.Matrix([x_j - l_ref * sp.cos(a), y_j - l_ref * sp.sin(a), theta_i])}, 467)


def eq_29() -> Printed:
    """Eq 29: the reference velocity, "calculated by differentiating equation 28"."""
    a = phi_ref + theta_i
    return Printed("eq 29", "q_ref_dot = [x_j_dot + l sin(phi + theta_i) theta_i_dot, y_j_dot - l cos(phi + "
                            "theta_i) theta_i_dot, theta_i_dot]",
                   {"q_ref_dot": sp.Matrix([x_j_dot + l_ref * sp.sin(a) * theta_i_dot,
                                            y_j_dot - l_ref * sp.cos(a) * theta_i_dot, theta_i_dot])}, 476)


def eq_30() -> Printed:
    """Eq 30: the reference acceleration, the second derivative of eq 28."""
    a = phi_ref + theta_i
    return Printed("eq 30", "q_ref_ddot = [x_j_ddot + l (theta_i_ddot sin + theta_i_dot^2 cos), y_j_ddot - l "
                            "(theta_i_ddot cos - theta_i_dot^2 sin), theta_i_ddot]",
                   {"q_ref_ddot": sp.Matrix([
                       x_j_ddot + l_ref * (theta_i_ddot * sp.sin(a) + theta_i_dot**2 * sp.cos(a)),
                       y_j_ddot - l_ref * (theta_i_ddot * sp.cos(a) - theta_i_dot**2 * sp.sin(a)),
                       theta_i_ddot])}, 480)


def eq_36() -> Printed:
    """Eq 36: ``F' = [[cos, 0], [sin, 0]] [v, omega]``."""
    return Printed("eq 36", "F_dot = [[cos theta, 0], [sin theta, 0]] [v, omega]",
                   {"F_dot": sp.Matrix([[c, 0], [s, 0]]) * sp.Matrix([v, omega])}, 528)


def eq_37() -> Printed:
    """Eq 37: the kinematic model extended with ``v`` as a state (printed order x, y, v, theta)."""
    return Printed("eq 37", "x_dot = v cos, y_dot = v sin, v_dot = u_bar, theta_dot = omega",
                   {"rates": sp.Matrix([v * c, v * s, u_bar, omega])}, 532)


def eq_38() -> Printed:
    """Eq 38: ``F'' = [[cos, -v sin], [sin, v cos]] [u_bar, omega]``."""
    return Printed("eq 38", "F_ddot = [[cos theta, -v sin theta], [sin theta, v cos theta]] [u_bar, omega]",
                   {"F_ddot": sp.Matrix([[c, -v * s], [s, v * c]]) * sp.Matrix([u_bar, omega])}, 542)


def eq_39() -> Printed:
    """Eq 39: state and input from the flat outputs, with the one-argument ``atan2(F2'/F1')``."""
    (F1, F2), (F1d, F2d), (F1dd, F2dd) = F[0], F[1], F[2]
    speed = sp.sqrt(F1d**2 + F2d**2)
    return Printed("eq 39", "theta = atan2(F2_dot/F1_dot), v = sqrt(F1_dot^2 + F2_dot^2), u_bar = (F1' F1'' + F2' "
                            "F2'')/v, omega = (F1' F2'' - F2' F1'')/v^2",
                   {"state": sp.Matrix([F1, F2, Atan2Ratio(F2d / F1d), speed]),
                    "inputs": sp.Matrix([(F1d * F1dd + F2d * F2dd) / speed,
                                         (F1d * F2dd - F2d * F1dd) / (F1d**2 + F2d**2)])}, 551)


def eq_40() -> Printed:
    """Eq 40: flat outputs from the state, ``F2'' = u_bar sin - v omega cos`` as printed."""
    return Printed("eq 40", "F1'' = u_bar cos - v omega sin, F2'' = u_bar sin - v omega cos",
                   {"rows": sp.Matrix([[x, y], [v * c, v * s],
                                       [u_bar * c - v * omega * s, u_bar * s - v * omega * c]])}, 565)


def eq_47() -> Printed:
    """Eq 47: the 6 x 6 boundary matrix for ``[a5, a4, a3, a2, a1, a0]``."""
    M = sp.Matrix([
        [0, 0, 0, 0, 0, 1],
        [T**5, T**4, T**3, T**2, T, 1],
        [0, 0, 0, 0, 1, 0],
        [5 * T**4, 4 * T**3, 3 * T**2, 2 * T, 1, 0],
        [0, 0, 0, 2, 0, 0],
        [20 * T**3, 12 * T**2, 6 * T, 2, 0, 0],
    ])
    return Printed("eq 47", "[F(0), F(T), F'(0), F'(T), F''(0), F''(T)] = M(T) [a5, a4, a3, a2, a1, a0]",
                   {"M": M}, 624)


#: eq 48's coefficients as printed, highest order first (t^5, t^4, t^3)
EQ48_COEFFICIENTS = {"F1": ("0.00001185", "-0.0004444", "0.004444"), "F2": ("0.000003951", "-0.0001481", "0.001481")}


def eq_48() -> Printed:
    """Eq 48: the leader's desired trajectories ``F_1^d(t), F_2^d(t)`` as printed."""
    parts = {
        name: sum(sp.Rational(cf) * t**p for cf, p in zip(coeffs, (5, 4, 3), strict=True))
        for name, coeffs in EQ48_COEFFICIENTS.items()
    }
    return Printed("eq 48", "F1d = 0.00001185 t^5 - 0.0004444 t^4 + 0.004444 t^3, F2d = 0.000003951 t^5 - 0.0001481 "
                            "t^4 + 0.001481 t^3",
                   parts, 628, data={"coefficients": EQ48_COEFFICIENTS})


def eqs_51_56() -> Printed:
    """Eqs 51-56: flatness control laws and the error dynamics they are said to give."""
    return Printed("eqs 51-56", "delta = F_d'' + rho_1 e_dot + rho_0 e with F'' = delta gives 0 = e_ddot + rho_1 "
                                "e_dot + rho_0 e",
                   {"laws": sp.Matrix([F1d_ddot + rho1 * e1_dot + rho0 * e1, F2d_ddot + rho1t * e2_dot + rho0t * e2]),
                    "error acceleration": sp.Matrix([F1d_ddot - delta1, F2d_ddot - delta2]),
                    "error dynamics": sp.Matrix([e1_ddot + rho1 * e1_dot + rho0 * e1,
                                                 e2_ddot + rho1t * e2_dot + rho0t * e2])},
                   664, data={"gains": {"rho0_x": "2", "rho1_x": "1", "rho1t_y": "6", "rho0t_y": "9"}})


def eqs_57_59() -> Printed:
    """Eqs 57 and 59: two definitions of the same names ``e_x, e_y, e_theta``."""
    delta_q = sp.Matrix([x_ref - x_i, y_ref - y_i, theta_ref - theta_i])
    Rt = sp.Matrix([[sp.cos(theta_i), sp.sin(theta_i), 0], [-sp.sin(theta_i), sp.cos(theta_i), 0], [0, 0, 1]])
    return Printed("eqs 57-59", "eq 57: [e_x, e_y, e_theta] = q_ref - q_i; eq 59: [e_x, e_y, e_theta] = "
                                "R(theta_i)^T (q_ref - q_i)",
                   {"eq 57": delta_q, "eq 59": Rt * delta_q}, 702)


def eq_59() -> Printed:
    """Eq 59: the tracking error in the follower's frame, ``[[c, s, 0], [-s, c, 0], [0, 0, 1]] (q_ref - q_i)``."""
    return Printed("eq 59", "[e_x, e_y, e_theta] = [[cos th_i, sin th_i, 0], [-sin th_i, cos th_i, 0], [0, 0, 1]] "
                            "(q_ref - q_i)",
                   {"e": eqs_57_59().parts["eq 59"]}, 710)


def eqs_60_61() -> Printed:
    """Eqs 60-61: follower references in flat output space with the follower headings."""
    return Printed("eqs 60-61", "F^{fs}_ref = [F1 - l^{refs} cos(phi^{refs} + theta_is), F2 - l^{refs} "
                                "sin(phi^{refs} + theta_is)]",
                   {"follower 1": sp.Matrix([F[0][0] - l_ref1 * sp.cos(phi_ref1 + theta_i1),
                                             F[0][1] - l_ref1 * sp.sin(phi_ref1 + theta_i1)]),
                    "follower 2": sp.Matrix([F[0][0] - l_ref2 * sp.cos(phi_ref2 + theta_i2),
                                             F[0][1] - l_ref2 * sp.sin(phi_ref2 + theta_i2)])}, 718)


def eq_62() -> Printed:
    """Eq 62: the follower errors, as printed (the fourth line's left side repeats ``e_1^{f2}``)."""
    return Printed("eq 62", "e_1^{f1} = F_1^{f1}_ref - F_1^{f1}, e_2^{f1} = ..., e_1^{f2} = F_1^{f2}_ref - "
                            "F_1^{f2}, e_1^{f2} = F_2^{f2}_ref - F_2^{f2}",
                   {"lines": ((e1_f1, F1_f1_ref - F1_f1), (e2_f1, F2_f1_ref - F2_f1),
                              (e1_f2, F1_f2_ref - F1_f2), (e1_f2, F2_f2_ref - F2_f2))}, 739)


def eqs_63_66() -> Printed:
    """Eqs 63-66: the followers' control laws and error dynamics (same form as eqs 51-56).

    Eq 65 writes ``F_1''`` for the follower's ``F_1^{fs}''``; transcribed with the
    follower's (eq 65's own left side makes that the only reading).
    """
    p = eqs_51_56()
    return Printed("eqs 63-66", "delta^{fs} = F^{fs}_ref'' + rho^{fs}_1 e_dot^{fs} + rho^{fs}_0 e^{fs} gives 0 = "
                                "e_ddot^{fs} + rho_1^{fs} e_dot^{fs} + rho_0^{fs} e^{fs}",
                   dict(p.parts), 751,
                   data={"gains": {"follower1": {"rho0": "3", "rho1": "2", "rho1t": "5", "rho0t": "8"},
                                   "follower2": {"rho0": "2", "rho1": "1", "rho1t": "6", "rho0t": "9"}}})


def eq_68() -> Printed:
    """Eq 68: the PID formation law ``v_i = v_j [PID(e_x)]``, ``omega_i = PID(e_y)``."""
    return Printed("eq 68", "v_i = v_j [k_px e_x + k_ix int e_x + k_dx e_x_dot], omega_i = k_py e_y + k_iy int e_y "
                            "+ k_dy e_y_dot",
                   {"commands": sp.Matrix([v_j * (k_px * e_x + k_ix * int_e_x + k_dx * e_x_dot),
                                           k_py * e_y + k_iy * int_e_y + k_dy * e_y_dot])}, 781,
                   data={"gains": {
                       "follower1": {"kp_x": "5.028", "ki_x": "0.197", "kd_x": "-0.217",
                                     "kp_y": "10", "ki_y": "0.2", "kd_y": "1"},
                       "follower2": {"kp_x": "6.064", "ki_x": "0.169", "kd_x": "-0.256",
                                     "kp_y": "9.84", "ki_y": "0.24", "kd_y": "1.04"}}})


def table_3() -> Printed:
    """Table 3: the physical parameters."""
    return Printed("table 3", "m_o = 11 kg, I_o = 0.4136 kg m^2, b = 0.1 m, d = 0.04 m, r = 0.025 m",
                   {}, 315, data={"m": "11", "I": "0.4136", "b": "0.1", "d": "0.04", "r": "0.025"})


#: Table 4 as printed: state -> (initial, final)
TABLE4 = {"x": ("0.0", "1.5"), "y": ("0.0", "0.5"), "theta": ("0.0", "0.0"), "v": ("0.0", "0.0"),
          "omega": ("0.0", "0.0"), "u_bar": ("0.0", "0.0")}


def table_4() -> Printed:
    """Table 4: the leader's terminal conditions (rest to rest in 15 s)."""
    return Printed("table 4", "x: 0 -> 1.5, y: 0 -> 0.5, theta: 0 -> 0, v, omega, u_bar: 0 -> 0, T = 15 s",
                   {}, 590, data={"conditions": TABLE4, "T": "15"})


#: Table 5 as printed: robot -> (F1 initial, F1 final, F2 initial, F2 final, l, phi)
TABLE5 = {
    "follower 1": ("-0.49", "1", "-0.11", "0.33", "0.52", "0.2276"),
    "follower 2": ("-1.03", "0.5", "-0.22", "0.17", "1.054", "0.2109"),
}


def table_5() -> Printed:
    """Table 5: the followers' terminal conditions and formation geometry ``(l, phi)``."""
    return Printed("table 5", "follower 1: (-0.49, -0.11) -> (1, 0.33), l = 0.52, phi = 0.2276; follower 2: (-1.03, "
                              "-0.22) -> (0.5, 0.17), l = 1.054, phi = 0.2109",
                   {}, 742, data={"rows": TABLE5})


def table_6() -> Printed:
    """Table 6: error ranges of follower 1 under PID and flatness-based control.

    Only the sentence: the numbers are simulation results, which the review stage holds
    against its runs with the one transcription of them, ``flatsim.thesis.TABLE6``.
    """
    return Printed("table 6", "follower 1 errors: PID distance -0.02 to 0.035 m, bearing -0.15 to 0.05 rad; "
                              "flatness 0.018 to 0 m, 0.1 to 0 rad",
                   {}, 973)


@cache
def transcriptions() -> tuple[Printed, ...]:
    """Every transcribed item, in the order of the text."""
    return (
        eq_1(), eq_2(), eqs_3_5(), eqs_6_8(), eq_9(), eq_10(), eq_11(), eq_13(), eq_18(), eq_19(),
        eq_23(), eq_24(), eq_27(), eq_28(), eq_29(), eq_30(), eq_36(), eq_37(), eq_38(), eq_39(),
        eq_40(), eq_47(), eq_48(), eqs_51_56(), eqs_57_59(), eq_59(), eqs_60_61(), eq_62(),
        eqs_63_66(), eq_68(), table_3(), table_4(), table_5(), table_6(),
    )


def by_ref(ref: str) -> Printed:
    """The transcription with reference ``ref`` (``"eq 23"``, ``"table 5"``, ...)."""
    for item in transcriptions():
        if item.ref == ref:
            return item
    raise KeyError(ref)


# keep names used only in docs and by the errata importable from here
__all__ = [
    "CLAIMS", "NOTATION", "Atan2Ratio", "Claim", "Printed", "by_ref", "latex_names", "normalise",
    "transcriptions", "lam", "theta_ddot", "x_ddot", "y_ddot", "v_dot", "omega_dot",
]
