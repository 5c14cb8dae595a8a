"""The plans the errata evaluate: Table 4's (eq 47) and a turning one, as exact SymPy expressions.

Only evaluated here (no integration): the open-loop runs under these plans are the review
stage's (``review/``).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from typing import Any

import numpy as np
import sympy as sp

from derive import printed as pr

#: the plans evaluated on a grid of this step over this duration
DT, DURATION = 0.01, 15.0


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


PLANS = {"thesis": lambda: thesis_plan(), "turning": lambda: turning_plan()}


@cache
def plan_states(plan_name: str) -> np.ndarray:
    """The plan's own state ``[x, y, theta, v, omega]`` every ``DT`` from 0 to ``DURATION``, ``(n + 1, 5)``."""
    n = int(round(DURATION / DT))
    tt = np.arange(2 * n + 1) * (DT / 2)
    return plan_signals(PLANS[plan_name]())(tt)[0][::2]
