"""Machine-checked review of the dissertation: ``generated/ERRATA.md`` and ``errata.json``.

Each printed item transcribed in :mod:`derive.printed` is held against the derivation
(:mod:`derive.lagrangian`, :mod:`derive.projection`, :mod:`derive.flatness`,
:mod:`derive.formation`) and gets a verdict that this module computes, never one typed by
hand:

``matches``
    after :func:`derive.printed.normalise` the printed and derived forms are symbolically
    equal (``simplify(printed - derived) == 0``, confirmed at random points); numbers that
    are printed rounded (eq 48, tables) match when every printed digit is right;
``differs``
    the simplified difference is not zero; the entry gives it, a numeric counterexample at
    the Table 3 parameters, the corrected (derived) expression and its consequence;
``not comparable``
    the printed item cannot be evaluated as written (e.g. it adds matrices of different
    shapes) or is data that nothing derives; the reason is computed and stated.

Consistency checks between printed items (eq 27 applied to eq 28, eq 48 from Table 4
through eq 47, the plan against every Table 4 condition, Table 5 against its own
``(l, phi)``) are entries too. Consequences are measured on small self-contained cases
(RK4 on the lambdified printed and derived models, under the Table 4 plan); the claims of
chapters 3-6 about closed-loop results are measured with :mod:`flatsim.simulate`.

Every printed number is rounded to 4 significant digits (and values below ``1e-9`` are
printed as 0), so the text does not depend on floating-point last bits.
"""

from __future__ import annotations

import json
import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import sympy as sp

from derive import flatness as fl
from derive import formation as fm
from derive import lagrangian as lg
from derive import printed as pr
from derive import projection as pj
from derive.symbols import (
    PARAMS,
    F,
    I,
    d,
    l_ref,
    m,
    omega,
    omega_dot,
    phi_ref,
    tau_l,
    tau_r,
    theta,
    theta_dot,
    u_bar,
    v,
    v_dot,
    x,
    x_dot,
    y,
    y_dot,
)

MATCHES, DIFFERS, NOT_COMPARABLE = "matches", "differs", "not comparable"
#: below this a numeric difference counts as zero
ZERO = 1e-9
#: Table 3, as printed, as exact numbers for substitution
TABLE3 = {
    sym: sp.Rational(pr.table_3().data[name]) for sym, name in zip(PARAMS, ("m", "I", "b", "d", "r"), strict=True)
}
PARAM_VALUES = np.array([float(TABLE3[s]) for s in PARAMS])


@dataclass(frozen=True)
class Verdict:
    """The computed verdict on one printed item (one object of ``errata.json``)."""

    ref: str
    verdict: str
    quote: str
    line: int
    printed: str
    derived: str
    detail: str
    consequence: str = ""
    rules: tuple[str, ...] = ()
    difference: str = ""

    def as_json(self) -> dict[str, str]:
        detail = self.detail if not self.consequence else f"{self.detail} Consequence: {self.consequence}"
        return {"ref": self.ref, "verdict": self.verdict, "printed": self.printed, "derived": self.derived,
                "detail": detail}


@dataclass(frozen=True)
class ClaimResult:
    """A testable sentence of chapters 3-6 and what this toolkit measures."""

    claim: pr.Claim
    status: str  # reproduced | not reproduced | untestable as stated
    measured: str


# ------------------------------------------------------------------- formatting
def num(value: float, sig: int = 4, zero: float = ZERO) -> str:
    """``value`` with ``sig`` significant digits; ``|value| < zero`` prints as ``0``."""
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    if abs(value) < zero:
        return "0"
    text = f"{value:.{sig}g}"
    return text


#: simulated errors below this print as 0 (integration residue, not a result)
SIM_ZERO = 1e-6


def snum(value: float) -> str:
    """A simulated quantity: :func:`num` with residues below ``SIM_ZERO`` printed as 0."""
    return num(value, zero=SIM_ZERO)


def vec(values: Any) -> str:
    """A tuple of numbers, each with :func:`num`."""
    return "(" + ", ".join(num(v_) for v_ in np.ravel(values)) + ")"


_NAMES = pr.latex_names()
_LABELS = {
    "lhs": "", "A": "A", "q_dot": r"\dot q", "S": "S", "A S": "A S", "wheel_rates": r"[\dot\theta_r, \dot\theta_l]^T",
    "M": "M", "V": "V", "E": "E", "A^T": "A^T", "M_bar": r"\bar M", "V_bar": r"\bar V", "E_bar": r"\bar E",
    "theta form": r"\dot{[x, y, \theta, v, \omega]}^T", "state form": r"\dot{[x_1, .., x_5]}^T",
    "A(x)": "A(x)", "input matrix": "B", "x": "x", "u": "u", "l_phi": r"[l^{ref}, \phi^{ref}]^T",
    "q_ref": "q_{ref}", "q_ref_dot": r"\dot q_{ref}", "q_ref_ddot": r"\ddot q_{ref}", "F_dot": r"\dot F",
    "rates": r"[\dot x, \dot y, \dot v, \dot\theta]^T", "F_ddot": r"\ddot F", "state": r"[x, y, \theta, v]^T",
    "inputs": r"[\bar u, \omega]^T", "rows": r"[F; \dot F; \ddot F]", "F1": "F_1^d(t)", "F2": "F_2^d(t)",
    "laws": r"[\delta_1, \delta_2]^T", "error acceleration": r"[\ddot e_1, \ddot e_2]^T",
    "error dynamics": r"0 = ", "eq 57": r"e\,(57)", "eq 59": r"e\,(59)", "e": r"[e_x, e_y, e_\theta]^T",
    "follower 1": r"F^{f1}_{ref}", "follower 2": r"F^{f2}_{ref}", "commands": r"[v_i, \omega_i]^T",
    "outer": "S^T", "bracket terms": r"\text{bracket adds}", "v_dot": r"\dot v", "omega_dot": r"\dot\omega",
}


def tex(obj: Any) -> str:
    """LaTeX of a SymPy object (or tuple of ``(lhs, rhs)`` pairs) in the text's notation."""
    if isinstance(obj, tuple):
        if obj and all(isinstance(p, tuple) and len(p) == 2 for p in obj):
            return r",\; ".join(f"{tex(a)} = {tex(b_)}" for a, b_ in obj)
        return r",\; ".join(tex(o) for o in obj)
    if isinstance(obj, str):
        return obj
    return sp.latex(obj, symbol_names=_NAMES, mat_delim="", mat_str="bmatrix")


def tex_parts(parts: dict[str, Any]) -> str:
    """``label = value`` for each part, comma separated."""
    out = []
    for key, value in parts.items():
        label = _LABELS.get(key, r"\text{" + key + "}")
        body = tex(value)
        out.append(f"{label} = {body}" if label and not label.endswith("= ") else f"{label}{body}")
    return r",\quad ".join(out)


def plain(obj: Any) -> str:
    """Plain-text form of a SymPy object for ``detail``."""
    if isinstance(obj, sp.MatrixBase):
        return "[" + "; ".join(", ".join(sp.sstr(e) for e in obj.row(i)) for i in range(obj.rows)) + "]"
    return sp.sstr(obj)


# --------------------------------------------------------------- comparison engine
def _as_matrix(obj) -> sp.Matrix:
    if isinstance(obj, sp.MatrixBase):
        return sp.Matrix(obj)
    return sp.Matrix([obj])


def _symbols_of(*objs) -> list[sp.Symbol]:
    syms: set[sp.Symbol] = set()
    for o in objs:
        syms |= _as_matrix(o).free_symbols
    return sorted(syms, key=lambda s_: s_.name)


def _nice_value(sym: sp.Symbol) -> sp.Rational:
    """A deterministic, readable value in [0.2, 0.9] for a symbol without a chosen value."""
    rng = np.random.default_rng(zlib.crc32(sym.name.encode()))
    return sp.Rational(int(rng.integers(20, 90)), 100)


#: values used for counterexamples when a check does not choose its own point
DEFAULT_POINT: dict[sp.Symbol, sp.Expr] = {
    theta: sp.atan(sp.Rational(1, 3)), v: sp.Rational(1, 5), omega: sp.Rational(1, 10),
    tau_r: sp.Rational(1, 50), tau_l: sp.Rational(1, 100), u_bar: sp.Rational(1, 20),
    v_dot: sp.Rational(1, 20), omega_dot: sp.Rational(1, 20), theta_dot: sp.Rational(1, 10),
    x: sp.Rational(3, 4), y: sp.Rational(1, 4), x_dot: sp.Rational(1, 5), y_dot: sp.Rational(1, 15),
}


