"""Truncated power series, and CasADi expression graphs evaluated on them.

The arithmetic behind the exact one-sided limits at rest of :mod:`flatsim.planning.models`
(see its module text): a :class:`Series` is ``u^val (c_0 + c_1 u + ...)`` truncated to a
fixed number of terms, with ``+ - * /``, integer and fractional powers, ``sqrt``, ``atan``,
``atan2``, ``|.|``, ``sin``, ``cos``, ``tan``; :func:`series_eval` runs a CasADi Function's
instruction list on series inputs, and :func:`series_limit` is a series' value at ``u = 0+``.
An operation outside that list, or a limit that is not a power series, raises
:class:`NoSeries` (the caller falls back to Richardson extrapolation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flatsim.planning._common import FloatArray
from flatsim.planning.trajectory import REST_TOL


class NoSeries(Exception):
    """The map has no limit the series arithmetic gives (an operation it lacks, a fractional power)."""


@dataclass(frozen=True)
class Series:
    """``sum_i c[i] u^(val + i)``, known to ``len(c)`` terms (``c`` empty: identically zero).

    ``mag[i]`` bounds the terms that formed ``c[i]`` (``|.|`` arithmetic through sums and
    products): a sum's leading coefficient at most ``REST_TOL * mag`` is a cancellation, zero.
    """

    val: int
    c: FloatArray
    mag: FloatArray

    @property
    def zero(self) -> bool:
        return not len(self.c)


_ZERO = Series(0, np.zeros(0), np.zeros(0))


def exact(val: int, c: FloatArray) -> Series:
    """A series whose coefficients carry no cancellation (``mag = |c|``), exact zeros stripped."""
    return _stripped(val, c, np.abs(c))


def _stripped(val: int, c: FloatArray, mag: FloatArray) -> Series:
    big = np.flatnonzero(np.abs(c) > REST_TOL * mag)
    return Series(val + int(big[0]), c[big[0]:], mag[big[0]:]) if len(big) else _ZERO


def const(value: float, terms: int) -> Series:
    return exact(0, np.concatenate([[value], np.zeros(terms - 1)]))


def _add(a: Series, b: Series, sign: float = 1.0) -> Series:
    if b.zero:
        return a
    if a.zero:
        return Series(b.val, sign * b.c, b.mag)
    v = min(a.val, b.val)
    n = min(a.val + len(a.c), b.val + len(b.c)) - v
    out, mag = np.zeros(n), np.zeros(n)
    for s, w in ((a, 1.0), (b, sign)):
        k = s.val - v
        if k < n:
            out[k:] += w * s.c[:n - k]
            mag[k:] += s.mag[:n - k]
    return _stripped(v, out, mag)


def _mul(a: Series, b: Series) -> Series:
    if a.zero or b.zero:
        return _ZERO
    n = min(len(a.c), len(b.c))
    return Series(a.val + b.val, np.convolve(a.c[:n], b.c[:n])[:n], np.convolve(a.mag[:n], b.mag[:n])[:n])


def _div(a: Series, b: Series) -> Series:
    if b.zero:
        raise NoSeries("division by zero")
    b = exact(b.val, b.c)  # an exact zero leading (an angle of 0) is no pole
    if a.zero:
        return _ZERO
    n = min(len(a.c), len(b.c))
    q = np.zeros(n)
    for k in range(n):  # b0 q_k = a_k - sum_{j=1..k} b_j q_(k-j)
        q[k] = (a.c[k] - float(b.c[1:k + 1] @ q[k - 1::-1])) / b.c[0] if k else a.c[0] / b.c[0]
    return Series(a.val - b.val, q, np.abs(q))


def _pow(a: Series, p: float) -> Series:
    """``a^p``: ``k c0 w_k = sum_j ((p + 1) j - k) c_j w_(k-j)`` (the series of ``(1 + x)^p``)."""
    if a.zero:
        if p > 0:
            return _ZERO
        raise NoSeries("a non-positive power of zero")
    val = a.val * p
    if val != round(val) or (a.c[0] < 0 and p != round(p)):
        raise NoSeries("a fractional power at rest")
    c, n = a.c, len(a.c)
    w = np.zeros(n)
    w[0] = c[0] ** p
    for k in range(1, n):
        j = np.arange(1, k + 1)
        w[k] = float(np.sum(((p + 1) * j - k) * c[1:k + 1] * w[k - j])) / (k * c[0])
    return Series(round(val), w, np.abs(w))


def _taylor(a: Series, n: int) -> FloatArray:
    """Coefficients of ``u^0 .. u^(n-1)`` of a series with ``val >= 0`` known that far."""
    out = np.zeros(n)
    if not a.zero:
        if a.val < 0 or a.val + len(a.c) < n:
            raise NoSeries("a series too short or with a pole")
        out[a.val:] = a.c[:n - a.val]
    return out


def _integrated(w0: float, rate: FloatArray) -> Series:
    """The series with constant ``w0`` and derivative ``rate`` (Taylor coefficients)."""
    w = np.concatenate([[w0], rate / np.arange(1, len(rate) + 1)])
    return Series(0, w, np.abs(w))


def _d(c: FloatArray) -> FloatArray:
    return c[1:] * np.arange(1, len(c))


def _atan2(y: Series, x: Series) -> Series:
    """``atan2(y, x)`` for ``u > 0``: the angle of the leading terms, rate ``(x y' - y x') / (x^2 + y^2)``."""
    if y.zero and x.zero:
        raise NoSeries("atan2(0, 0): the direction is undetermined")
    v = min(s.val for s in (y, x) if not s.zero)
    n = min(s.val + len(s.c) for s in (y, x) if not s.zero) - v
    Y, X = (_taylor(Series(s.val - v, s.c, s.mag), n) for s in (y, x))
    w0 = math.atan2(Y[0], X[0])
    if n < 2:
        return Series(0, np.array([w0]), np.array([abs(w0)]))
    num = np.convolve(X, _d(Y))[:n - 1] - np.convolve(Y, _d(X))[:n - 1]
    den = np.convolve(X, X)[:n - 1] + np.convolve(Y, Y)[:n - 1]
    rate = _div(Series(0, num, np.abs(num)), Series(0, den, den))
    return _integrated(w0, _taylor(rate, n - 1))


def _atan(a: Series) -> Series:
    if a.zero:
        return _ZERO
    if a.val < 0:  # atan(a) = sign(a) pi/2 - atan(1/a)
        return _add(const(math.copysign(math.pi / 2, a.c[0]), len(a.c)), _atan(_div(const(1.0, len(a.c)), a)), -1)
    n = a.val + len(a.c)
    A = _taylor(a, n)
    den = 1 + np.convolve(A, A)[:n - 1]
    rate = _div(Series(0, _d(A), np.abs(_d(A))), Series(0, den, np.abs(den)))
    return _integrated(math.atan(A[0]), _taylor(rate, n - 1))


def _sin_cos(a: Series) -> tuple[Series, Series]:
    """``sin a, cos a`` (``val >= 0``): ``s' = c a'``, ``c' = -s a'``, coefficient by coefficient."""
    if a.val < 0:
        raise NoSeries("sin/cos of an unbounded argument")
    n = a.val + len(a.c)
    A = _taylor(a, n)
    dA = _d(A)
    s, c = np.zeros(n), np.zeros(n)
    s[0], c[0] = math.sin(A[0]), math.cos(A[0])
    for k in range(1, n):
        s[k] = float(dA[:k] @ c[k - 1::-1]) / k
        c[k] = -float(dA[:k] @ s[k - 1::-1]) / k
    return exact(0, s), exact(0, c)


def _fabs(a: Series) -> Series:
    lead = np.flatnonzero(a.c)
    return a if not len(lead) or a.c[lead[0]] > 0 else Series(a.val, -a.c, a.mag)


def _unary(op: int, a: Series, terms: int) -> Series:
    import casadi as ca

    if op == ca.OP_NEG:
        return Series(a.val, -a.c, a.mag)
    if op == ca.OP_TWICE:
        return Series(a.val, 2 * a.c, 2 * a.mag)
    if op == ca.OP_SQ:
        return _mul(a, a)
    if op == ca.OP_INV:
        return _div(const(1.0, terms), a)
    if op == ca.OP_SQRT:
        return _pow(a, 0.5)
    if op == ca.OP_FABS:
        return _fabs(a)
    if op == ca.OP_ATAN:
        return _atan(a)
    if op in (ca.OP_SIN, ca.OP_COS, ca.OP_TAN):
        s, c = _sin_cos(a)
        return s if op == ca.OP_SIN else c if op == ca.OP_COS else _div(s, c)
    raise NoSeries(f"CasADi operation {op}")


def _binary(op: int, a: Series, b: Series) -> Series:
    import casadi as ca

    if op == ca.OP_ADD:
        return _add(a, b)
    if op == ca.OP_SUB:
        return _add(a, b, -1.0)
    if op == ca.OP_MUL:
        return _mul(a, b)
    if op == ca.OP_DIV:
        return _div(a, b)
    if op == ca.OP_ATAN2:
        return _atan2(a, b)
    if op in (ca.OP_CONSTPOW, ca.OP_POW):
        if b.zero:
            return const(1.0, max(len(a.c), 1))
        if b.val != 0 or np.any(b.c[1:]):
            raise NoSeries("a power with a varying exponent")
        return _pow(a, float(b.c[0]))
    raise NoSeries(f"CasADi operation {op}")


def series_eval(fn: Any, inputs: list[list[Series]], terms: int) -> list[list[Series]]:
    """Evaluate the SX ``casadi.Function`` ``fn`` instruction by instruction on series inputs
    (one list of series per input, in CasADi's column-major nonzero order)."""
    import casadi as ca

    if not fn.is_a("SXFunction"):
        raise NoSeries("not an SX function")
    work: dict[int, Series] = {}
    out = [[_ZERO] * fn.nnz_out(i) for i in range(fn.n_out())]
    for k in range(fn.n_instructions()):
        op, args, res = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            work[res[0]] = inputs[args[0]][args[1]]
        elif op == ca.OP_OUTPUT:
            out[res[0]][res[1]] = work[args[0]]
        elif op == ca.OP_CONST:
            work[res[0]] = const(float(fn.instruction_constant(k)), terms)
        elif len(args) == 1:
            work[res[0]] = _unary(op, work[args[0]], terms)
        else:
            work[res[0]] = _binary(op, work[args[0]], work[args[1]])
    return out


def series_limit(s: Series) -> float:
    """The value at ``u -> 0+``: 0 above order 0, the constant term, or an infinity of its sign."""
    if s.zero or s.val > 0:
        return 0.0
    return float(s.c[0]) if s.val == 0 else math.copysign(math.inf, float(s.c[0]))
