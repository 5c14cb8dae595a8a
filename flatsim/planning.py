"""Trajectory planning in flat output space (dissertation section 4.3, eqs 41-48).

A :class:`FlatTrajectory` is a piecewise polynomial ``F(t) = (x(t), y(t))`` on
``[0, duration]``. States and torques follow from it through the generated flatness map;
at instants of rest (``F' = 0``) where that map is singular, the limits are computed
exactly from the polynomial (heading from the first non-vanishing derivative).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flatsim import model
from flatsim.params import RobotParams

#: relative size of F' below which an instant is treated as rest
REST_TOL = 1e-9


@dataclass(frozen=True)
class FlatTrajectory:
    """Piecewise-polynomial flat output trajectory.

    Parameters
    ----------
    breaks : ndarray, shape (n_pieces + 1,)
        Increasing piece boundaries, ``breaks[0] = 0``, ``breaks[-1] = duration``.
    coeffs : ndarray, shape (n_pieces, 2, degree + 1)
        Power-basis coefficients of each piece in local time ``s = t - breaks[k]``,
        lowest order first: ``F_i(t) = sum_n coeffs[k, i, n] s^n``.
    """

    breaks: np.ndarray
    coeffs: np.ndarray

    def __post_init__(self) -> None:
        breaks = np.asarray(self.breaks, dtype=float)
        coeffs = np.asarray(self.coeffs, dtype=float)
        if breaks.ndim != 1 or len(breaks) < 2 or breaks[0] != 0 or np.any(np.diff(breaks) <= 0):
            raise ValueError("FlatTrajectory.breaks must increase strictly from 0")
        if coeffs.ndim != 3 or coeffs.shape[:2] != (len(breaks) - 1, 2):
            raise ValueError(f"FlatTrajectory.coeffs must have shape ({len(breaks) - 1}, 2, degree+1)")
        if not (np.all(np.isfinite(breaks)) and np.all(np.isfinite(coeffs))):
            raise ValueError("FlatTrajectory: breaks and coeffs must be finite")
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "coeffs", coeffs)

    @property
    def duration(self) -> float:
        """Final time ``T`` (the trajectory starts at ``t = 0``)."""
        return float(self.breaks[-1])

    @property
    def degree(self) -> int:
        return self.coeffs.shape[-1] - 1

    def _locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T = self.duration
        if np.any(t < -1e-9 * max(T, 1)) or np.any(t > T * (1 + 1e-9)):
            raise ValueError(f"FlatTrajectory.eval: times must lie in [0, {T}]")
        t = np.clip(t, 0.0, T)
        k = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, len(self.breaks) - 2)
        return k, t - self.breaks[k]

    def eval(self, t, order: int = 4) -> np.ndarray:
        """``F`` and its derivatives: array ``(len(t), order + 1, 2)`` (rows F, F', ...)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if order < 0:
            raise ValueError("FlatTrajectory.eval: order must be >= 0")
        k, s = self._locate(t)
        c = self.coeffs[k]  # (n, 2, deg+1)
        out = np.zeros((len(t), order + 1, 2))
        n = np.arange(self.degree + 1)
        for j in range(min(order, self.degree) + 1):
            # d^j/ds^j s^n = n!/(n-j)! s^(n-j)
            fall = np.array([_falling(int(i), j) for i in n])
            powers = np.where(n >= j, s[:, None] ** np.maximum(n - j, 0), 0.0)
            out[:, j] = np.einsum("tin,tn->ti", c, fall * powers)
        return out

    def scaled(self, duration: float) -> FlatTrajectory:
        """The same path traversed in ``duration`` (exact time scaling in flat space)."""
        if not duration > 0:
            raise ValueError("FlatTrajectory.scaled: duration must be > 0")
        a = duration / self.duration
        n = np.arange(self.degree + 1)
        return FlatTrajectory(self.breaks * a, self.coeffs / a**n)

    def states(self, t, params: RobotParams | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Torque-model state ``(len(t), 5)`` and torques ``(len(t), 2)`` along the plan.

        Through the generated ``flat_to_state``; at rest instants the exact limits
        (heading from the first non-vanishing derivative, finite omega and torque).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        jet = self.eval(t, order=4)
        scale = max(1.0, float(np.max(np.abs(jet[:, 1]))))
        rest = np.linalg.norm(jet[:, 1], axis=-1) <= REST_TOL * scale
        with np.errstate(invalid="ignore", divide="ignore"):
            state, torque = model.flat_to_state(jet, params)
        for i in np.flatnonzero(rest):
            state[i], torque[i] = self._rest_limit(float(t[i]), params)
        return state, torque

    def _rest_limit(self, t: float, params) -> tuple[np.ndarray, np.ndarray]:
        """Exact state and torque at a rest instant ``t`` from the local Taylor expansion.

        With ``F'(t + s) = s^k G(s)``, ``G(0) != 0``: the heading is that of
        ``sign(s)^k G(0)`` on the side the motion continues (after ``t``; before it at
        ``t = T``), ``omega = G x G' / |G|^2``, ``v = 0`` and the rates follow.
        """
        T = self.duration
        side = -1.0 if t >= T else 1.0
        k_piece = int(np.clip(np.searchsorted(self.breaks, t, side="right" if side > 0 else "left") - 1,
                              0, len(self.breaks) - 2))
        s0 = t - self.breaks[k_piece]
        # Taylor coefficients of F' about s0: taylor[j] = F^(j+1)(t) / j!
        c = self.coeffs[k_piece]
        deg = self.degree
        taylor = []
        for j in range(deg):
            dj = sum(c[:, n] * _falling(n, j + 1) * s0 ** (n - j - 1) for n in range(j + 1, deg + 1))
            taylor.append(dj / _falling(j, j) if j else dj)
        taylor = np.array(taylor)  # (deg, 2)
        scale = max(1.0, float(np.max(np.abs(taylor))))
        nonzero = [j for j in range(deg) if np.linalg.norm(taylor[j]) > REST_TOL * scale]
        F = self.eval(np.array([t]), order=0)[0, 0]
        p = model.params_array(params)
        if not nonzero:  # the trajectory is constant near t: stand still
            state = np.array([F[0], F[1], 0.0, 0.0, 0.0])
            return state, model.inverse_dynamics(state, np.zeros(2), p)
        k = nonzero[0]
        g = taylor[k:]  # Taylor coefficients of G: G(s) = g0 + g1 s + g2 s^2 + ...
        g = np.vstack([g, np.zeros((3, 2))])
        sign = side**k
        G0, G1, G2 = sign * g[0], sign * g[1], sign * 2 * g[2]
        n2 = G0 @ G0
        cross01 = G0[0] * G1[1] - G0[1] * G1[0]
        cross02 = G0[0] * G2[1] - G0[1] * G2[0]
        omega = cross01 / n2
        omega_dot = (cross02 * n2 - 2 * cross01 * (G0 @ G1)) / n2**2
        # v = |s|^k |G| on the motion side: v_dot at s = 0 is |G0| for k = 1, else 0
        v_dot = (np.sqrt(n2) if k == 1 else 0.0) * side
        state = np.array([F[0], F[1], np.arctan2(G0[1], G0[0]), 0.0, omega])
        return state, model.inverse_dynamics(state, np.array([v_dot, omega_dot]), p)


def _falling(n: int, j: int) -> float:
    """Falling factorial ``n (n-1) ... (n-j+1)``."""
    out = 1.0
    for i in range(j):
        out *= n - i
    return out


def eq47_matrix(duration: float) -> np.ndarray:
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


def quintic(start, goal, duration: float) -> FlatTrajectory:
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
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite positive number, got {duration!r}")
    F0, FT = _boundary("start", start), _boundary("goal", goal)
    rhs = np.stack([F0[0], FT[0], F0[1], FT[1], F0[2], FT[2]])  # (6, 2), eq 47 row order
    high_first = np.linalg.solve(eq47_matrix(duration), rhs)  # (6, 2): a5..a0
    coeffs = high_first[::-1].T[None]  # (1, 2, 6) lowest order first
    return FlatTrajectory(np.array([0.0, float(duration)]), coeffs)


def _boundary(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == (2,):
        arr = np.vstack([arr, np.zeros((2, 2))])
    if arr.shape != (3, 2) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite rows F, F', F'' of shape (3, 2) or a position (2,)")
    return arr


def thesis_plan(start=(0.0, 0.0), goal=(1.5, 0.5), duration: float = 15.0) -> FlatTrajectory:
    """Rest-to-rest quintic of Table 4 (defaults) and eq 48."""
    return quintic(start, goal, duration)


def polynomial_coefficients(traj: FlatTrajectory) -> np.ndarray:
    """Single-piece coefficients highest order first, ``(2, degree + 1)`` (as eq 48 prints)."""
    if len(traj.breaks) != 2:
        raise ValueError("polynomial_coefficients: trajectory has more than one piece")
    return traj.coeffs[0][:, ::-1]