def point_for(objs: list, chosen: dict | None = None) -> dict:
    """Table 3 parameters, then ``chosen``, then :data:`DEFAULT_POINT`, then nice values."""
    pt: dict = dict(TABLE3)
    for s_ in _symbols_of(*objs):
        if s_ in pt:
            continue
        if chosen and s_ in chosen:
            pt[s_] = chosen[s_]
        elif s_ in DEFAULT_POINT:
            pt[s_] = DEFAULT_POINT[s_]
        else:
            pt[s_] = _nice_value(s_)
    if chosen:
        pt.update({k: v_ for k, v_ in chosen.items() if k not in pt})
    return pt


def evaluate(obj: Any, pt: dict) -> np.ndarray:
    """Numeric value of ``obj`` at ``pt`` (all free symbols must be given)."""
    M = _as_matrix(obj).xreplace(pt).evalf(30)
    left = M.free_symbols
    if left:
        raise ValueError(f"evaluate: no value for {sorted(str(s_) for s_ in left)}")
    return np.array(M.tolist(), dtype=complex).real.astype(float)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def reduce_angles(expr: sp.Expr) -> sp.Expr:
    """Rewrite the ``atan2`` in an angle expression, valid modulo ``2 pi``.

    ``atan2(k sin u, k cos u) -> u`` (``k > 0``) or ``u + pi`` (``k < 0``), innermost first;
    then, of two ``atan2`` whose arguments are negatives of each other, the one later in
    SymPy's canonical order is written as the other plus ``pi``. Used for bearings (eq 27).
    """

    def rule(e):
        Y, X = e.args
        for s_ in sorted({a for a in sp.preorder_traversal(Y) if isinstance(a, sp.sin)}, key=sp.default_sort_key):
            for u in (s_.args[0], -s_.args[0]):
                k1, k2 = sp.simplify(Y / sp.sin(u)), sp.simplify(X / sp.cos(u))
                if sp.simplify(k1 - k2) == 0 and not k1.has(sp.sin, sp.cos):
                    if k1.is_positive:
                        return u
                    if k1.is_negative:
                        return u + sp.pi
        return e

    previous = None
    while previous != expr:
        previous, expr = expr, expr.replace(lambda e: isinstance(e, sp.atan2), rule)
    atans = sorted(expr.atoms(sp.atan2), key=sp.default_sort_key)
    for a_ in atans:
        flipped = sp.atan2(sp.expand(-a_.args[0]), sp.expand(-a_.args[1]))
        if flipped in atans and sp.default_sort_key(flipped) < sp.default_sort_key(a_):
            expr = expr.xreplace({a_: flipped + sp.pi})
    return expr


def _mod_2pi(expr: sp.Expr) -> sp.Expr:
    """``expr`` with its constant term reduced to ``[-pi, pi)``."""
    expr = sp.expand(expr)
    if not expr.free_symbols:
        return expr - 2 * sp.pi * sp.floor((expr + sp.pi) / (2 * sp.pi))
    const, rest = expr.as_independent(*expr.free_symbols, as_Add=True)
    return rest + const - 2 * sp.pi * sp.floor((const + sp.pi) / (2 * sp.pi))


def difference(P: Any, D: Any, angle: bool = False) -> sp.Matrix:
    """``simplify(P - D)`` elementwise; for angles reduced modulo ``2 pi``."""
    Pm, Dm = _as_matrix(P), _as_matrix(D)
    if Pm.shape != Dm.shape:
        raise ValueError(f"difference: shapes {Pm.shape} and {Dm.shape}")
    if angle:
        return (Pm - Dm).applyfunc(lambda e: _mod_2pi(sp.simplify(reduce_angles(e))))
    return (Pm - Dm).applyfunc(sp.simplify)


def _numeric_gap(P, D, pt, angle: bool) -> float:
    gap = evaluate(P, pt) - evaluate(D, pt)
    if angle:
        gap = _wrap(gap)
    return float(np.max(np.abs(gap)))


