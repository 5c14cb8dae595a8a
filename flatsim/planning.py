"""Trajectory planning in flat output space (dissertation section 4.3, eqs 41-48, and beyond).

A :class:`FlatTrajectory` is a piecewise polynomial ``F(t) = (x(t), y(t))`` on
``[0, duration]`` with a driving direction (gear) per piece. States and torques follow
from it through the generated flatness map; at instants of rest (``F' = 0``), where that
map is singular, the limits are computed exactly from the polynomial (heading from the
first non-vanishing derivative).

Planners
--------
:func:`quintic` / :func:`thesis_plan`
    The dissertation's eq 47: independent quintics. Rest-to-rest they give a straight
    line, so the heading at rest is the line's direction, not the requested one.
:func:`hermite`
    Polynomial of degree ``2k + 1`` matching ``F .. F^(k)`` at both ends (``k = 2`` is eq 47).
:func:`rest_to_rest`
    Heading-aware rest-to-rest plan (see its docstring for the construction).
:func:`chain`
    Joins rest-to-rest segments, e.g. forward then reverse for a parallel-parking move.

Limits
------
:func:`check_limits` finds the maxima of ``|v|``, ``|omega|``, wheel speeds and wheel
torques over the whole trajectory (dense sampling refined by golden-section search), and
:func:`min_duration` the shortest duration of the same path that respects them, by exact
time scaling in flat space.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.polynomial import polynomial as P

from flatsim import model
from flatsim.params import RobotParams

#: relative size of F' below which an instant is treated as rest
REST_TOL = 1e-9
#: a rest-to-rest path whose tangent shrinks below this fraction of the chord is refused as a
#: (near-)cusp: the robot would all but stop and swing its heading by ~pi there, a turn on
#: the spot in disguise (curvature ~ 1/(CUSP_TOL^2 L)). With 0.05 this happens only when
#: both headings are within ~10 degrees of the start-goal line and the turn reverses.
CUSP_TOL = 0.05


def wrap_angle(a):
    """Angles wrapped to ``[-pi, pi)``."""
    return (np.asarray(a, dtype=float) + np.pi) % (2 * np.pi) - np.pi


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
    gear : ndarray, shape (n_pieces,), optional
        ``+1`` to drive forward along ``F'`` (``v = |F'|``), ``-1`` to reverse
        (``v = -|F'|``, heading opposite to ``F'``). Default: all forward.
    rest_heading : float
        Heading reported where the trajectory is constant (no derivative of ``F`` is
        non-zero, so ``F`` does not determine it). Default 0.
    right_coeffs : ndarray, shape like ``coeffs``, optional
        The same pieces expanded about their right ends, in ``s = t - breaks[k + 1]``;
        used on the right half of each piece so that the approach to a final rest is
        evaluated without cancellation (the flat map divides by powers of ``|F'|``
        there). Planners that know the end conditions exactly pass them; otherwise they
        are computed by a Taylor shift.
    """

    breaks: np.ndarray
    coeffs: np.ndarray
    gear: np.ndarray | None = None
    rest_heading: float = 0.0
    right_coeffs: np.ndarray | None = None

    def __post_init__(self) -> None:
        breaks = np.asarray(self.breaks, dtype=float)
        coeffs = np.asarray(self.coeffs, dtype=float)
        if breaks.ndim != 1 or len(breaks) < 2 or breaks[0] != 0 or np.any(np.diff(breaks) <= 0):
            raise ValueError("FlatTrajectory.breaks must increase strictly from 0")
        if coeffs.ndim != 3 or coeffs.shape[:2] != (len(breaks) - 1, 2):
            raise ValueError(f"FlatTrajectory.coeffs must have shape ({len(breaks) - 1}, 2, degree+1)")
        if not (np.all(np.isfinite(breaks)) and np.all(np.isfinite(coeffs))):
            raise ValueError("FlatTrajectory: breaks and coeffs must be finite")
        gear = np.ones(len(breaks) - 1) if self.gear is None else np.asarray(self.gear, dtype=float)
        if gear.shape != (len(breaks) - 1,) or not np.all(np.abs(gear) == 1):
            raise ValueError(f"FlatTrajectory.gear must be +1 or -1 per piece, shape ({len(breaks) - 1},)")
        if not math.isfinite(self.rest_heading):
            raise ValueError("FlatTrajectory.rest_heading must be finite")
        widths = np.diff(breaks)
        if self.right_coeffs is None:
            right = taylor_shift(coeffs, widths[:, None])
        else:
            right = np.asarray(self.right_coeffs, dtype=float)
            if right.shape != coeffs.shape or not np.all(np.isfinite(right)):
                raise ValueError(f"FlatTrajectory.right_coeffs must be finite with shape {coeffs.shape}")
            # both expansions must describe the same polynomial: compare at the midpoints
            h = widths[:, None] / 2
            n = np.arange(coeffs.shape[-1])
            mid_l = np.sum(coeffs * h[..., None] ** n, axis=-1)
            mid_r = np.sum(right * (-h[..., None]) ** n, axis=-1)
            size = np.sum(np.abs(coeffs) * h[..., None] ** n, axis=-1) + 1.0
            if np.any(np.abs(mid_l - mid_r) > 1e-8 * size):
                raise ValueError("FlatTrajectory.right_coeffs do not describe the same pieces as coeffs")
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "coeffs", coeffs)
        object.__setattr__(self, "right_coeffs", right)
        object.__setattr__(self, "gear", gear)
        object.__setattr__(self, "rest_heading", float(self.rest_heading))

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

    def _local(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Piece index, coefficients and local time of the nearer expansion for each time."""
        k, s = self._locate(t)
        right = s > (self.breaks[k + 1] - self.breaks[k]) / 2
        c = np.where(right[:, None, None], self.right_coeffs[k], self.coeffs[k])
        return k, c, np.where(right, t - self.breaks[k + 1], s)

    def eval(self, t, order: int = 4) -> np.ndarray:
        """``F`` and its derivatives: array ``(len(t), order + 1, 2)`` (rows F, F', ...)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if order < 0:
            raise ValueError("FlatTrajectory.eval: order must be >= 0")
        k, c, s = self._local(t)  # c: (n, 2, deg+1)
        out = np.zeros((len(t), order + 1, 2))
        n = np.arange(self.degree + 1)
        for j in range(min(order, self.degree) + 1):
            # d^j/ds^j s^n = n!/(n-j)! s^(n-j)
            fall = np.array([_falling(int(i), j) for i in n])
            with np.errstate(invalid="ignore"):
                powers = np.where(n >= j, s[:, None] ** np.maximum(n - j, 0), 0.0)
            out[:, j] = np.einsum("tin,tn->ti", c, fall * powers)
        return out

    def scaled(self, duration: float) -> FlatTrajectory:
        """The same path traversed in ``duration`` (exact time scaling in flat space).

        ``F_new(t) = F(t / a)`` with ``a = duration / self.duration``: speeds scale by
        ``1/a``, accelerations and (for this model) torques by ``1/a^2``.
        """
        if not (np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a finite positive number, got {duration!r}")
        a = duration / self.duration
        n = np.arange(self.degree + 1)
        return FlatTrajectory(self.breaks * a, self.coeffs / a**n, self.gear, self.rest_heading,
                              self.right_coeffs / a**n)

    def gear_at(self, t) -> np.ndarray:
        """Gear (+1 forward, -1 reverse) of the piece containing each time."""
        k, _ = self._locate(np.atleast_1d(np.asarray(t, dtype=float)))
        return self.gear[k]

    def states(self, t, params: RobotParams | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Torque-model state ``(len(t), 5)`` and torques ``(len(t), 2)`` along the plan.

        Through the generated ``flat_to_state`` (forward branch); on reverse pieces the
        branch ``theta + pi, v -> -v`` with the torques recomputed by the generated
        ``dynamics`` / ``inverse_dynamics``; at rest instants the exact limits (heading
        from the first non-vanishing derivative, finite omega and torque). Headings are
        wrapped to ``[-pi, pi)``.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        p = model.params_array(params)
        jet = self.eval(t, order=4)
        scale = max(1.0, float(np.max(np.abs(jet[:, 1]))))
        rest = np.linalg.norm(jet[:, 1], axis=-1) <= REST_TOL * scale
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            state, torque = model.flat_to_state(jet, p)
        reverse = (self.gear_at(t) < 0) & ~rest
        if np.any(reverse):
            state[reverse], torque[reverse] = reverse_branch(state[reverse], torque[reverse], p)
        for i in np.flatnonzero(rest):
            state[i], torque[i] = self._rest_limit(float(t[i]), p)
        state[:, 2] = wrap_angle(state[:, 2])
        return state, torque

    def _rest_limit(self, t: float, params) -> tuple[np.ndarray, np.ndarray]:
        """Exact state and torque at a rest instant ``t`` from the local Taylor expansion.

        With ``F'(t + s) = s^k G(s)``, ``G(0) != 0``: the direction of motion is that of
        ``sign(s)^k G(0)`` on the side the motion continues (after ``t``; before it at
        ``t = T``), the heading is that direction times the gear, ``omega = G x G' / |G|^2``,
        ``v = 0`` and the rates follow.
        """
        T = self.duration
        side = -1.0 if t >= T else 1.0
        k_piece = int(np.clip(np.searchsorted(self.breaks, t, side="right" if side > 0 else "left") - 1,
                              0, len(self.breaks) - 2))
        gear = float(self.gear[k_piece])
        s0 = t - self.breaks[k_piece]
        c = self.coeffs[k_piece]
        if s0 > (self.breaks[k_piece + 1] - self.breaks[k_piece]) / 2:
            s0, c = t - self.breaks[k_piece + 1], self.right_coeffs[k_piece]
        # Taylor coefficients of F' about s0: taylor[j] = F^(j+1)(t) / j!
        deg = self.degree
        taylor = []
        for j in range(deg):
            dj = sum(c[:, n] * _falling(n, j + 1) * s0 ** (n - j - 1) for n in range(j + 1, deg + 1))
            taylor.append(dj / _falling(j, j) if j else dj)
        taylor = np.array(taylor).reshape(-1, 2)  # (deg, 2)
        scale = max(1.0, float(np.max(np.abs(taylor)))) if len(taylor) else 1.0
        nonzero = [j for j in range(deg) if np.linalg.norm(taylor[j]) > REST_TOL * scale]
        F = self.eval(np.array([t]), order=0)[0, 0]
        p = model.params_array(params)
        if not nonzero:  # the trajectory is constant near t: stand still
            state = np.array([F[0], F[1], self.rest_heading, 0.0, 0.0])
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
        # |v| = |s|^k |G| on the motion side: v_dot at s = 0 is +-|G0| for k = 1, else 0
        v_dot = (np.sqrt(n2) if k == 1 else 0.0) * side * gear
        heading = np.arctan2(gear * G0[1], gear * G0[0])
        state = np.array([F[0], F[1], heading, 0.0, omega])
        return state, model.inverse_dynamics(state, np.array([v_dot, omega_dot]), p)


def reverse_branch(state, torque, params=None) -> tuple[np.ndarray, np.ndarray]:
    """Reverse-gear state and torques from the forward-branch ones of the same flat jet.

    ``theta -> theta + pi``, ``v -> -v``, ``omega`` unchanged, ``v_dot -> -v_dot``; the
    rates come from the generated ``dynamics`` and the torques from ``inverse_dynamics``.
    """
    p = model.params_array(params)
    rates = model.dynamics(state, torque, p)[..., 3:5]
    out = np.array(state, dtype=float, copy=True)
    out[..., 2] = wrap_angle(out[..., 2] + np.pi)
    out[..., 3] = -out[..., 3]
    rates_rev = np.stack([-rates[..., 0], rates[..., 1]], axis=-1)
    return out, model.inverse_dynamics(out, rates_rev, p)


def _falling(n: int, j: int) -> float:
    """Falling factorial ``n (n-1) ... (n-j+1)``."""
    out = 1.0
    for i in range(j):
        out *= n - i
    return out


def taylor_shift(coeffs: np.ndarray, h) -> np.ndarray:
    """Coefficients (last axis, lowest first) of ``q(u) = p(u + h)``."""
    c = np.asarray(coeffs, dtype=float)
    h = np.asarray(h, dtype=float)[..., None]
    deg = c.shape[-1] - 1
    out = np.zeros_like(c)
    for m in range(deg + 1):
        for n in range(m, deg + 1):
            out[..., m] += c[..., n] * math.comb(n, m) * h[..., 0] ** (n - m)
    return out


# ---------------------------------------------------------------------------------------
# the dissertation's planner (eq 47) and its generalisation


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


def _check_duration(duration) -> float:
    if isinstance(duration, bool) or not isinstance(duration, (int, float, np.floating, np.integer)) \
            or not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite positive number, got {duration!r}")
    return float(duration)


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
    duration = _check_duration(duration)
    F0, FT = _boundary("start", start), _boundary("goal", goal)
    rhs = np.stack([F0[0], FT[0], F0[1], FT[1], F0[2], FT[2]])  # (6, 2), eq 47 row order
    high_first = np.linalg.solve(eq47_matrix(duration), rhs)  # (6, 2): a5..a0
    coeffs = high_first[::-1].T[None]  # (1, 2, 6) lowest order first
    right = _hermite_one_sided(FT, F0, duration, sign=-1.0)
    return FlatTrajectory(np.array([0.0, float(duration)]), coeffs, right_coeffs=right.T[None])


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


def hermite(start, goal, duration: float, *, gear: int = 1) -> FlatTrajectory:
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
    T = _check_duration(duration)
    a, b = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    if a.ndim != 2 or a.shape[-1] != 2 or a.shape[0] < 1 or not np.all(np.isfinite(a)):
        raise ValueError(f"start: expected finite rows F, F', ... of shape (k+1, 2), got {a.shape}")
    if b.shape != a.shape or not np.all(np.isfinite(b)):
        raise ValueError(f"goal: expected finite rows of the same shape as start {a.shape}, got {b.shape}")
    if gear not in (1, -1):
        raise ValueError(f"gear must be +1 or -1, got {gear!r}")
    left = _hermite_one_sided(a, b, T, sign=1.0)
    right = _hermite_one_sided(b, a, T, sign=-1.0)
    return FlatTrajectory(np.array([0.0, T]), left.T[None], np.array([float(gear)]), right_coeffs=right.T[None])


def _hermite_one_sided(near: np.ndarray, far: np.ndarray, T: float, sign: float) -> np.ndarray:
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
    M = np.array([[_falling(i, j) for i in range(n)] for j in range(rows)])
    rhs = far * scale * sgn - M[:, :rows] @ low
    high = np.linalg.solve(M[:, rows:], rhs)
    c_u = np.vstack([low, high])
    return c_u / (sign * T) ** np.arange(n)[:, None]


# ---------------------------------------------------------------------------------------
# heading-aware rest-to-rest planning

#: rest-to-rest time law sigma(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, lowest order first
TIME_LAW = np.array([0.0, 0.0, 0.0, 10.0, -15.0, 6.0])


def _pose(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected a finite pose (x, y, theta), got {value!r}")
    return arr


def _hermite_path(p0, p1, th0, th1, m: float) -> np.ndarray:
    """Cubic Hermite path ``p(sigma)`` (coefficients ``(4, 2)`` lowest first) with end
    tangents ``m (cos th, sin th)``."""
    m0 = m * np.array([np.cos(th0), np.sin(th0)])
    m1 = m * np.array([np.cos(th1), np.sin(th1)])
    return np.stack([p0, m0, 3 * (p1 - p0) - 2 * m0 - m1, 2 * (p0 - p1) + m0 + m1])


def _min_tangent(path: np.ndarray) -> float:
    """``min |p'(sigma)|`` over ``[0, 1]`` for a cubic path (exact: roots of the quartic's derivative)."""
    d = P.polyder(path, axis=0)  # (3, 2)
    sq = np.convolve(d[:, 0], d[:, 0]) + np.convolve(d[:, 1], d[:, 1])  # |p'|^2, quartic
    dsq = P.polyder(sq)
    crit = P.polyroots(dsq) if np.any(dsq) else np.array([])
    cand = [0.0, 1.0] + [r.real for r in np.atleast_1d(crit) if abs(r.imag) < 1e-9 and 0 < r.real < 1]
    return float(np.sqrt(max(0.0, min(P.polyval(np.array(cand), sq)))))


def _arc_length(path: np.ndarray) -> float:
    x, w = np.polynomial.legendre.leggauss(32)
    s = (x + 1) / 2
    d = P.polyval(s, P.polyder(path, axis=0)).T  # (32, 2)
    return float(np.sum(w / 2 * np.linalg.norm(d, axis=-1)))


def _compose(path: np.ndarray, law: np.ndarray) -> np.ndarray:
    """Coefficients (lowest first, ``(deg+1, 2)``) of ``path(law(tau))``."""
    out = np.zeros(((len(path) - 1) * (len(law) - 1) + 1, 2))
    power = np.array([1.0])
    for k in range(len(path)):
        out[: len(power)] += power[:, None] * path[k][None, :]
        power = np.convolve(power, law)
    return out


def rest_to_rest(
    start,
    goal,
    duration: float | None,
    *,
    params: RobotParams | None = None,
    limits=None,
    direction: str = "auto",
    tangent_scale: float = 1.0,
) -> FlatTrajectory:
    """Rest-to-rest plan that starts and ends with exactly the requested headings.

    Construction: a cubic Hermite path ``p(sigma)``, ``sigma in [0, 1]``, from the start to
    the goal position whose end tangents are ``g L k (cos theta, sin theta)`` (``L`` the
    chord length, ``k = tangent_scale``, ``g = +1`` forward, ``-1`` reverse), traversed
    with the rest-to-rest time law ``sigma = 10 tau^3 - 15 tau^4 + 6 tau^5``,
    ``tau = t / T``. So ``F(t) = p(sigma(t / T))``, a single polynomial of degree 15.

    Why: the heading along the plan is the tangent direction of the path, which is
    independent of the time law; ``sigma' = sigma'' = 0`` at both ends gives
    ``F' = F'' = 0`` there (``v = 0`` and ``v_dot = 0``: Table 4's rest conditions) while
    ``F''' = p'(sigma) sigma''' / T^3`` is along the requested heading (times the gear),
    and it is that first non-vanishing derivative that fixes the heading at rest. Omega
    and both torques are also zero at both ends (they carry a factor ``sigma'`` or
    ``sigma''``), so the torques start and end continuously at zero. The quintic law is
    the lowest-degree polynomial with these end conditions.

    Direction: ``"forward"``, ``"reverse"`` or ``"auto"`` (the shorter cusp-free path of
    the two; forward on a tie). A path whose tangent vanishes inside ``(0, 1)`` would
    make the robot stop and flip its heading: such a path is refused. Pure rotations
    (same position, different heading) are refused because the flat output (the axle
    midpoint) does not move and so does not determine the heading; an identical start
    and goal gives a trajectory that stands still with that heading. A U-turn along the
    start-goal line (opposite headings within ~10 degrees of that line) has no single-gear
    path without such a (near-)cusp (see ``CUSP_TOL``) and is refused: chain two segments
    through an off-line pose (:func:`chain`).

    Parameters
    ----------
    start, goal : array_like, shape (3,)
        Poses ``(x, y, theta)``.
    duration : float or None
        ``T > 0``; ``None`` for the shortest duration meeting ``limits`` (needs limits).
    params : RobotParams, optional
        For ``duration=None``: the robot whose limits apply (default Table 3).
    limits : Limits or mapping, optional
        For ``duration=None`` (see :func:`min_duration`).
    direction : {"auto", "forward", "reverse"}
    tangent_scale : float
        End tangent magnitude as a multiple of the chord length (> 0).

    Raises
    ------
    ValueError
        For a bad pose or duration, a pure rotation, or a goal that no cusp-free path of
        the requested direction reaches with the requested headings.
    """
    p0, p1 = _pose("start", start), _pose("goal", goal)
    if duration is not None:
        duration = _check_duration(duration)
    elif limits is None:
        raise ValueError("duration: None needs limits to compute the minimum duration")
    if direction not in ("auto", "forward", "reverse"):
        raise ValueError(f"direction must be 'auto', 'forward' or 'reverse', got {direction!r}")
    if not (np.isfinite(tangent_scale) and tangent_scale > 0):
        raise ValueError(f"tangent_scale must be a finite positive number, got {tangent_scale!r}")
    chord = float(np.linalg.norm(p1[:2] - p0[:2]))
    size = max(1.0, float(np.max(np.abs(p0[:2]))), float(np.max(np.abs(p1[:2]))))
    if chord <= 1e-12 * size:
        if abs(float(wrap_angle(p1[2] - p0[2]))) > 1e-12:
            raise ValueError(
                "goal: pure rotation (same position as start, different heading) cannot be planned in flat "
                "outputs: the axle midpoint F stays put, so F does not determine the heading; plan a "
                "manoeuvre through other poses instead"
            )
        if duration is None:
            raise ValueError("duration: a trajectory that stands still has no minimum duration")
        coeffs = np.zeros((1, 2, 6))
        coeffs[0, :, 0] = p0[:2]
        return FlatTrajectory(np.array([0.0, duration]), coeffs, rest_heading=float(wrap_angle(p0[2])))
    gears = {"auto": (1, -1), "forward": (1,), "reverse": (-1,)}[direction]
    best = None
    for g in gears:
        path = _hermite_path(p0[:2], p1[:2], p0[2], p1[2], g * tangent_scale * chord)
        if _min_tangent(path) <= CUSP_TOL * chord:
            continue
        length = _arc_length(path)
        if best is None or length < best[0] * (1 - 1e-9):
            best = (length, g, path)
    if best is None:
        if direction == "auto":
            raise ValueError(
                "goal: start and goal headings (nearly) reverse along the line joining them (a U-turn on "
                "a line); every single-gear path has a (near-)cusp, where the heading would swing by ~pi at "
                "almost zero speed: chain two rest_to_rest segments through an off-line pose"
            )
        raise ValueError(
            f"goal: the {direction} path to it with these headings has a (near-)cusp (the robot would all "
            f"but stop and flip its heading); use direction='auto' or the other direction, or chain two segments"
        )
    _, g, path = best
    c_tau = _compose(path, TIME_LAW)  # (16, 2), in tau = t / T
    # about the end: tau = 1 - u, sigma(1 - u) = 1 - sigma(u), so F = q(sigma(u)) with q(rho) = p(1 - rho)
    c_u = _compose(taylor_shift(path.T, 1.0).T * (-1.0) ** np.arange(4)[:, None], TIME_LAW)
    T = 1.0 if duration is None else duration
    n = np.arange(len(c_tau))[:, None]
    traj = FlatTrajectory(np.array([0.0, T]), (c_tau / T**n).T[None], np.array([float(g)]),
                          right_coeffs=(c_u / (-T) ** n).T[None])
    if duration is None:
        traj = traj.scaled(min_duration(traj, params, limits))
    return traj


def chain(segments) -> FlatTrajectory:
    """Concatenate trajectories end to start into one (e.g. forward then reverse).

    Each segment must start where the previous one ends and neither may stand still
    (a constant segment has no heading of its own). Rest-to-rest segments joined this
    way keep their headings at the joints; a gear change happens at rest.
    """
    segments = list(segments)
    if not segments or not all(isinstance(s, FlatTrajectory) for s in segments):
        raise ValueError("segments: expected a non-empty sequence of FlatTrajectory")
    deg = max(s.degree for s in segments)
    breaks, coeffs, gear = [0.0], [], []
    for i, s in enumerate(segments):
        if np.all(s.coeffs[..., 1:] == 0):
            raise ValueError(f"segments[{i}]: a segment that stands still cannot be chained")
        if i:
            end = segments[i - 1].eval([segments[i - 1].duration], 0)[0, 0]
            here = s.eval([0.0], 0)[0, 0]
            if np.linalg.norm(end - here) > 1e-9 * max(1.0, float(np.max(np.abs(end)))):
                raise ValueError(f"segments[{i}]: starts at {here}, not where segment {i - 1} ends ({end})")
        c = np.zeros((2, len(s.breaks) - 1, 2, deg + 1))
        c[0, ..., : s.degree + 1] = s.coeffs
        c[1, ..., : s.degree + 1] = s.right_coeffs
        coeffs.append(c)
        breaks.extend(breaks[-1] + s.breaks[1:])
        gear.append(s.gear)
    both = np.concatenate(coeffs, axis=1)
    return FlatTrajectory(np.array(breaks), both[0], np.concatenate(gear), right_coeffs=both[1])


# ---------------------------------------------------------------------------------------
# limits


@dataclass(frozen=True)
class Limits:
    """Bounds on the magnitudes along a trajectory; ``None`` means unbounded.

    Parameters
    ----------
    v : float, optional
        ``|v|``, m/s.
    omega : float, optional
        ``|omega|``, rad/s.
    wheel_speed : float, optional
        ``|theta_dot_r|`` and ``|theta_dot_l|``, rad/s (eq 11).
    torque : float, optional
        ``|tau_r|`` and ``|tau_l|``, N m.
    """

    v: float | None = None
    omega: float | None = None
    wheel_speed: float | None = None
    torque: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                    or not (math.isfinite(value) and value > 0):
                raise ValueError(f"limits.{f.name} must be a finite positive number or None, got {value!r}")
            object.__setattr__(self, f.name, float(value))

    @classmethod
    def coerce(cls, limits) -> Limits:
        """A :class:`Limits` from ``Limits``, a mapping of its fields, or ``None`` (no limits)."""
        if limits is None:
            return cls()
        if isinstance(limits, Limits):
            return limits
        if isinstance(limits, Mapping):
            known = {f.name for f in fields(cls)}
            for key in limits:
                if key not in known:
                    raise ValueError(f"limits.{key}: unknown limit (expected one of {sorted(known)})")
            return cls(**limits)
        raise ValueError(f"limits: expected Limits, a mapping or None, got {type(limits).__name__}")

    def items(self) -> dict[str, float]:
        """The set bounds, ``{name: value}``."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}


#: how each limited quantity scales under time scaling ``t -> a t``: value ~ a^-power
SCALING_POWER = {"v": 1, "omega": 1, "wheel_speed": 1, "torque": 2}
QUANTITIES = tuple(SCALING_POWER)


@dataclass(frozen=True)
class Peak:
    """Maximum of one quantity over a trajectory."""

    value: float
    time: float
    limit: float | None = None
    index: int | None = None  #: wheel (0 right, 1 left) for wheel speed and torque

    @property
    def ratio(self) -> float:
        """``value / limit`` (0 when unlimited)."""
        return 0.0 if self.limit is None else self.value / self.limit

    @property
    def ok(self) -> bool:
        return self.limit is None or self.value <= self.limit * (1 + 1e-9)


@dataclass(frozen=True)
class LimitReport:
    """Maxima of ``|v|``, ``|omega|``, wheel speeds and torques with their instants."""

    duration: float
    peaks: dict[str, Peak] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(p.ok for p in self.peaks.values())

    @property
    def worst(self) -> tuple[str, float]:
        """Name and ``value / limit`` of the most nearly violated limit (``("", 0)`` if none)."""
        limited = [(k, p.ratio) for k, p in self.peaks.items() if p.limit is not None]
        return max(limited, key=lambda kv: kv[1]) if limited else ("", 0.0)

    def __str__(self) -> str:
        unit = {"v": "m/s", "omega": "rad/s", "wheel_speed": "rad/s", "torque": "N m"}
        lines = ["| quantity | max | at t (s) | limit | ok |", "|---|---|---|---|---|"]
        for k, p in self.peaks.items():
            lim = "-" if p.limit is None else f"{p.limit:.6g}"
            lines.append(f"| {k} ({unit[k]}) | {p.value:.6g} | {p.time:.4f} | {lim} | {'yes' if p.ok else 'NO'} |")
        return "\n".join(lines)


def _quantities(traj: FlatTrajectory, t: np.ndarray, p: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{name: (value, wheel index)}`` of the limited magnitudes at times ``t``."""
    state, torque = traj.states(t, p)
    wheels = np.abs(model.wheel_speeds(state[:, 3], state[:, 4], p))
    tau = np.abs(torque)
    zero = np.zeros(len(t), dtype=int)
    return {
        "v": (np.abs(state[:, 3]), zero),
        "omega": (np.abs(state[:, 4]), zero),
        "wheel_speed": (wheels.max(axis=1), wheels.argmax(axis=1)),
        "torque": (tau.max(axis=1), tau.argmax(axis=1)),
    }


def check_limits(
    traj: FlatTrajectory,
    params: RobotParams | None = None,
    limits=None,
    *,
    samples_per_piece: int = 400,
    candidates: int = 6,
) -> LimitReport:
    """Maxima over the whole trajectory of ``|v|``, ``|omega|``, wheel speeds and torques.

    Not only at sample points: every local maximum of a dense sampling (``samples_per_piece``
    per piece, break points included) that comes within a factor 2 of the sampled maximum
    (at most ``candidates`` of them per quantity) is refined by golden-section search on
    its neighbouring sample interval, to ~1e-10 of the duration.

    Parameters
    ----------
    traj : FlatTrajectory
    params : RobotParams, optional
        Default Table 3.
    limits : Limits or mapping, optional
        Bounds to compare with (``None``: report the maxima only).

    Returns
    -------
    LimitReport
    """
    if not isinstance(traj, FlatTrajectory):
        raise ValueError(f"traj: expected a FlatTrajectory, got {type(traj).__name__}")
    if samples_per_piece < 3:
        raise ValueError("samples_per_piece must be >= 3")
    lim = Limits.coerce(limits)
    p = model.params_array(params)
    t = np.unique(np.concatenate([np.linspace(a, b, samples_per_piece + 1)
                                  for a, b in zip(traj.breaks[:-1], traj.breaks[1:], strict=True)]))
    sampled = _quantities(traj, t, p)
    lo, hi, which = [], [], []
    for name, (vals, _) in sampled.items():
        top = float(np.max(vals))
        padded = np.concatenate([[-np.inf], vals, [-np.inf]])
        local = np.flatnonzero((padded[1:-1] >= padded[:-2]) & (padded[1:-1] >= padded[2:]) & (vals >= 0.5 * top))
        local = local[np.argsort(vals[local])[::-1][:candidates]]
        for i in local:
            lo.append(t[max(i - 1, 0)])
            hi.append(t[min(i + 1, len(t) - 1)])
            which.append(name)
    a, b = np.array(lo), np.array(hi)
    best_t = {name: float(t[np.argmax(v)]) for name, (v, _) in sampled.items()}
    best_v = {name: float(np.max(v)) for name, (v, _) in sampled.items()}
    names = np.array(which)
    if len(a):
        invphi = (math.sqrt(5) - 1) / 2

        def f(x):
            q = _quantities(traj, x, p)
            return np.array([q[n][0][i] for i, n in enumerate(names)])

        c, d = b - invphi * (b - a), a + invphi * (b - a)
        fc, fd = f(c), f(d)
        tol = 1e-10 * traj.duration
        for _ in range(200):
            if np.all(b - a <= tol):
                break
            left = fc >= fd  # the maximum lies in [a, d], else in [c, b]
            a, b = np.where(left, a, c), np.where(left, d, b)
            c_next = np.where(left, b - invphi * (b - a), d)
            d_next = np.where(left, c, a + invphi * (b - a))
            fx = f(np.where(left, c_next, d_next))  # one new point per bracket
            fc, fd = np.where(left, fx, fd), np.where(left, fc, fx)
            c, d = c_next, d_next
        # final evaluation at the bracket midpoints
        xm = (a + b) / 2
        fm = f(xm)
        for i, n in enumerate(names):
            if fm[i] > best_v[n]:
                best_v[n], best_t[n] = float(fm[i]), float(xm[i])
    at = _quantities(traj, np.array([best_t[n] for n in QUANTITIES]), p)
    peaks = {}
    for j, n in enumerate(QUANTITIES):
        idx = int(at[n][1][j]) if n in ("wheel_speed", "torque") else None
        peaks[n] = Peak(float(at[n][0][j]), best_t[n], getattr(lim, n), idx)
    return LimitReport(traj.duration, peaks)


def min_duration(traj: FlatTrajectory, params: RobotParams | None = None, limits=None) -> float:
    """Shortest duration of the same path (``traj.scaled``) that satisfies ``limits``.

    Exact time scaling in flat space: with ``F_a(t) = F(t / a)``, the reduced model has
    no speed-independent forces, so ``v``, ``omega`` and the wheel speeds scale as
    ``1/a`` and the torques (quadratic in ``v``, ``omega``, ``v_dot``, ``omega_dot``, eq 19)
    as ``1/a^2`` at corresponding instants. Hence
    ``a = max(peak_v / v_max, ..., sqrt(peak_tau / tau_max))`` from one :func:`check_limits`
    of ``traj``, and the binding limit is met with equality at its maximum.

    Raises
    ------
    ValueError
        If no limit is given or the trajectory does not move.
    """
    lim = Limits.coerce(limits)
    if not lim.items():
        raise ValueError("limits: at least one limit is needed for a minimum duration")
    report = check_limits(traj, params, lim)
    factors = [report.peaks[n].ratio ** (1.0 / SCALING_POWER[n]) for n in lim.items()]
    a = max(factors)
    if not a > 0:
        raise ValueError("traj: the trajectory does not move, so it has no minimum duration")
    return traj.duration * a


def _quintic_planner(start, goal, duration: float) -> FlatTrajectory:
    """eqs 43-47: quintic in each flat output between the start and goal positions."""
    return thesis_plan(tuple(start[:2]), tuple(goal[:2]), duration)


def _rest_to_rest_planner(start, goal, duration: float) -> FlatTrajectory:
    """The heading-aware rest-to-rest plan (:func:`rest_to_rest`) between two poses."""
    return rest_to_rest(tuple(start), tuple(goal), duration)


#: the one registry of leader planners: name -> ``f(start_pose, goal_pose, duration)``
PLANNERS = {"quintic": _quintic_planner, "rest_to_rest": _rest_to_rest_planner}


def plan_between(planner: str, start, goal, duration: float, plan_start=None) -> FlatTrajectory:
    """The plan of ``planner`` (a :data:`PLANNERS` name) from ``start`` to ``goal`` poses.

    ``plan_start`` (``x, y``) overrides the start position of the plan (the robot may start
    elsewhere, to study an initial tracking error); the start heading is kept.
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner: unknown planner {planner!r} (expected one of {tuple(PLANNERS)})")
    s = (*(plan_start if plan_start is not None else start[:2]), start[2])
    return PLANNERS[planner](s, tuple(goal), duration)
