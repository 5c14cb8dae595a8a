"""The comparison engine: printed against derived, symbolically, confirmed numerically."""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from derive import printed as pr
from derive.errata.latex import plain
from derive.errata.numbers import ZERO, num, vec
from derive.symbols import (
    PARAMS,
    omega,
    omega_dot,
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

#: Table 3, as printed, as exact numbers for substitution
TABLE3 = {
    sym: sp.Rational(pr.table_3().data[name]) for sym, name in zip(PARAMS, ("m", "I", "b", "d", "r"), strict=True)
}
PARAM_VALUES = np.array([float(TABLE3[s]) for s in PARAMS])


def as_matrix(obj) -> sp.Matrix:
    if isinstance(obj, sp.MatrixBase):
        return sp.Matrix(obj)
    return sp.Matrix([obj])


def _symbols_of(*objs) -> list[sp.Symbol]:
    syms: set[sp.Symbol] = set()
    for o in objs:
        syms |= as_matrix(o).free_symbols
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
    M = as_matrix(obj).xreplace(pt).evalf(30)
    left = M.free_symbols
    if left:
        raise ValueError(f"evaluate: no value for {sorted(str(s_) for s_ in left)}")
    return np.array(M.tolist(), dtype=complex).real.astype(float)


def wrap(a: np.ndarray) -> np.ndarray:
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


def mod_2pi(expr: sp.Expr) -> sp.Expr:
    """``expr`` with its constant term reduced to ``[-pi, pi)``."""
    expr = sp.expand(expr)
    if not expr.free_symbols:
        return expr - 2 * sp.pi * sp.floor((expr + sp.pi) / (2 * sp.pi))
    const, rest = expr.as_independent(*expr.free_symbols, as_Add=True)
    return rest + const - 2 * sp.pi * sp.floor((const + sp.pi) / (2 * sp.pi))


def difference(P: Any, D: Any, angle: bool = False) -> sp.Matrix:
    """``simplify(P - D)`` elementwise; for angles reduced modulo ``2 pi``."""
    Pm, Dm = as_matrix(P), as_matrix(D)
    if Pm.shape != Dm.shape:
        raise ValueError(f"difference: shapes {Pm.shape} and {Dm.shape}")
    if angle:
        return (Pm - Dm).applyfunc(lambda e: mod_2pi(sp.simplify(reduce_angles(e))))
    return (Pm - Dm).applyfunc(sp.simplify)


def _numeric_gap(P, D, pt, angle: bool) -> float:
    gap = evaluate(P, pt) - evaluate(D, pt)
    if angle:
        gap = wrap(gap)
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
            pv = {k: wrap(evaluate(printed[k], pt)) if k in angles else evaluate(printed[k], pt) for k in derived}
            dv = {k: wrap(evaluate(derived[k], pt)) if k in angles else evaluate(derived[k], pt) for k in derived}
            return Comparison(False, diffs, pt, pv, dv)
    raise RuntimeError("compare: symbolic difference nonzero but no numeric counterexample found")


def describe_point(pt: dict, only: set | None = None) -> str:
    """``name=value`` for the non-parameter symbols of a counterexample point."""
    keys = sorted((k for k in pt if k not in TABLE3 and (only is None or k in only)), key=lambda s_: s_.name)
    return ", ".join(f"{k.name}={num(float(sp.N(pt[k])))}" for k in keys)


def differing(cmp: Comparison) -> list[str]:
    return [k for k, dm in cmp.differences.items() if not all(e == 0 for e in dm)]


def standard_detail(cmp: Comparison, names: dict[str, str] | None = None) -> str:
    """Simplified difference and counterexample sentence for a ``differs`` comparison."""
    parts = []
    syms = set()
    for k in differing(cmp):
        parts.append(f"{names.get(k, k) if names else k}: printed - derived = {plain(cmp.differences[k])}")
        syms |= as_matrix(cmp.differences[k]).free_symbols
    where = describe_point(cmp.point, syms)
    values = "; ".join(
        f"{names.get(k, k) if names else k} printed {vec(cmp.printed_values[k])} vs derived "
        f"{vec(cmp.derived_values[k])}"
        for k in differing(cmp)
    )
    return (f"{'; '.join(parts)}. Counterexample at Table 3 parameters"
            f"{' and ' + where if where else ''}: {values}.")