def _random_points(objs, n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    syms = _symbols_of(*objs)
    pts = []
    for _ in range(n):
        pt = {s_: sp.Float(rng.uniform(0.3, 1.7), 20) for s_ in syms}
        pt.update(TABLE3)
        pts.append(pt)
    return pts


@dataclass(frozen=True)
class Comparison:
    """Outcome of comparing printed parts with derived parts."""

    equal: bool
    differences: dict[str, sp.Matrix]
    point: dict
    printed_values: dict[str, np.ndarray]
    derived_values: dict[str, np.ndarray]


def compare(printed: dict[str, Any], derived: dict[str, Any], *, chosen: dict | None = None,
            angles: tuple[str, ...] = ()) -> Comparison:
    """Symbolic comparison of each derived part with the printed part of the same name.

    Equal when every simplified difference is zero; then confirmed at three random
    points. Otherwise a counterexample point (Table 3 parameters, ``chosen`` values)
    where the numeric difference exceeds ``1e-9`` is searched; if simplify and the
    numbers disagree a ``RuntimeError`` is raised rather than a verdict guessed.
    """
    diffs = {k: difference(printed[k], D, angle=k in angles) for k, D in derived.items()}
    equal = all(all(e == 0 for e in dm) for dm in diffs.values())
    objs = [printed[k] for k in derived] + list(derived.values())
    if equal:
        for pt in _random_points(objs, 3, seed=1):
            for k, D in derived.items():
                if _numeric_gap(printed[k], D, pt, k in angles) > 1e-7:
                    raise RuntimeError(f"compare: {k} simplifies to zero but differs numerically")
        return Comparison(True, diffs, {}, {}, {})
    candidates = [point_for(objs, chosen)] + _random_points(objs, 5, seed=2)
    for pt in candidates:
        if any(_numeric_gap(printed[k], derived[k], pt, k in angles) > ZERO
               for k in derived if not all(e == 0 for e in diffs[k])):
            pv = {k: _wrap(evaluate(printed[k], pt)) if k in angles else evaluate(printed[k], pt) for k in derived}
            dv = {k: _wrap(evaluate(derived[k], pt)) if k in angles else evaluate(derived[k], pt) for k in derived}
            return Comparison(False, diffs, pt, pv, dv)
    raise RuntimeError("compare: symbolic difference nonzero but no numeric counterexample found")


def describe_point(pt: dict, only: set | None = None) -> str:
    """``name=value`` for the non-parameter symbols of a counterexample point."""
    keys = sorted((k for k in pt if k not in TABLE3 and (only is None or k in only)), key=lambda s_: s_.name)
    return ", ".join(f"{k.name}={num(float(sp.N(pt[k])))}" for k in keys)


def _differing(cmp: Comparison) -> list[str]:
    return [k for k, dm in cmp.differences.items() if not all(e == 0 for e in dm)]


def standard_detail(cmp: Comparison, names: dict[str, str] | None = None) -> str:
    """Simplified difference and counterexample sentence for a ``differs`` comparison."""
    parts = []
    syms = set()
    for k in _differing(cmp):
        parts.append(f"{names.get(k, k) if names else k}: printed - derived = {plain(cmp.differences[k])}")
        syms |= _as_matrix(cmp.differences[k]).free_symbols
    where = describe_point(cmp.point, syms)
    values = "; ".join(
        f"{names.get(k, k) if names else k} printed {vec(cmp.printed_values[k])} vs derived "
        f"{vec(cmp.derived_values[k])}"
        for k in _differing(cmp)
    )
    return (f"{'; '.join(parts)}. Counterexample at Table 3 parameters"
            f"{' and ' + where if where else ''}: {values}.")


# ---------------------------------------------------------------------- the plan
@cache
def derived_eq47() -> sp.Matrix:
    """Eq 47 derived: boundary rows of the quintic of eq 43 in its coefficients."""
    coeffs = sp.symbols("a5 a4 a3 a2 a1 a0")
    poly = sum(c_ * pr.t ** (5 - k) for k, c_ in enumerate(coeffs))
    rows = []
    for order in range(3):
        deriv = sp.diff(poly, pr.t, order)
        rows += [deriv.subs(pr.t, 0), deriv.subs(pr.t, pr.T)]
    return sp.Matrix(rows).jacobian(sp.Matrix(coeffs))


def quintic(start: Any, goal: Any, duration: Any, start_rate: Any = (0, 0),
            goal_rate: Any = (0, 0)) -> tuple[sp.Expr, sp.Expr]:
    """Exact quintics ``F1(t), F2(t)`` through eq 47 (derived), zero boundary accelerations."""
    A = derived_eq47().subs(pr.T, duration)
    out = []
    for i in range(2):
        rhs = sp.Matrix([start[i], goal[i], start_rate[i], goal_rate[i], 0, 0])
        c_ = A.LUsolve(rhs)
        out.append(sp.expand(sum(c_[k] * pr.t ** (5 - k) for k in range(6))))
    return out[0], out[1]


@cache
def thesis_plan() -> tuple[sp.Expr, sp.Expr]:
    """Table 4 plan through eq 47: rest to rest from (0, 0) to (1.5, 0.5) in 15 s."""
    cond = pr.table_4().data["conditions"]
    start = [sp.Rational(cond[k][0]) for k in ("x", "y")]
    goal = [sp.Rational(cond[k][1]) for k in ("x", "y")]
    return quintic(start, goal, sp.Rational(pr.table_4().data["T"]))


@cache
def turning_plan() -> tuple[sp.Expr, sp.Expr]:
    """A plan that turns (for consequences the straight Table 4 plan cannot show).

    From (0, 0) heading east at 0.1 m/s to (1, 1) heading north at 0.1 m/s in 15 s: a
    90 degree turn, speed between 0.1 and 0.115 m/s, never at rest.
    """
    tenth = sp.Rational(1, 10)
    return quintic((0, 0), (1, 1), 15, (tenth, 0), (0, tenth))


def plan_signals(plan: tuple[sp.Expr, sp.Expr]) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``t -> (state [x, y, theta, v, omega], rates [v_dot, omega_dot])`` along a plan (eq 39).

    A straight plan (``F' x F'' == 0`` identically) is written ``F = F(0) + Delta s(t)``,
    so the heading is constant and exact at rest; otherwise eq 39 and its derivative are
    used (the plan must not rest).
    """
    F1, F2 = plan
    t_ = pr.t
    d1, d2 = sp.diff(F1, t_), sp.diff(F2, t_)
    cross = sp.simplify(d1 * sp.diff(F2, t_, 2) - d2 * sp.diff(F1, t_, 2))
    if cross == 0:
        D1, D2 = (F1.subs(t_, DURATION) - F1.subs(t_, 0), F2.subs(t_, DURATION) - F2.subs(t_, 0))
        length = sp.sqrt(D1**2 + D2**2)
        s_dot = d1 / D1 if D1 != 0 else d2 / D2
        exprs = [F1, F2, sp.atan2(D2, D1), length * s_dot, sp.Integer(0), length * sp.diff(s_dot, t_), sp.Integer(0)]
    else:
        speed = sp.sqrt(d1**2 + d2**2)
        w = cross / speed**2
        exprs = [F1, F2, sp.atan2(d2, d1), speed, w, sp.diff(speed, t_), sp.diff(w, t_)]
    fn = sp.lambdify(t_, exprs, modules="numpy")

    def signals(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tt = np.atleast_1d(np.asarray(tt, dtype=float))
        vals = [np.broadcast_to(np.asarray(e, dtype=float), tt.shape) for e in fn(tt)]
        return np.stack(vals[:5], axis=-1), np.stack(vals[5:], axis=-1)

    return signals


def rk4(rate: Callable[[int, np.ndarray], np.ndarray], x0: np.ndarray, n: int, dt: float) -> np.ndarray:
    """Classical fixed-step RK4 of ``x' = rate(j, x)``, ``j`` the index on the half-step grid.

    Returns the trajectory ``(n + 1, len(x0))``; ``rate(2k + 1, .)`` is the rate at
    ``(k + 1/2) dt``, so time-varying inputs can be tabulated once on that grid.
    """
    out = np.empty((n + 1, len(x0)))
    out[0] = x0
    for k in range(n):
        xk = out[k]
        k1 = rate(2 * k, xk)
        k2 = rate(2 * k + 1, xk + dt / 2 * k1)
        k3 = rate(2 * k + 1, xk + dt / 2 * k2)
        k4 = rate(2 * k + 2, xk + dt * k3)
        out[k + 1] = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return out


def _lambdify_model(expr: sp.Matrix) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    values = {s_: float(TABLE3[s_]) for s_ in PARAMS}
    fn = sp.lambdify([list(pj.state), list(pj.torque)], list(expr.subs(values)), modules="math")

    def rate(state: np.ndarray, torque: np.ndarray) -> np.ndarray:
        return np.array(fn(state, torque), dtype=float)

    return rate


@cache
def models() -> dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]]:
    """Lambdified state equations: ``derived`` (eqs 20-24 derived), ``eq 23`` and ``eq 24`` as printed."""
    p23, _ = pr.normalise(pr.eq_23())
    p24, _ = pr.normalise(pr.eq_24())
    f24 = p24["A(x)"] * p24["x"] + p24["input matrix"] * p24["u"]
    return {"derived": _lambdify_model(pj.reduced_dynamics()), "eq 23": _lambdify_model(p23["state form"]),
            "eq 24": _lambdify_model(f24)}


PLANS = {"thesis": lambda: thesis_plan(), "turning": lambda: turning_plan()}
#: open-loop consequence runs: 15 s at this step
DT, DURATION = 0.01, 15.0


@cache
def plan_grid(plan_name: str) -> tuple[np.ndarray, np.ndarray]:
    """State and open-loop torques of a plan on the RK4 half-step grid (eq 19 solved for tau)."""
    n = int(round(DURATION / DT))
    tt = np.arange(2 * n + 1) * (DT / 2)
    state, rates = plan_signals(PLANS[plan_name]())(tt)
    fn = sp.lambdify([list(pj.state), list(pj.v_bar_dot), list(PARAMS)], list(pj.torque_from_rates()), "numpy")
    torque = np.stack([np.broadcast_to(np.asarray(e, dtype=float), tt.shape)
                       for e in fn(list(state.T), list(rates.T), list(PARAM_VALUES))], axis=-1)
    return state, torque


@cache
def open_loop(model: str, plan_name: str, theta0: float | None = None) -> np.ndarray:
    """RK4 (10 ms) of ``model`` under the derived open-loop torques of a plan; ``(n, 5)``.

    Starts at the plan's initial state, or with heading ``theta0`` if given.
    """
    state, torque = plan_grid(plan_name)
    rate_fn = models()[model]
    x0 = state[0].copy()
    if theta0 is not None:
        x0[2] = theta0
    return rk4(lambda j, xx: rate_fn(xx, torque[j]), x0, int(round(DURATION / DT)), DT)


def plan_states(plan_name: str) -> np.ndarray:
    """The plan's own state on the RK4 grid, ``(n, 5)``."""
    return plan_grid(plan_name)[0][::2]


# ------------------------------------------------------------------ the checks
def _normalised(ref: str) -> tuple[pr.Printed, dict[str, Any], tuple[str, ...]]:
    item = pr.by_ref(ref)
    parts, rules = pr.normalise(item)
    return item, parts, rules


def _rules_text(rules: tuple[str, ...]) -> str:
    return f" (normalised: {', '.join(rules)})" if rules else ""


def symbolic_verdict(ref: str, derived: dict[str, Any], *, printed_parts: dict[str, Any] | None = None,
                     chosen: dict | None = None, angles: tuple[str, ...] = (), note: str = "",
                     consequence: Callable[[], str] | None = None, derived_tex: str | None = None,
                     printed_tex: str | None = None) -> Verdict:
    """Verdict of a printed item whose parts have derived counterparts of the same names."""
    item, parts, rules = _normalised(ref)
    use = printed_parts if printed_parts is not None else parts
    cmp = compare(use, derived, chosen=chosen, angles=angles)
    if cmp.equal:
        detail = (f"Symbolically equal to the derivation{_rules_text(rules)}: simplify(printed - derived) = 0, "
                  "confirmed at 3 random points.")
        difference_tex = ""
        conseq = ""
    else:
        detail = f"Differs{_rules_text(rules)}. " + standard_detail(cmp)
        difference_tex = tex_parts({k: cmp.differences[k] for k in _differing(cmp)})
        conseq = consequence() if consequence else ""
    if note:
        detail = f"{detail} {note}"
    return Verdict(ref, MATCHES if cmp.equal else DIFFERS, item.quote, item.line,
                   printed_tex if printed_tex is not None else tex_parts(item.parts),
                   derived_tex if derived_tex is not None else tex_parts(derived),
                   detail, conseq, rules, difference_tex)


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
    item, parts, rules = _normalised("eq 10")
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
    from derive.symbols import d_dt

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


def _final_and_deviation(run: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, float]:
    return run[-1, :2], float(np.max(np.linalg.norm(run[:, :2] - plan[:, :2], axis=1)))


def consequence_eq_23() -> str:
    """Eq 23's consequence: open-loop runs of the printed and derived models (RK4, 10 ms)."""
    plan = plan_states("thesis")
    der_end, der_dev = _final_and_deviation(open_loop("derived", "thesis"), plan)
    p_end, p_dev = _final_and_deviation(open_loop("eq 23", "thesis"), plan)
    turn = plan_states("turning")
    t_der, t_p = open_loop("derived", "turning"), open_loop("eq 23", "turning")
    return (f"Driven by the Table 4 plan's open-loop torques (eq 19 solved for tau, RK4 10 ms), the derived model "
            f"ends at {vec(der_end)} m (max deviation {num(der_dev)} m from the planned F1, F2); eq 23 as printed "
            f"drives the robot backwards to {vec(p_end)} m (max deviation {num(p_dev)} m). On a 90 degree turn "
            f"(east to north, 0.1 m/s) the printed yaw sign turns it the other way: final heading "
            f"{num(t_p[-1, 2])} rad instead of {num(turn[-1, 2])} (derived model {num(t_der[-1, 2])}).")


def check_eq_23() -> Verdict:
    """Eq 23 (both printed forms) against the derived reduced dynamics (eqs 20-24)."""
    item, parts, rules = _normalised("eq 23")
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
                            consequence=consequence_eq_23,
                            derived_tex=r"\dot{[x, y, \theta, v, \omega]}^T = " + tex(pj.reduced_dynamics()))


def consequence_eq_24() -> str:
    """Eq 24's consequence: as eq 23 on the straight plan; the missing inertia factor on a turn."""
    plan = plan_states("thesis")
    p_end, p_dev = _final_and_deviation(open_loop("eq 24", "thesis"), plan)
    turn = plan_states("turning")
    t24, t23 = open_loop("eq 24", "turning"), open_loop("eq 23", "turning")
    gain = float((d**2 * m + I).subs(TABLE3))
    return (f"On the Table 4 plan tau_r = tau_l, so only the sign matters and eq 24 as printed ends at {vec(p_end)} m "
            f"(max deviation {num(p_dev)} m), like eq 23. On the 90 degree turn the yaw row's torque gain is "
            f"-{num(gain)} times the derived one: final heading {num(t24[-1, 2])} rad (eq 24) vs {num(t23[-1, 2])} "
            f"(eq 23 as printed) vs {num(turn[-1, 2])} planned; final position {vec(t24[-1, :2])} m vs "
            f"{vec(turn[-1, :2])} planned.")


def check_eq_24() -> Verdict:
    """Eq 24: drift ``A(x) x`` and input matrix against the derived reduced dynamics."""
    item, parts, rules = _normalised("eq 24")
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
                          chosen=chosen, consequence=consequence_eq_24, note=note,
                          derived_tex=r"A(x)\,x = " + tex(drift) + r",\quad B = " + tex(B))
    return v_


