"""The dissertation's planner (eqs 43-48) and its Hermite generalisation.

:func:`quintic` / :func:`thesis_plan` are eq 47: independent quintics per flat output.
Rest-to-rest they give a straight line, so the heading at rest is the line's direction,
not the requested one (see :mod:`flatsim.planning.heading_aware` for the fix).
:func:`hermite` matches ``F .. F^(k)`` at both ends with a polynomial of degree ``2k + 1``
(``k = 2`` is eq 47).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from flatsim.planning._common import FloatArray, check_duration, falling
from flatsim.planning.trajectory import FlatTrajectory


def eq47_matrix(duration: float) -> FloatArray:
    """Boundary matrix of eq 47 for coefficients ``[a5, a4, a3, a2, a1, a0]``.

    Rows: ``F(0), F(T), F'(0), F'(T), F''(0), F''(T)``.
    """
    T = float(duration)
    return np.array(
        [
            [0, 0, 0, 0, 0, 1],
            [T**5, T**4, T**3, T**2, T, 1],
            [0, 0, 0, 0, 1, 0],
            [5 * T**4, 4 * T**3, 3 * T**2, 2 * T, 1, 0],
            [0, 0, 0, 2, 0, 0],
            [20 * T**3, 12 * T**2, 6 * T, 2, 0, 0],
        ]
    )


def quintic(start: ArrayLike, goal: ArrayLike, duration: float) -> FlatTrajectory:
    """Quintic in each flat output meeting position, velocity and acceleration at both ends.

    The dissertation's planner (eqs 43-47): one 6 x 6 boundary system (eq 47) solved once
    for both flat outputs.

    Parameters
    ----------
    start, goal : array_like, shape (3, 2) or (2,)
        Rows ``F, F', F''`` at ``t = 0`` and ``t = T``; a ``(2,)`` position means at rest.
    duration : float
        ``T > 0``.
    """
    T = check_duration(duration)
    F0, FT = _boundary("start", start), _boundary("goal", goal)
    rhs = np.stack([F0[0], FT[0], F0[1], FT[1], F0[2], FT[2]])  # (6, 2), eq 47 row order
    high_first = np.linalg.solve(eq47_matrix(T), rhs)  # (6, 2): a5..a0
    coeffs = high_first[::-1].T[None]  # (1, 2, 6) lowest order first
    right = hermite_one_sided(FT, F0, T, sign=-1.0)
    return FlatTrajectory(np.array([0.0, T]), coeffs, right_coeffs=right.T[None])


def _boundary(name: str, value: ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == (2,):
        arr = np.vstack([arr, np.zeros((2, 2))])
    if arr.shape != (3, 2) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite rows F, F', F'' of shape (3, 2) or a position (2,)")
    return arr


def thesis_plan(start: ArrayLike = (0.0, 0.0), goal: ArrayLike = (1.5, 0.5),
                duration: float = 15.0) -> FlatTrajectory:
    """Rest-to-rest quintic of Table 4 (defaults) and eq 48."""
    return quintic(start, goal, duration)


def polynomial_coefficients(traj: FlatTrajectory) -> FloatArray:
    """Single-piece coefficients highest order first, ``(2, degree + 1)`` (as eq 48 prints)."""
    if len(traj.breaks) != 2:
        raise ValueError("polynomial_coefficients: trajectory has more than one piece")
    return traj.coeffs[0, :, ::-1]


def hermite(start: ArrayLike, goal: ArrayLike, duration: float, *, gear: int = 1) -> FlatTrajectory:
    """Polynomial of degree ``2k + 1`` matching rows ``F .. F^(k)`` at both ends.

    The two-point Hermite interpolant, solved in normalised time ``tau = t / T`` for
    conditioning. With ``k = 2`` it is the quintic of eq 47; with ``k = 3`` (rows up to
    ``F'''``) it is the minimal plan that fixes the torques at both ends.

    Parameters
    ----------
    start, goal : array_like, shape (k + 1, 2)
        Rows ``F, F', .., F^(k)`` at ``t = 0`` and ``t = T`` (same ``k``).
    duration : float
        ``T > 0``.
    gear : {1, -1}
        Driving direction (see :class:`FlatTrajectory`).
    """
    T = check_duration(duration)
    a, b = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    if a.ndim != 2 or a.shape[-1] != 2 or a.shape[0] < 1 or not np.all(np.isfinite(a)):
        raise ValueError(f"start: expected finite rows F, F', ... of shape (k+1, 2), got {a.shape}")
    if b.shape != a.shape or not np.all(np.isfinite(b)):
        raise ValueError(f"goal: expected finite rows of the same shape as start {a.shape}, got {b.shape}")
    if gear not in (1, -1):
        raise ValueError(f"gear must be +1 or -1, got {gear!r}")
    left = hermite_one_sided(a, b, T, sign=1.0)
    right = hermite_one_sided(b, a, T, sign=-1.0)
    return FlatTrajectory(np.array([0.0, T]), left.T[None], np.array([float(gear)]), right_coeffs=right.T[None])


def hermite_one_sided(near: FloatArray, far: FloatArray, T: float, sign: float) -> FloatArray:
    """Hermite coefficients ``(2k + 2, 2)`` about one end, in ``s = t - t_end``.

    ``sign = +1``: about ``t = 0`` (``near`` = start rows); ``-1``: about ``t = T`` in
    ``s = t - T`` (``near`` = goal rows). The low coefficients are the near rows exactly
    (``c_j = F^(j) / j!``), so rest conditions give exact zeros; the high ones solve the
    far conditions in normalised time ``u = sign * s / T``.
    """
    rows = near.shape[0]
    n = 2 * rows
    scale = T ** np.arange(rows)[:, None]
    sgn = sign ** np.arange(rows)[:, None]  # d^j/du^j = (sign T)^j d^j/dt^j
    low = near * scale * sgn / np.array([math.factorial(j) for j in range(rows)])[:, None]  # in u
    # far end u = 1: sum_i c_i falling(i, j) = far_j (sign T)^j
    M = np.array([[falling(i, j) for i in range(n)] for j in range(rows)])
    rhs = far * scale * sgn - M[:, :rows] @ low
    high = np.linalg.solve(M[:, rows:], rhs)
    c_u = np.vstack([low, high])
    out: FloatArray = c_u / (sign * T) ** np.arange(n)[:, None]
    return out
