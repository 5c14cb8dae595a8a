"""Operation counts of emitted code, SymForce-style: after common-subexpression elimination.

Counted on the SymPy trees that are printed (every CSE assignment and every output once):

- additions: ``k - 1`` per sum of ``k`` terms (a subtraction is an addition);
- multiplications: ``k - 1`` per product of ``k`` numerator factors, the same for the
  denominator, a numeric coefficient other than ``+-1`` counts as a factor, and an integer
  power ``x^k`` as ``k - 1`` multiplications;
- divisions: one per product (or power) with a denominator;
- function calls: ``sin``, ``cos``, ``atan2``, ``sqrt`` (half-integer powers), other
  non-integer powers and any other function, by name.

A negation is free (folded into the surrounding addition).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass

import sympy as sp


@dataclass(frozen=True)
class OpCount:
    """Operations of one emitted function."""

    additions: int
    multiplications: int
    divisions: int
    calls: tuple[tuple[str, int], ...]

    @property
    def total(self) -> int:
        return self.additions + self.multiplications + self.divisions + sum(k for _, k in self.calls)

    def text(self) -> str:
        """``"12 additions, 20 multiplications, 2 divisions, 3 function calls (cos 1, sin 1, sqrt 1)"``."""
        calls = sum(k for _, k in self.calls)
        names = ", ".join(f"{name} {k}" for name, k in self.calls)
        return (f"{self.additions} additions, {self.multiplications} multiplications, {self.divisions} divisions, "
                f"{calls} function calls" + (f" ({names})" if names else ""))


def _power_ops(exp: sp.Expr, tally: Counter) -> None:
    """Multiplications or calls of ``base ** |exp|`` (the sign is the caller's division)."""
    e = abs(exp)
    if e.is_Integer:
        tally["mul"] += int(e) - 1
    elif e.is_Rational and e.q == 2:
        tally["call:sqrt"] += 1
        tally["mul"] += int(e.p // 2)  # x^(k + 1/2) = x^k * sqrt(x)
    else:
        tally["call:pow"] += 1


def _walk(expr: sp.Expr, tally: Counter) -> None:
    if expr.is_Atom:
        return
    if isinstance(expr, sp.Add):
        tally["add"] += len(expr.args) - 1
        for a in expr.args:
            _walk(a, tally)
        return
    if isinstance(expr, sp.Mul):
        coeff, factors = expr.as_coeff_mul()
        num = [f for f in factors if not (f.is_Pow and f.exp.is_negative)]
        den = [f for f in factors if f.is_Pow and f.exp.is_negative]
        n_num = len(num) + (abs(coeff) != 1)
        tally["mul"] += max(n_num - 1, 0) + max(len(den) - 1, 0)
        tally["div"] += bool(den)
        for f in num:
            _walk(f, tally)
        for f in den:
            _power_ops(f.exp, tally)
            _walk(f.base, tally)
        return
    if isinstance(expr, sp.Pow):
        if expr.exp.is_negative:
            tally["div"] += 1
        _power_ops(expr.exp, tally)
        _walk(expr.base, tally)
        return
    tally[f"call:{type(expr).__name__.lower()}"] += 1
    for a in expr.args:
        _walk(a, tally)


def count(exprs: Iterable[sp.Expr]) -> OpCount:
    """Operations to evaluate ``exprs`` once each (a CSE list and its outputs)."""
    tally: Counter = Counter()
    for e in exprs:
        _walk(sp.sympify(e), tally)
    calls = tuple(sorted((k.split(":", 1)[1], v) for k, v in tally.items() if k.startswith("call:") and v))
    return OpCount(tally["add"], tally["mul"], tally["div"], calls)