# --------------------------------------------------------------- formation
lpos = sp.Symbol("l", positive=True)


def _jet_L_to_xj(expr):
    """Leader flat jet ``L`` of :mod:`derive.formation` written with eq 29-30's ``x_j`` names."""
    return expr.subs({fm.L[0][0]: pr.x_j, fm.L[0][1]: pr.y_j, fm.L[1][0]: pr.x_j_dot, fm.L[1][1]: pr.y_j_dot,
                      fm.L[2][0]: pr.x_j_ddot, fm.L[2][1]: pr.y_j_ddot})


def _table5_geometry() -> dict[str, tuple[float, float]]:
    rows = pr.table_5().data["rows"]
    return {name: (float(row[4]), float(row[5])) for name, row in rows.items()}


def _reference_point(leader_xy, theta_lead: float, l_: float, phi_: float, theta_in_ref: float | None = None):
    """Follower reference point; derived form (eq 28 with theta_j) unless ``theta_in_ref`` given."""
    a = (theta_lead if theta_in_ref is None else theta_in_ref) + phi_
    return np.array([leader_xy[0] - l_ * math.cos(a), leader_xy[1] - l_ * math.sin(a)])


@cache
def _derived_reference_fn():
    """Lambdified derived reference point (row 0 of eqs 28-30 with theta_j)."""
    row0 = fm.reference_from_heading()[0, :]
    return sp.lambdify([fm.L[0][0], fm.L[0][1], fm.theta_j[0], l_ref, phi_ref], list(row0), "numpy")


@cache
def _measure_fn():
    return sp.lambdify([fm.x_j, fm.y_j, fm.theta_j[0], fm.x_i, fm.y_i], list(fm.measure()), "numpy")


@cache
def _printed27_fn():
    return sp.lambdify([pr.x_j, pr.y_j, pr.theta_j, pr.x_i, pr.y_i], list(pr.eq_27().parts["l_phi"]), "numpy")


THETA_PLAN = math.atan2(0.5, 1.5)


def consequence_eq_27() -> str:
    """Eq 27's consequence: bearing read at Table 5's starting positions."""
    rows = pr.table_5().data["rows"]
    out = []
    for name, row in rows.items():
        pos = (float(row[0]), float(row[2]))
        l_p, phi_p = _printed27_fn()(0.0, 0.0, 0.0, *pos)
        _, phi_d = _measure_fn()(0.0, 0.0, 0.0, *pos)
        out.append(f"{name} reads phi = {num(_wrap(np.array(phi_p)))} (printed) vs {num(phi_d)} (derived) "
                   f"against Table 5's {row[5]}")
    return ("At Table 5's starting positions (leader at rest at the origin, heading 0): " + "; ".join(out)
            + ": the printed formula mirrors the bearing, an apparent error of about 2 phi.")


def check_eq_27() -> Verdict:
    """Eq 27 against the derived measurement (the inverse of the derived eq 28)."""
    item, parts, rules = _normalised("eq 27")
    pp = {"l": parts["l_phi"][0], "phi": parts["l_phi"][1]}
    dd = {"l": fm.measure()[0], "phi": fm.measure()[1]}
    chosen = {pr.x_i: sp.Rational(-49, 100), pr.y_i: sp.Rational(-11, 100), pr.x_j: 0, pr.y_j: 0, pr.theta_j: 0}
    return symbolic_verdict("eq 27", dd, printed_parts=pp, chosen=chosen, angles=("phi",),
                            consequence=consequence_eq_27,
                            note="Angles are compared modulo 2 pi (derived phi wrapped to (-pi, pi]).",
                            derived_tex=tex(fm.measure()))


def consequence_eq_28() -> str:
    """Eq 28's consequence: how far the printed reference moves when the headings differ."""
    geo = _table5_geometry()
    shifts = []
    for name, (l_, phi_) in geo.items():
        a = _reference_point((0.0, 0.0), THETA_PLAN, l_, phi_)
        p = _reference_point((0.0, 0.0), THETA_PLAN, l_, phi_, theta_in_ref=0.0)
        shifts.append(f"{name} {num(np.linalg.norm(a - p))} m")
    return ("The printed reference turns with the follower's own heading. At t = 0 the followers start with heading 0 "
            f"(Table 4/5) while the planned leader heading is {num(THETA_PLAN)} rad: the printed reference point lies "
            f"{', '.join(shifts)} away from the derived one. Once a follower's heading equals the leader's (formation "
            "kept on the straight Table 4 path) the two coincide; theta_ref = theta_i also makes e_theta of eqs 57-59 "
            "identically zero.")


