"""Classical fixed-step Runge-Kutta 4: the one implementation used everywhere.

- :func:`rk4_stages`: one step of ``x' = f(x, s)`` whose right-hand side takes a *stage
  input* ``s`` (the reference, disturbances, ... at ``t``, ``t + h/2``, ``t + h``); the
  team simulation, the torque-level runs and the review stage use it.
- :func:`rk4_step` / :func:`rk4`: the same for ``x' = f(t, x)``.
- :func:`casadi_rk4_step` and :func:`casadi_blocks`: the same step as a CasADi Function,
  and ``mapaccum`` blocks of it (``m`` steps per call), for the compiled backend.

Why fixed-step RK4: runs are bit-reproducible and directly comparable between
controllers and backends; step-size convergence is checked by the callers, not assumed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeAlias, TypeVar

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    import casadi as ca

    from flatsim.model import FloatArray

#: ``f(t, x) -> x'``
Rate: TypeAlias = "Callable[[float, FloatArray], FloatArray]"
#: what a stage right-hand side returns: the rate, or a tuple whose first element is the rate
StageOutput: TypeAlias = "FloatArray | tuple[Any, ...]"
S = TypeVar("S")


def rk4_stages(f: Callable[[FloatArray, S], StageOutput], x: FloatArray, h: float, s0: S, s_half: S, s1: S
               ) -> tuple[FloatArray, StageOutput]:
    """One classical RK4 step of ``x' = f(x, s)`` with stage inputs ``s0, s_half, s1``.

    ``f`` returns the rate, or a tuple whose first element is the rate (the rest, e.g.
    recorded auxiliary outputs, is passed through from the first stage).

    Returns
    -------
    x_next : ndarray
        ``x + h/6 (k1 + 2 k2 + 2 k3 + k4)``.
    first : Any
        ``f(x, s0)`` as returned (so a caller records the stage-1 outputs at ``t``).
    """

    def rate(y: FloatArray, s: S) -> FloatArray:
        out = f(y, s)
        r: FloatArray = out[0] if isinstance(out, tuple) else out
        return r

    first = f(x, s0)
    k1: FloatArray = first[0] if isinstance(first, tuple) else first
    k2 = rate(x + h / 2 * k1, s_half)
    k3 = rate(x + h / 2 * k2, s_half)
    k4 = rate(x + h * k3, s1)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), first


def rk4_step(f: Rate, t: float, x: FloatArray, h: float) -> FloatArray:
    """One classical RK4 step of ``x' = f(t, x)`` (any array shape)."""
    return rk4_stages(lambda y, s: f(s, y), x, h, t, t + h / 2, t + h)[0]


def rk4(f: Rate, x0: FloatArray, times: npt.ArrayLike) -> FloatArray:
    """Integrate ``x' = f(t, x)`` from ``x0`` at ``times[0]``; returns ``(len(times), *x0.shape)``."""
    t = np.asarray(times, dtype=float)
    out = np.empty((len(t), *np.shape(x0)))
    out[0] = x0
    for k in range(len(t) - 1):
        out[k + 1] = rk4_step(f, t[k], out[k], t[k + 1] - t[k])
    return out


def casadi_rk4_step(f: ca.Function, h: float) -> ca.Function:
    """One RK4 step of the CasADi rate ``f(X, *inputs) -> (X', aux)`` as a Function.

    Its arguments are ``X`` and each stage input three times (at ``t``, ``t + h/2``,
    ``t + h``, grouped per input); it returns the next state and the first stage's ``aux``.
    """
    import casadi as ca

    X = ca.MX.sym("X", *f.size_in(0))
    stages = [[ca.MX.sym(f"in{j}_{i}", *f.size_in(j)) for i in range(3)] for j in range(1, f.n_in())]
    k1, aux = f(X, *[s[0] for s in stages])
    k2, _ = f(X + h / 2 * k1, *[s[1] for s in stages])
    k3, _ = f(X + h / 2 * k2, *[s[1] for s in stages])
    k4, _ = f(X + h * k3, *[s[2] for s in stages])
    args = [X, *[v for s in stages for v in s]]
    return ca.Function("rk4_step", args, [X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), aux])


def casadi_blocks(step: ca.Function, m: int) -> ca.Function:
    """``m`` steps of ``step`` (see :func:`casadi_rk4_step`) as one Function (``mapaccum``)
    returning the final state and the first step's ``aux``."""
    import casadi as ca

    if m == 1:
        return step
    acc = step.mapaccum(f"rk4_{m}_steps", m)
    args = [ca.MX.sym(f"a{i}", acc.size_in(i)) for i in range(acc.n_in())]
    Xs, auxs = acc(*args)
    n = step.size_in(0)[1]
    return ca.Function(f"rk4_block_{m}", args, [Xs[:, -n:], auxs[:, :n]])
