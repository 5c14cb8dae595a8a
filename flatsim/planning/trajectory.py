"""The piecewise-polynomial flat trajectory and the states along it (dissertation section 4.3).

A :class:`FlatTrajectory` is ``F(t) = (x(t), y(t))`` on ``[0, duration]`` with a driving
direction (gear) per piece. States and torques follow from it through the generated
flatness map (eqs 41-42); at instants of rest (``F' = 0``), where that map is singular, the
limits are computed exactly from the polynomial (heading from the first non-vanishing
derivative), and on reverse pieces through :func:`reverse_branch`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from flatsim import model
from flatsim.angles import wrap_angle
from flatsim.model import REST_TOL as REST_TOL
from flatsim.model import ParamsLike
from flatsim.planning._common import FloatArray, IndexArray, check_duration, falling

#: the raw generated flatness map (no rest handling: :meth:`FlatTrajectory.states` does that)
_FLAT_TO_STATE = model.numpy_functions()["flat_to_state"]


def _times(t: ArrayLike, where: str) -> FloatArray:
    """Times as a non-empty finite 1-D float array, or ValueError naming ``t``."""
    try:
        tt = np.atleast_1d(np.asarray(t, dtype=float))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: t must be a number or a 1-D sequence of numbers, got {t!r}") from exc
    if tt.ndim != 1 or tt.size == 0 or not np.all(np.isfinite(tt)):
        raise ValueError(f"{where}: t must be a non-empty finite 1-D sequence of times, got shape {tt.shape}")
    return tt


@dataclass(frozen=True, init=False)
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

    After construction every field is a validated float array (``gear`` and
    ``right_coeffs`` filled in when omitted).
    """

    breaks: FloatArray
    coeffs: FloatArray
    gear: FloatArray
    rest_heading: float
    right_coeffs: FloatArray

    def __init__(
        self,
        breaks: ArrayLike,
        coeffs: ArrayLike,
        gear: ArrayLike | None = None,
        rest_heading: float = 0.0,
        right_coeffs: ArrayLike | None = None,
    ) -> None:
        b = np.asarray(breaks, dtype=float)
        c = np.asarray(coeffs, dtype=float)
        if b.ndim != 1 or len(b) < 2 or b[0] != 0 or np.any(np.diff(b) <= 0):
            raise ValueError("FlatTrajectory.breaks must increase strictly from 0")
        if c.ndim != 3 or c.shape[:2] != (len(b) - 1, 2):
            raise ValueError(f"FlatTrajectory.coeffs must have shape ({len(b) - 1}, 2, degree+1)")
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(c))):
            raise ValueError("FlatTrajectory: breaks and coeffs must be finite")
        g = np.ones(len(b) - 1) if gear is None else np.asarray(gear, dtype=float)
        if g.shape != (len(b) - 1,) or not np.all(np.abs(g) == 1):
            raise ValueError(f"FlatTrajectory.gear must be +1 or -1 per piece, shape ({len(b) - 1},)")
        if not math.isfinite(rest_heading):
            raise ValueError("FlatTrajectory.rest_heading must be finite")
        widths = np.diff(b)
        if right_coeffs is None:
            right = taylor_shift(c, widths[:, None])
        else:
            right = np.asarray(right_coeffs, dtype=float)
            if right.shape != c.shape or not np.all(np.isfinite(right)):
                raise ValueError(f"FlatTrajectory.right_coeffs must be finite with shape {c.shape}")
            # both expansions must describe the same polynomial: compare at the midpoints
            h = widths[:, None] / 2
            n = np.arange(c.shape[-1])
            mid_l = np.sum(c * h[..., None] ** n, axis=-1)
            mid_r = np.sum(right * (-h[..., None]) ** n, axis=-1)
            size = np.sum(np.abs(c) * h[..., None] ** n, axis=-1) + 1.0
            if not np.all(np.abs(mid_l - mid_r) <= 1e-8 * size):  # also refuses overflow (inf, nan)
                raise ValueError("FlatTrajectory.right_coeffs do not describe the same pieces as coeffs")
        object.__setattr__(self, "breaks", b)
        object.__setattr__(self, "coeffs", c)
        object.__setattr__(self, "right_coeffs", right)
        object.__setattr__(self, "gear", g)
        object.__setattr__(self, "rest_heading", float(rest_heading))

    @property
    def duration(self) -> float:
        """Final time ``T`` (the trajectory starts at ``t = 0``)."""
        return float(self.breaks[-1])

    @property
    def degree(self) -> int:
        """Polynomial degree of the pieces (the last axis of ``coeffs`` minus one)."""
        return int(self.coeffs.shape[-1] - 1)

    def _locate(self, t: FloatArray) -> tuple[IndexArray, FloatArray]:
        T = self.duration
        if np.any(t < -1e-9 * max(T, 1)) or np.any(t > T * (1 + 1e-9)):
            raise ValueError(f"FlatTrajectory: t must lie in [0, {T}], got [{np.min(t)}, {np.max(t)}]")
        t = np.clip(t, 0.0, T)
        k = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, len(self.breaks) - 2)
        return k, t - self.breaks[k]

    def _local(self, t: FloatArray) -> tuple[IndexArray, FloatArray, FloatArray]:
        """Piece index, coefficients and local time of the nearer expansion for each time."""
        k, s = self._locate(t)
        right = s > (self.breaks[k + 1] - self.breaks[k]) / 2
        c = np.where(right[:, None, None], self.right_coeffs[k], self.coeffs[k])
        return k, c, np.where(right, t - self.breaks[k + 1], s)

    def eval(self, t: ArrayLike, order: int = 4) -> FloatArray:
        """``F`` and its derivatives: array ``(len(t), order + 1, 2)`` (rows F, F', ...).

        Raises
        ------
        ValueError
            For empty, non-finite or out-of-range times ``t`` or a negative ``order``.
        """
        tt = _times(t, "FlatTrajectory.eval")
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
            raise ValueError(f"FlatTrajectory.eval: order must be an integer >= 0, got {order!r}")
        k, c, s = self._local(tt)  # c: (n, 2, deg+1)
        out = np.zeros((len(tt), order + 1, 2))
        n = np.arange(self.degree + 1)
        for j in range(min(order, self.degree) + 1):
            # d^j/ds^j s^n = n!/(n-j)! s^(n-j)
            fall = np.array([falling(int(i), j) for i in n])
            with np.errstate(invalid="ignore"):
                powers = np.where(n >= j, s[:, None] ** np.maximum(n - j, 0), 0.0)
            out[:, j] = np.einsum("tin,tn->ti", c, fall * powers)
        return out

    def scaled(self, duration: float) -> FlatTrajectory:
        """The same path traversed in ``duration`` (exact time scaling in flat space).

        ``F_new(t) = F(t / a)`` with ``a = duration / self.duration``: speeds scale by
        ``1/a``, accelerations and (for this model, eq 19) torques by ``1/a^2``.
        """
        a = check_duration(duration) / self.duration
        n = np.arange(self.degree + 1)
        with np.errstate(all="ignore"):
            coeffs, right = self.coeffs / a**n, self.right_coeffs / a**n
            span = np.float64(np.max(np.diff(self.breaks)) * a / 2) ** self.degree
        tiny = np.finfo(float).tiny
        lost = ((np.abs(self.coeffs) >= tiny) & (np.abs(coeffs) < tiny)) | ~np.isfinite(coeffs)
        if np.any(lost) or not np.all(np.isfinite(right)) or not np.isfinite(span):
            raise ValueError(f"duration: {duration!r} s is outside the range where this plan's polynomial "
                             f"(degree {self.degree}) is representable in float64")
        return FlatTrajectory(self.breaks * a, coeffs, self.gear, self.rest_heading, right)

    def gear_at(self, t: ArrayLike) -> FloatArray:
        """Gear (+1 forward, -1 reverse) of the piece containing each time."""
        k, _ = self._locate(_times(t, "FlatTrajectory.gear_at"))
        return self.gear[k]

    def states(self, t: ArrayLike, params: ParamsLike | None = None) -> tuple[FloatArray, FloatArray]:
        """Torque-model state ``(len(t), 5)`` and torques ``(len(t), 2)`` along the plan.

        Through the generated ``flat_to_state`` (eqs 41-42, forward branch); on reverse
        pieces the branch ``theta + pi, v -> -v`` with the torques recomputed by the
        generated ``dynamics`` / ``inverse_dynamics``; at rest instants the exact limits
        (:func:`flatsim.model.rest_limit`: heading from the first non-vanishing derivative,
        finite omega and torque). Headings are wrapped to ``(-pi, pi]``
        (:func:`flatsim.angles.wrap_angle`).

        Raises
        ------
        ValueError
            For empty, non-finite or out-of-range times ``t``, bad ``params``, or a plan
            whose polynomial overflows float64 there (a state that is not finite).
        """
        tt = _times(t, "FlatTrajectory.states")
        p = model.params_array(params)
        jet = self.eval(tt, order=4)
        scale = max(1.0, float(np.max(np.abs(jet[:, 1]))))
        rest = np.linalg.norm(jet[:, 1], axis=-1) <= REST_TOL * scale
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            state, torque = _FLAT_TO_STATE(jet[:, :4], p)
        reverse = (self.gear_at(tt) < 0) & ~rest
        if np.any(reverse):
            state[reverse], torque[reverse] = reverse_branch(state[reverse], torque[reverse], p)
        for i in np.flatnonzero(rest):
            state[i], torque[i] = self._rest_limit(float(tt[i]), p)
        state[:, 2] = wrap_angle(state[:, 2])
        finite = np.all(np.isfinite(state), axis=1) & np.all(np.isfinite(torque), axis=1)
        if not np.all(finite):
            bad = float(tt[np.flatnonzero(~finite)[0]])
            raise ValueError(
                f"FlatTrajectory.states: the state at t = {bad} is not finite: the plan's polynomial "
                f"(degree {self.degree}, duration {self.duration}) overflows float64 there"
            )
        return state, torque

    def _rest_limit(self, t: float, p: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Exact state and torque at a rest instant ``t`` from the local Taylor expansion.

        The motion continues after ``t`` (before it at ``t = T``): that side and the piece's
        gear go to :func:`flatsim.model.rest_limit` with every Taylor coefficient of ``F'``
        (the polynomial is complete); a trajectory constant near ``t`` stands still with
        ``rest_heading``.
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
        rows = []
        for j in range(deg):
            dj = sum(c[:, n] * falling(n, j + 1) * s0 ** (n - j - 1) for n in range(j + 1, deg + 1))
            rows.append(dj / falling(j, j) if j else dj)
        taylor = np.array(rows).reshape(-1, 2)  # (deg, 2)
        scale = max(1.0, float(np.max(np.abs(taylor)))) if len(taylor) else 1.0
        F = self.eval(np.array([t]), order=0)[0, 0]
        if not any(np.linalg.norm(taylor[j]) > REST_TOL * scale for j in range(1, deg)):
            still = np.array([F[0], F[1], self.rest_heading, 0.0, 0.0])  # constant near t: stand still
            return still, model.inverse_dynamics(still, np.zeros(2), p)
        heading, omega, omega_dot, v_dot, _ = model.rest_limit(taylor, 3, side=side, gear=gear, complete=True)
        state = np.array([F[0], F[1], heading, 0.0, omega])
        return state, model.inverse_dynamics(state, np.array([v_dot, omega_dot]), p)


def reverse_branch(state: ArrayLike, torque: ArrayLike,
                   params: ParamsLike | None = None) -> tuple[FloatArray, FloatArray]:
    """Reverse-gear state and torques from the forward-branch ones of the same flat jet.

    ``theta -> theta + pi``, ``v -> -v``, ``omega`` unchanged, ``v_dot -> -v_dot``; the
    rates come from the generated ``dynamics`` (eq 19) and the torques from
    ``inverse_dynamics``. Headings wrapped to ``(-pi, pi]``.
    """
    p = model.params_array(params)
    rates = model.dynamics(state, torque, p)[..., 3:5]
    out = np.array(state, dtype=float, copy=True)
    out[..., 2] = wrap_angle(out[..., 2] + np.pi)
    out[..., 3] = -out[..., 3]
    rates_rev = np.stack([-rates[..., 0], rates[..., 1]], axis=-1)
    return out, model.inverse_dynamics(out, rates_rev, p)


def taylor_shift(coeffs: ArrayLike, h: ArrayLike) -> FloatArray:
    """Coefficients (last axis, lowest first) of ``q(u) = p(u + h)``."""
    c = np.asarray(coeffs, dtype=float)
    hh = np.asarray(h, dtype=float)[..., None]
    deg = c.shape[-1] - 1
    out = np.zeros_like(c)
    for m in range(deg + 1):
        for n in range(m, deg + 1):
            out[..., m] += c[..., n] * math.comb(n, m) * hh[..., 0] ** (n - m)
    return out