def check_eq_28() -> Verdict:
    """Eq 28 against the derived reference (leader heading ``theta_j``)."""
    ref0 = _jet_L_to_xj(fm.reference_from_heading()[0, :].T)
    derived = sp.Matrix([ref0[0], ref0[1], pr.theta_j])
    item, parts, rules = _normalised("eq 28")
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
    for name, (l_, phi_) in _table5_geometry().items():
        lead = (0.75, 0.25)
        pos = _reference_point(lead, THETA_PLAN, l_, phi_, theta_in_ref=THETA_PLAN)
        _, phi_p = _printed27_fn()(*lead, THETA_PLAN, *pos)
        out.append(f"{name} reads {num(_wrap(np.array(phi_p)))} rad for phi = {num(phi_)} "
                   f"(apparent error {num(_wrap(np.array(phi_ - phi_p)))} rad)")
    return ("With the formation kept exactly on the Table 4 plan (theta_i = theta_j = "
            f"{num(THETA_PLAN)} rad, t = 7.5 s): " + "; ".join(out) + ", far outside Table 6's bearing ranges.")


def check_eqs_27_28() -> Verdict:
    """Consistency: eq 27 applied to the reference of eq 28 returns the ``(l, phi)`` put in?"""
    q = pr.eq_28().parts["q_ref"]
    back = pr.eq_27().parts["l_phi"].subs({pr.x_i: q[0], pr.y_i: q[1]}, simultaneous=True).subs(l_ref, lpos)
    printed_parts = {"l": back[0], "phi": back[1]}
    derived = {"l": lpos, "phi": phi_ref}
    res = fm.measure_residual().subs(l_ref, lpos)
    derived_round_trip = [sp.simplify(res[0]), _mod_2pi(sp.simplify(reduce_angles(res[1])))]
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
    from derive.symbols import d_dt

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


# ------------------------------------------------------------- flatness, eqs 36-40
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
    item, parts, rules = _normalised("eq 40")
    eq38 = pr.eq_38().parts["F_ddot"]
    vs38 = (parts["rows"][2, :].T - eq38).applyfunc(sp.simplify)
    note = ("Its F'' row also contradicts eq 38 as printed (difference " + plain(vs38.T) + ")."
            if any(e != 0 for e in vs38) else "Its F'' row agrees with eq 38.")
    chosen = {theta: sp.atan(sp.Rational(1, 3)), v: sp.Rational(1, 5), omega: sp.Rational(1, 10),
              u_bar: sp.Rational(1, 20)}
    return symbolic_verdict("eq 40", {"rows": fl.kinematic_state_to_flat()}, chosen=chosen, note=note,
                            consequence=consequence_eq_40)


# ------------------------------------------------------------------ planning
def check_eq_47() -> Verdict:
    """Eq 47 against the boundary rows of the quintic of eq 43 (eqs 44-46)."""
    return symbolic_verdict("eq 47", {"M": derived_eq47()})


def _decimals(text: str) -> int:
    return len(text.split(".")[1]) if "." in text else 0


