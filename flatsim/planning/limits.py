"""Limits along a trajectory: speeds, wheel speeds (eq 11) and wheel torques (eq 19).

:func:`check_limits` finds the maxima of ``|v|``, ``|omega|``, wheel speeds and wheel
torques over the whole trajectory (dense sampling refined by golden-section search), and
:func:`min_duration` the shortest duration of the same path that respects them, by exact
time scaling in flat space.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import TypeAlias

import numpy as np

from flatsim import model
from flatsim.model import ParamsLike
from flatsim.planning._common import FloatArray
from flatsim.planning.trajectory import FlatTrajectory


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
    def coerce(cls, limits: LimitsLike) -> Limits:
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
        out: dict[str, float] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = value
        return out


#: what the planners accept as limits: a :class:`Limits`, a mapping of its fields, or None
LimitsLike: TypeAlias = Limits | Mapping[str, float | None] | None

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
        """Whether the maximum is within its limit (to a relative 1e-9)."""
        return self.limit is None or self.value <= self.limit * (1 + 1e-9)


@dataclass(frozen=True)
class LimitReport:
    """Maxima of ``|v|``, ``|omega|``, wheel speeds and torques with their instants."""

    duration: float
    peaks: dict[str, Peak] = field(default_factory=dict)
    #: units of quantities beyond the differential drive's (model-aware reports)
    units: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether every peak is within its limit."""
        return all(p.ok for p in self.peaks.values())

    @property
    def worst(self) -> tuple[str, float]:
        """Name and ``value / limit`` of the most nearly violated limit (``("", 0)`` if none)."""
        limited = [(k, p.ratio) for k, p in self.peaks.items() if p.limit is not None]
        return max(limited, key=lambda kv: kv[1]) if limited else ("", 0.0)

    def __str__(self) -> str:
        unit = {"v": "m/s", "omega": "rad/s", "wheel_speed": "rad/s", "torque": "N m", **self.units}
        lines = ["| quantity | max | at t (s) | limit | ok |", "|---|---|---|---|---|"]
        for k, p in self.peaks.items():
            lim = "-" if p.limit is None else f"{p.limit:.6g}"
            ok = "yes" if p.ok else "NO"
            lines.append(f"| {k} ({unit.get(k, '-')}) | {p.value:.6g} | {p.time:.4f} | {lim} | {ok} |")
        return "\n".join(lines)


def _quantities(traj: FlatTrajectory, t: FloatArray, p: FloatArray) -> dict[str, tuple[FloatArray, FloatArray]]:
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


def peak_times(
    traj: FlatTrajectory,
    quantities: Callable[[FloatArray], Mapping[str, FloatArray]],
    *,
    samples_per_piece: int = 400,
    candidates: int = 6,
) -> tuple[dict[str, float], dict[str, float]]:
    """Instants and values of the maxima over ``traj`` of each quantity ``quantities(t)`` returns.

    ``quantities`` maps times ``(n,)`` to ``{name: values (n,)}``. Every local maximum of a
    dense sampling (``samples_per_piece`` per piece, break points included) within a factor
    2 of the sampled maximum (at most ``candidates`` per quantity) is refined by
    golden-section search on its neighbouring sample interval, to ~1e-10 of the duration.
    Used by :func:`check_limits` and the model-aware
    :func:`flatsim.planning.models.check_model_limits`.
    """
    if samples_per_piece < 3:
        raise ValueError("samples_per_piece must be >= 3")
    t = np.unique(np.concatenate([np.linspace(a, b, samples_per_piece + 1)
                                  for a, b in zip(traj.breaks[:-1], traj.breaks[1:], strict=True)]))
    sampled = dict(quantities(t))
    lo, hi, which = [], [], []
    for name, vals in sampled.items():
        top = float(np.max(vals))
        padded = np.concatenate([[-np.inf], vals, [-np.inf]])
        local = np.flatnonzero((padded[1:-1] >= padded[:-2]) & (padded[1:-1] >= padded[2:]) & (vals >= 0.5 * top))
        local = local[np.argsort(vals[local])[::-1][:candidates]]
        for i in local.tolist():
            lo.append(t[max(i - 1, 0)])
            hi.append(t[min(i + 1, len(t) - 1)])
            which.append(name)
    a, b = np.array(lo), np.array(hi)
    best_t = {name: float(t[np.argmax(v)]) for name, v in sampled.items()}
    best_v = {name: float(np.max(v)) for name, v in sampled.items()}
    names = np.array(which)
    if len(a):
        invphi = (math.sqrt(5) - 1) / 2

        def f(x: FloatArray) -> FloatArray:
            q = quantities(x)
            return np.array([q[n][i] for i, n in enumerate(names)])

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
    return best_t, best_v


def check_limits(
    traj: FlatTrajectory,
    params: ParamsLike | None = None,
    limits: LimitsLike = None,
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
    lim = Limits.coerce(limits)
    p = model.params_array(params)
    best_t, _ = peak_times(traj, lambda x: {n: v for n, (v, _) in _quantities(traj, x, p).items()},
                           samples_per_piece=samples_per_piece, candidates=candidates)
    at = _quantities(traj, np.array([best_t[n] for n in QUANTITIES]), p)
    peaks = {}
    for j, n in enumerate(QUANTITIES):
        idx = int(at[n][1][j]) if n in ("wheel_speed", "torque") else None
        peaks[n] = Peak(float(at[n][0][j]), best_t[n], getattr(lim, n), idx)
    return LimitReport(traj.duration, peaks)


def min_duration(traj: FlatTrajectory, params: ParamsLike | None = None, limits: LimitsLike = None) -> float:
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
    factors = [float(report.peaks[n].ratio ** (1.0 / SCALING_POWER[n])) for n in lim.items()]
    a = max(factors)
    if not a > 0:
        raise ValueError("traj: the trajectory does not move, so it has no minimum duration")
    return traj.duration * a