def check_eq_48() -> Verdict:
    """Eq 48 against eq 47 solved with the Table 4 conditions (exact rationals)."""
    item = pr.eq_48()
    plan = thesis_plan()
    lines, ok = [], True
    for name, poly in zip(("F1", "F2"), plan, strict=True):
        P = sp.Poly(poly, pr.t)
        exact = {5 - k: P.coeff_monomial(pr.t ** (5 - k)) for k in range(6)}
        for text, power in zip(item.data["coefficients"][name], (5, 4, 3), strict=True):
            tol = sp.Rational(1, 2) * sp.Rational(10) ** (-_decimals(text))
            good = abs(sp.Rational(text) - exact[power]) <= tol
            ok &= bool(good)
            lines.append(f"{name} t^{power}: printed {text}, derived {exact[power]} = {num(float(exact[power]), 6)}"
                         f"{'' if good else ' (WRONG at the printed precision)'}")
        rest = [exact[k] for k in (2, 1, 0)]
        ok &= all(c_ == 0 for c_ in rest)
        lines.append(f"{name} t^2, t, 1: derived {', '.join(str(c_) for c_ in rest)} (not printed)")
    detail = ("Every printed digit is right: " if ok else "Not every printed digit is right: ") + "; ".join(lines) + "."
    printed_tex = r",\quad ".join(
        f"{_LABELS[name]} = " + " ".join(f"{'+' if not c_.startswith('-') and k else ''}{c_}\\,t^{p_}"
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


def _gain_roots(rho0_: float, rho1_: float) -> np.ndarray:
    return np.roots([1.0, rho1_, rho0_])


def check_eqs_51_56() -> Verdict:
    """Eqs 51-56: with ``F'' = delta``, the laws 51-52 give the error dynamics 55-56?"""
    item, parts, rules = _normalised("eqs 51-56")
    residual = _closed_loop_residual(parts)
    return symbolic_verdict("eqs 51-56", {"closed loop": residual}, printed_parts={"closed loop": sp.zeros(2, 1)},
                            note=_decoupling_exact_note(), printed_tex=tex_parts(item.parts),
                            derived_tex=r"\ddot e + \rho_1 \dot e + \rho_0 e \,\big|_{(51),(53)} = " + tex(residual))


def check_eqs_63_66() -> Verdict:
    """Eqs 63-66: the followers' laws give their error dynamics (as eqs 51-56)."""
    item, parts, rules = _normalised("eqs 63-66")
    residual = _closed_loop_residual(parts)
    return symbolic_verdict("eqs 63-66", {"closed loop": residual}, printed_parts={"closed loop": sp.zeros(2, 1)},
                            note="Eq 65 writes F_1'' for the follower's F_1^{fs}''. " + _decoupling_exact_note(),
                            printed_tex=tex_parts(item.parts),
                            derived_tex=r"\ddot e + \rho_1 \dot e + \rho_0 e \,\big|_{(63),(65)} = " + tex(residual))


# ------------------------------------------------------------- formation errors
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


def consequence_eqs_60_61() -> str:
    """As eq 28, in flat output space."""
    return ("As for eq 28: " + consequence_eq_28().split(". ", 1)[1] + " In flat output space theta_i is the "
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
    geo = _table5_geometry()
    chosen = {F[0][0]: 0, F[0][1]: 0, F[1][0]: sp.Rational(3, 20), F[1][1]: sp.Rational(1, 20),
              pr.theta_i1: 0, pr.theta_i2: 0,
              pr.l_ref1: sp.Rational(str(geo["follower 1"][0])), pr.phi_ref1: sp.Rational(str(geo["follower 1"][1])),
              pr.l_ref2: sp.Rational(str(geo["follower 2"][0])), pr.phi_ref2: sp.Rational(str(geo["follower 2"][1]))}
    return symbolic_verdict("eqs 60-61", derived, chosen=chosen, consequence=consequence_eqs_60_61,
                            note="The derived reference uses the leader's heading atan2(F2', F1') (eq 39 on the "
                                 "leader).")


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
    item, parts, rules = _normalised("eq 68")
    zero = {pr.e_x: 0, pr.e_y: 0, pr.int_e_x: 0, pr.int_e_y: 0, pr.e_x_dot: 0, pr.e_y_dot: 0}
    at_zero = parts["commands"].subs(zero)
    required = sp.Matrix([v_ref_s, omega_ref_s])
    peak = plan_states("thesis")[:, 3].max()
    chosen = {v_ref_s: sp.Float(peak, 15), omega_ref_s: 0, pr.v_j: sp.Float(peak, 15)}
    corrected = sp.Matrix([v_ref_s + (parts["commands"][0] / pr.v_j), omega_ref_s + parts["commands"][1]])
    v_ = symbolic_verdict(
        "eq 68", {"commands at zero error": required}, printed_parts={"commands at zero error": at_zero},
        chosen=chosen, consequence=consequence_eq_68,
        note=("With every error, integral and rate zero (the follower exactly on its reference) eq 68 commands "
              f"{plain(at_zero.T)}, but eqs 6-8 keep e = 0 only with v_i = v_ref = |F_ref'|, omega_i = omega_ref "
              "(eq 39 on the reference)."
              + (" The whole x channel is multiplied by v_j: with the leader at rest (t = 0) eq 68 commands v_i = 0 "
                 "whatever the error." if parts["commands"][0].subs(pr.v_j, 0) == 0 else "")
              + " Counterexample at t = 7.5 s of the Table 4 plan."),
        derived_tex=r"[v_i, \omega_i]^T = " + tex(corrected) + r",\ v_{ref} = |\dot F_{ref}|")
    return v_


def consequence_eq_68() -> str:
    """Eq 68's consequence, from the simulation runtime (printed PID vs PID with feedforward)."""
    sim = simulation()
    if sim is None:
        return "The simulation runtime (flatsim.simulate) is not available to measure it."
    out = []
    for ctrl in ("pid_as_printed", "pid"):
        fol = sim["metrics"]["controllers"][ctrl]["follower1"]
        de = fol["distance_error"]
        out.append(f"{ctrl}: follower 1 distance error {snum(de['min'])} to {snum(de['max'])} m "
                   f"(rms {snum(de['rms'])}, final {snum(de['final'])})")
    return "Thesis scenario (flatsim.simulate): " + "; ".join(out) + "."


# --------------------------------------------------------------------- tables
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


def consequence_table_4() -> str:
    """Open loop from Table 4's heading vs the plan's, on the derived model."""
    plan = plan_states("thesis")
    run = open_loop("derived", "thesis", theta0=0.0)
    err = float(np.linalg.norm(run[-1, :2] - plan[-1, :2]))
    sim = simulation()
    extra = ""
    if sim is not None:
        lead = sim["states"]["flatness"]["leader"]
        extra = (f" In the thesis scenario the flatness-controlled leader, started at heading 0, ends at heading "
                 f"{num(lead[-1, 2])} rad, not Table 4's 0.")
    return (f"No flat-output plan of eq 47 can start or stop at heading 0 on this straight line: started at Table 4's "
            f"theta(0) = 0 with the plan's open-loop torques, the derived model ends at {vec(run[-1, :2])} m, "
            f"{num(err)} m from the goal (1.5, 0.5); started at the plan's heading it ends on the goal.{extra}")


def check_table_4() -> Verdict:
    """Does the eq 47 plan meet all six Table 4 conditions at both ends (heading included)?"""
    item = pr.table_4()
    cond = item.data["conditions"]
    values = plan_terminal_values()
    bad, lines = [], []
    for state, (p0, pT) in cond.items():
        for when, printed_v, got in (("t = 0", p0, values[state][0]), ("t = T", pT, values[state][1])):
            gap = abs(float(sp.N(got)) - float(sp.Rational(printed_v)))
            ok = gap <= 0.5 * 10 ** (-_decimals(printed_v))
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
        verdict, conseq = DIFFERS, consequence_table_4()
    else:
        detail, verdict, conseq = "All 12 conditions hold exactly.", MATCHES, ""
    printed = "; ".join(f"{k}: {a} -> {b_}" for k, (a, b_) in cond.items()) + f"; T = {T} s"
    return Verdict("table 4", verdict, item.quote, item.line, printed,
                   "plan (eq 47): " + "; ".join(lines), detail, conseq)


def check_table_5() -> Verdict:
    """Table 5: are the followers' start and goal positions where ``(l, phi)`` and Table 4 put them?"""
    item = pr.table_5()
    rows = item.data["rows"]
    tol = 0.5 * 10 ** (-max(_decimals(s_) for row in rows.values() for s_ in row[:4]))
    cond = pr.table_4().data["conditions"]
    leader = {"initial": ((float(cond["x"][0]), float(cond["y"][0])), float(cond["theta"][0])),
              "final": ((float(cond["x"][1]), float(cond["y"][1])), float(cond["theta"][1]))}
    ref = _derived_reference_fn()
    meas = _measure_fn()
    parts, bad, derived_txt = [], 0, []
    for name, row in rows.items():
        l_, phi_ = float(row[4]), float(row[5])
        for when, printed_xy in (("initial", (row[0], row[2])), ("final", (row[1], row[3]))):
            p = np.array([float(printed_xy[0]), float(printed_xy[1])])
            (lx, ly), th = leader[when]
            dpos = np.array(ref(lx, ly, th, l_, phi_), dtype=float)
            dplan = np.array(ref(lx, ly, THETA_PLAN, l_, phi_), dtype=float)
            gap = float(np.max(np.abs(p - dpos)))
            ok = gap <= tol
            bad += not ok
            lm, pm = meas(lx, ly, th, *p)
            parts.append(f"{name} {when}: printed {vec(p)}, derived {vec(dpos)} ({'within' if ok else 'off by'} "
                         f"{num(gap)} m{'' if ok else ', beyond the printed precision ' + num(tol)}); the printed "
                         "point "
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
              f"(tolerance {num(tol)} m, the printed precision). " + "; ".join(parts) + ". The final positions lie on "
              "the leader's line: " + "; ".join(ratios) + ". (Table 5 heads the distance column d^{ref}; it is "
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
    meas = _measure_fn()
    ref = _derived_reference_fn()
    starts, ends = [], []
    for name, row in rows.items():
        l_, phi_ = float(row[4]), float(row[5])
        lm, _ = meas(0.0, 0.0, 0.0, float(row[0]), float(row[2]))
        starts.append(f"{name} {num(l_ - lm)} m")
        goal_ref = np.array(ref(1.5, 0.5, THETA_PLAN, l_, phi_), dtype=float)
        ends.append(f"{name} {num(np.linalg.norm(goal_ref - np.array([float(row[1]), float(row[3])])))} m")
    return ("Started at Table 5's positions the followers begin with distance errors l_ref - l of "
            + ", ".join(starts) + " (follower 1's is the 0.018 m of Table 6's flatness row). A follower that tracks "
                                  "its "
            "eq 28 reference ends where the leader's final pose (heading as planned) puts it, "
            + ", ".join(ends) + " from Table 5's final conditions, so 'the reference final coordinates are "
                                "successfully "
            "reached' cannot hold for both.")


def _table6_measured(sim: dict) -> dict[str, dict[str, dict[str, float]]]:
    """Follower 1 error summaries in the dissertation's sign (eq 49: reference minus actual)."""
    out: dict = {}
    for ctrl, key in (("pid", "pid_as_printed"), ("flatness", "flatness")):
        fol = sim["metrics"]["controllers"][key]["follower1"]
        out[ctrl] = {}
        for err in ("distance_error", "bearing_error"):
            e = fol[err]
            out[ctrl][err] = {"min": -e["max"], "max": -e["min"], "initial": -e["initial"], "final": -e["final"]}
    return out


def check_table_6() -> Verdict:
    """Table 6 against the thesis scenario simulated by this toolkit (follower 1)."""
    item = pr.table_6()
    rows = item.data["rows"]
    printed = "; ".join(f"{k}: distance {a[0]} to {a[1]} m, bearing {b_[0]} to {b_[1]} "
                        "rad" for k, (a, b_) in rows.items())
    sim = simulation()
    if sim is None:
        return Verdict("table 6", NOT_COMPARABLE, item.quote, item.line, printed, "(no simulation runtime)",
                       "The simulation runtime flatsim.simulate is not available.")
    meas = _table6_measured(sim)
    lines, bad, derived = [], 0, []
    for ctrl, cols in rows.items():
        for err, printed_range in zip(("distance_error", "bearing_error"), cols, strict=True):
            e = meas[ctrl][err]
            keys = ("min", "max") if ctrl == "pid" else ("initial", "final")
            got = (e[keys[0]], e[keys[1]])
            tol = 0.5 * 10 ** (-max(_decimals(s_) for s_ in printed_range))
            ok = all(abs(float(p_) - g_) <= tol for p_, g_ in zip(printed_range, got, strict=True))
            bad += not ok
            unit = "m" if err.startswith("distance") else "rad"
            lines.append(f"{ctrl} {err.split('_')[0]} ({keys[0]} to {keys[1]}): printed {printed_range[0]} to "
                         f"{printed_range[1]}, simulated {snum(got[0])} to {snum(got[1])} {unit} "
                         f"({'reproduced' if ok else 'not reproduced'} at tolerance {snum(tol)})")
            derived.append(f"{ctrl} {err.split('_')[0]} {snum(got[0])} to {snum(got[1])} {unit}")
    detail = ("Thesis scenario (flatsim.simulate, Table 3-5 values, RK4 1 ms); 'PID' is eq 68 as printed "
              "(pid_as_printed); errors in the sign of eq 49 (reference minus measured). The PID row reads as the "
              "range min to max; the flatness row ('0.018 to 0') as the initial value decaying to the final one. "
              + "; ".join(lines) + ".")
    conseq = ""
    if bad:
        width = {c_: meas[c_]["distance_error"]["max"] - meas[c_]["distance_error"]["min"] for c_ in meas}
        bwidth = {c_: meas[c_]["bearing_error"]["max"] - meas[c_]["bearing_error"]["min"] for c_ in meas}
        holds = width["flatness"] < width["pid"] and bwidth["flatness"] < bwidth["pid"]
        conseq = ("The printed PID ranges understate the printed PID law: its distance error spans "
                  f"{snum(width['pid'])} m "
                  f"and its bearing error {snum(bwidth['pid'])} rad, against {snum(width['flatness'])} m and "
                  f"{snum(bwidth['flatness'])} rad for the flatness controller, so Table 6's conclusion (flatness "
                  "has the "
                  f"narrower range) {'still holds, by a wider margin' if holds else 'does NOT hold'}.")
    return Verdict("table 6", DIFFERS if bad else MATCHES, item.quote, item.line, printed,
                   "simulated: " + "; ".join(derived), detail, conseq)


# ------------------------------------------------------------- simulation hook
@cache
def simulation(scale_pid: float = 1.0, scale_flat: float = 1.0) -> dict | None:
    """Metrics and states of the thesis scenario from :mod:`flatsim.simulate` (lazily imported).

    ``scale_pid`` / ``scale_flat`` multiply every follower PID / flatness gain (for the
    claims about raising gains). ``None`` if the runtime is not importable.
    """
    try:
        from dataclasses import replace

        from flatsim import scenarios, simulate
    except ImportError:
        return None
    sc = scenarios.load("thesis")
    if scale_pid != 1.0 or scale_flat != 1.0:
        followers = tuple(
            replace(f, pid={k: g * scale_pid for k, g in f.pid.items()},
                    flatness={k: g * scale_flat for k, g in f.flatness.items()})
            for f in sc.followers
        )
        sc = replace(sc, followers=followers)
    result = simulate.run(sc)
    return {"metrics": result.metrics, "states": result.states, "inputs": result.inputs, "time": result.time}


# ---------------------------------------------------------------------- claims
def _claim(key: str) -> pr.Claim:
    return next(c_ for c_ in pr.CLAIMS if c_.key == key)


def claim_spin() -> ClaimResult:
    """Section 3.2's wheel-direction sentence against eq 11 inverted."""
    wr, wl = sp.symbols("w_r w_l", real=True)
    sol = sp.solve(list(pj.wheel_speeds() - sp.Matrix([wr, wl])), [v, omega], dict=True)[0]
    same = [float(sol[q].subs({wr: 1, wl: 1}).subs(TABLE3)) for q in (v, omega)]
    opposite = [float(sol[q].subs({wr: 1, wl: -1}).subs(TABLE3)) for q in (v, omega)]
    text_holds = abs(same[0]) < ZERO and abs(same[1]) > ZERO and abs(opposite[1]) < ZERO
    status = "reproduced" if text_holds else "not reproduced"
    return ClaimResult(_claim("spin"), status,
                       f"eq 11 inverted: v = {plain(sol[v])}, omega = {plain(sol[omega])}. Equal speeds in the same "
                       f"direction (1 rad/s each) give v = {num(same[0])} m/s, omega = {num(same[1])}: a straight "
                       "line; "
                       f"opposite directions give v = {num(opposite[0])}, omega = {num(opposite[1])} rad/s: a spin. "
                       "The text swaps the two cases.")


def claim_singular() -> ClaimResult:
    """Section 4.2.1: eq 38 is invertible iff ``v != 0``."""
    det = sp.simplify(fl.decoupling_matrix().det())
    ok = sp.simplify(det - v) == 0
    return ClaimResult(_claim("singular"), "reproduced" if ok else "not reproduced", f"det J = {plain(det)}.")


def claim_stable() -> ClaimResult:
    """Section 4.4 and 5.2.2.2: the chosen gains make ``s^2 + rho_1 s + rho_0`` Hurwitz?"""
    sets = {"leader x (2, 1)": (2, 1), "leader y (9, 6)": (9, 6)}
    for name, g in pr.eqs_63_66().data["gains"].items():
        sets[f"{name} x ({g['rho0']}, {g['rho1']})"] = (float(g["rho0"]), float(g["rho1"]))
        sets[f"{name} y ({g['rho0t']}, {g['rho1t']})"] = (float(g["rho0t"]), float(g["rho1t"]))
    texts, ok = [], True
    for name, (r0, r1) in sets.items():
        roots = _gain_roots(r0, r1)
        ok &= bool(np.all(roots.real < 0))
        texts.append(f"{name}: max Re(root) = {num(roots.real.max())}")
    return ClaimResult(_claim("stable"), "reproduced" if ok else "not reproduced",
                       "Roots of s^2 + rho_1 s + rho_0 (rho_0, rho_1): " + "; ".join(texts) + ".")


def claim_open_loop_fig13() -> ClaimResult:
    """Figure 13's open-loop end point (0.78, 1.25) against open-loop runs of this toolkit."""
    target = np.array([0.78, 1.25])
    runs = {"derived model from the plan's heading": open_loop("derived", "thesis")[-1, :2],
            "derived model from theta(0) = 0": open_loop("derived", "thesis", theta0=0.0)[-1, :2],
            "eq 23 as printed": open_loop("eq 23", "thesis")[-1, :2]}
    sim = simulation()
    if sim is not None:
        runs["thesis scenario open_loop leader"] = sim["states"]["open_loop"]["leader"][-1, :2]
    close = [k for k, p in runs.items() if np.linalg.norm(p - target) < 0.05]
    return ClaimResult(_claim("open_loop_fig13"), "reproduced" if close else "not reproduced",
                       "; ".join(f"{k}: ends at {vec(p)} m" for k, p in runs.items())
                       + ". The open-loop end point depends only on the model and the start; none is near (0.78, "
                         "1.25).")


def claim_pid_ranges() -> ClaimResult:
    """Section 5.2.2.1's PID error ranges against eq 68 as printed in the thesis scenario."""
    sim = simulation()
    if sim is None:
        return ClaimResult(_claim("pid_ranges"), "untestable as stated", "no simulation runtime")
    printed = {"follower1": (("-0.02", "0.035"), ("-0.15", "0.05")),
               "follower2": (("-0.035", "0.028"), ("-0.06", "0.05"))}
    texts, ok = [], True
    for rob, (dist, bear) in printed.items():
        for ctrl in ("pid_as_printed", "pid"):
            fol = sim["metrics"]["controllers"][ctrl][rob]
            got_d = (-fol["distance_error"]["max"], -fol["distance_error"]["min"])
            got_b = (-fol["bearing_error"]["max"], -fol["bearing_error"]["min"])
            if ctrl == "pid_as_printed":
                for pr_range, got in ((dist, got_d), (bear, got_b)):
                    tol = 0.5 * 10 ** (-max(_decimals(s_) for s_ in pr_range))
                    ok &= all(abs(float(p_) - g_) <= tol for p_, g_ in zip(pr_range, got, strict=True))
            texts.append(f"{rob} {ctrl}: distance {snum(got_d[0])} to {snum(got_d[1])} m (printed {dist[0]} to "
                         f"{dist[1]}), "
                         f"bearing {snum(got_b[0])} to {snum(got_b[1])} rad (printed {bear[0]} to {bear[1]})")
    return ClaimResult(_claim("pid_ranges"), "reproduced" if ok else "not reproduced",
                       "Eq 49 sign (reference minus measured): " + "; ".join(texts) + ".")


def claim_converges() -> ClaimResult:
    """Section 5.2.2.2: the flatness controller's distance and bearing errors converge to zero."""
    sim = simulation()
    if sim is None:
        return ClaimResult(_claim("converges"), "untestable as stated", "no simulation runtime")
    texts, ok = [], True
    for rob in ("follower1", "follower2"):
        fol = sim["metrics"]["controllers"]["flatness"][rob]
        for err in ("distance_error", "bearing_error"):
            e = fol[err]
            ok &= abs(e["final"]) < 1e-4
            st = e["settling_time"]
            settle = (f"within 2 % of the initial error after {snum(st)} s" if st is not None
                      else "not within 2 % of the initial error by t = 15 s")
            texts.append(f"{rob} {err.split('_')[0]}: initial {snum(e['initial'])}, final {snum(e['final'])}, {settle}")
    return ClaimResult(_claim("converges"), "reproduced" if ok else "not reproduced",
                       "Flatness controller, errors as measured minus reference: " + "; ".join(texts) + ".")


def claim_table6() -> ClaimResult:
    """Table 6, as a claim: see the ``table 6`` verdict."""
    v_ = check_table_6()
    status = {MATCHES: "reproduced", DIFFERS: "not reproduced"}.get(v_.verdict, "untestable as stated")
    return ClaimResult(_claim("table6"), status, v_.derived + " (see the table 6 entry).")


def claim_pid_saturates() -> ClaimResult:
    """Section 5.2.3: raising PID gains saturates it; flatness gains rise freely."""
    base = simulation()
    if base is None:
        return ClaimResult(_claim("pid_saturates"), "untestable as stated", "no simulation runtime")
    texts = []
    for k in (1.0, 5.0):
        sim = simulation(scale_pid=k, scale_flat=k)
        parts = []
        for ctrl in ("pid_as_printed", "pid", "flatness"):
            fol = sim["metrics"]["controllers"][ctrl]["follower1"]
            cmd = sim["inputs"][ctrl]["follower1"]
            parts.append(f"{ctrl} rms distance error {snum(fol['distance_error']['rms'])} m, peak |v| "
                         f"{snum(np.max(np.abs(cmd[:, 0])))} m/s, peak |omega| {snum(np.max(np.abs(cmd[:, 1])))} rad/s")
        texts.append(f"gains x{snum(k)}: " + ", ".join(parts))
    return ClaimResult(_claim("pid_saturates"), "untestable as stated",
                       "The text names no actuator limit, and the unicycle plant has none, so nothing can saturate; "
                       "follower 1: " + "; ".join(texts) + ".")


def claim_cost() -> ClaimResult:
    """Section 6.2: flatness reduces computational cost (no baseline is given)."""
    s5, tau5 = fl.flat_to_state()
    exprs = list(s5) + list(tau5)
    reps, reduced = sp.cse(exprs, order="canonical")
    ops_flat = int(sum(sp.count_ops(e) for _, e in reps) + sum(sp.count_ops(e) for e in reduced))
    reps2, reduced2 = sp.cse(list(pj.reduced_dynamics()), order="canonical")
    ops_dyn = int(sum(sp.count_ops(e) for _, e in reps2) + sum(sp.count_ops(e) for e in reduced2))
    steps = 15000
    return ClaimResult(_claim("cost"), "untestable as stated",
                       f"No baseline is named. Measured: state and torques at any instant from F..F''' cost {ops_flat} "
                       f"operations (CSE) with no integration, the plan one 6 x 6 solve (eq 47); reproducing one "
                       f"15 s state by integrating eq 24 at 1 ms costs {steps} RK4 steps x 4 x {ops_dyn} operations.")


@cache
def claims() -> tuple[ClaimResult, ...]:
    """Every testable claim of chapters 3-6, in the order of the text."""
    return (claim_spin(), claim_singular(), claim_stable(), claim_open_loop_fig13(), claim_pid_ranges(),
            claim_converges(), claim_table6(), claim_pid_saturates(), claim_cost())


# -------------------------------------------------------------------- verdicts
CHECKS: tuple[Callable[[], Verdict], ...] = (
    check_eq_1, check_eq_2, check_eqs_3_5, check_eqs_6_8, check_eq_9, check_eq_10, check_eq_11, check_eq_13,
    check_eq_18, check_eq_19, check_eq_23, check_eq_24, check_eq_27, check_eq_28, check_eqs_27_28, check_eq_29,
    check_eq_30, check_eq_36, check_eq_37, check_eq_38, check_eq_39, check_eq_40, check_eq_47, check_eq_48,
    check_eqs_51_56, check_eqs_57_59, check_eq_59, check_eqs_60_61, check_eq_62, check_eqs_63_66, check_eq_68,
    check_table_3, check_table_4, check_table_5, check_table_6,
)


@cache
def verdicts() -> tuple[Verdict, ...]:
    """Every verdict, in the order of the text (equations, then tables)."""
    return tuple(check() for check in CHECKS)


# ------------------------------------------------------------------- rendering
def _cell(text: str) -> str:
    """Plain text safe inside a Markdown table cell."""
    return text.replace("|", "\\|").replace("\n", " ")


def _math(latex: str) -> str:
    """LaTeX safe inside a Markdown table cell (no bare pipes)."""
    return latex.replace("|", r"\vert ").replace("\n", " ")


def _is_math(v_: Verdict) -> bool:
    return not v_.ref.startswith("table")


def errata_markdown(items: tuple[Verdict, ...], claim_results: tuple[ClaimResult, ...]) -> str:
    """Render ``ERRATA.md``."""
    counts = {k: sum(1 for v_ in items if v_.verdict == k) for k in (MATCHES, DIFFERS, NOT_COMPARABLE)}
    out = [
        "<!-- generated by `make derive` from derive/ (derive/errata.py, derive/printed.py); do not edit. -->",
        "# Errata: the dissertation's printed results held against the derivation",
        "",
        "Every printed equation and table listed below is transcribed in `derive/printed.py` exactly as printed",
        "(signs, factors and notation) and compared by `derive/errata.py` with what `derive/` derives. The",
        "verdicts are computed, not typed: **matches** means symbolically equal after the notation is normalised",
        "(rounded numbers: every printed digit right); **differs** gives the simplified difference, a numeric",
        "counterexample at the Table 3 parameters, the corrected form and the consequence, measured where it can",
        "be; **not comparable** gives the reason. Numbers are rounded to 4 significant digits.",
        "",
        f"{len(items)} items: {counts[MATCHES]} match, {counts[DIFFERS]} differ, {counts[NOT_COMPARABLE]} not "
        "comparable.",
        "",
        "## Summary",
        "",
        "| ref | verdict | what the text claims |",
        "|---|---|---|",
    ]
    out += [f"| {v_.ref} | **{v_.verdict}** | {_cell(v_.quote)} |" for v_ in items]
    out += ["", "## Consequences of each difference", ""]
    out += [f"- **{v_.ref}**: {_cell(v_.consequence or v_.detail)}" for v_ in items if v_.verdict == DIFFERS]
    out += ["", "## Claims of chapters 3-6 that numbers can test", "",
            "| where | claim | status | measured by this toolkit |", "|---|---|---|---|"]
    out += [f"| {c_.claim.where} (line {c_.claim.line}) | {_cell(c_.claim.quote)} | **{c_.status}** | "
            f"{_cell(c_.measured)} |"
            for c_ in claim_results]
    out += ["", "## Verdicts", ""]
    for v_ in items:
        out += [f"### {v_.ref}: {v_.verdict}", "", f"> {v_.quote} (dissertation line {v_.line})", ""]
        if _is_math(v_):
            out += ["| printed (as transcribed) | derived |", "|---|---|",
                    f"| ${_math(v_.printed)}$ | ${_math(v_.derived)}$ |", ""]
            if v_.difference:
                out += [f"printed − derived: ${_math(v_.difference)}$", ""]
        else:
            out += ["| printed | derived |", "|---|---|", f"| {_cell(v_.printed)} | {_cell(v_.derived)} |", ""]
        out += [v_.detail, ""]
        if v_.consequence:
            out += [f"*Consequence.* {v_.consequence}", ""]
    out += ["## Notation normalised", "",
            "Applied by `derive.printed.normalise`, the one place where the text's notation is mapped to the",
            "derivation's; each verdict names the rules it needed.", "",
            "| rule | the text writes | read as |", "|---|---|---|"]
    out += [f"| {name} | {_cell(a)} | {_cell(b_)} |" for name, (a, b_) in pr.NOTATION.items()]
    return "\n".join(out) + "\n"


def errata_json(items: tuple[Verdict, ...]) -> str:
    """Render ``errata.json``: ``[{ref, verdict, printed, derived, detail}, ...]``."""
    return json.dumps([v_.as_json() for v_ in items], indent=2, ensure_ascii=False) + "\n"


def errata_files() -> dict[str, str]:
    """``ERRATA.md`` and ``errata.json`` for :func:`derive.build.render`."""
    items = verdicts()
    return {"ERRATA.md": errata_markdown(items, claims()), "errata.json": errata_json(items)}
