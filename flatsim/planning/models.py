"""Model-aware planning: rest-to-rest plans, states along them, limits and time scaling for any
model of :mod:`flatsim.models` (issue 16, item 3).

The differential-drive entry points (:func:`~flatsim.planning.rest_to_rest`,
:func:`~flatsim.planning.check_limits`, :func:`~flatsim.planning.min_duration`) are unchanged;
these take the model (a name or a ``Model``) first:

- :func:`plan_rest_to_rest`: the heading-aware path of :func:`~flatsim.planning.rest_to_rest`
  (cubic Hermite path, quintic time law). For every model of the package the flat output
  is an axle midpoint whose velocity is along that body's heading (the diffdrive's axle,
  the car's rear axle, the trailer's axle), so the requested headings are those of the
  body carrying the flat output, met exactly because ``F'''`` at rest is along them.
- :func:`model_states`: state and inputs along a plan through ``Model.flat_to_state`` and
  ``flat_to_input``; at an instant of rest (``F' = 0``, where those maps divide by
  ``|F'|``) the one-sided limit from the side the motion continues to (Richardson
  extrapolation over ``s = h, h/2, h/4, h/8``, ``h = 1e-3 T``, error ``O(h^4)``).
- :func:`check_model_limits`: maxima of the model's limited quantities
  (``Model.limit_values``: steering angle, curvature, jack-knife angle, ...) and of the
  magnitude of every state and input (``"v"``, ``"a"``, ``"delta_dot"``, ...), against the
  model's default limits (``Model.limits``) updated by ``limits``.
- :func:`min_duration_model`: exact time scaling. Under ``F_a(t) = F(t / a)`` each quantity
  scales as ``a^-p`` at corresponding instants (``p = 0`` geometric: steering angle,
  curvature, jack-knife angle; ``p = 1`` speeds and rates; ``p = 2`` accelerations); ``p`` is
  measured on the plan scaled by 2. A violated geometric limit is no duration's to fix and
  raises.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from flatsim.angles import wrap_angle
from flatsim.planning._common import FloatArray
from flatsim.planning.heading_aware import rest_to_rest
from flatsim.planning.limits import LimitReport, Peak, peak_times
from flatsim.planning.trajectory import REST_TOL, FlatTrajectory


class Model(Protocol):
    """What the model-aware runtime uses of a ``flatsim.models.Model`` (the interface of issue 16).

    Maps broadcast over leading batch axes; ``params`` a dict, an array in ``param_names``
    order, or None for the defaults. Jets are ``(..., K + 1, 2)``, ``K = flat_order``.
    """

    @property
    def name(self) -> str: ...

    @property
    def state_names(self) -> tuple[str, ...]: ...

    @property
    def input_names(self) -> tuple[str, ...]: ...

    @property
    def param_names(self) -> tuple[str, ...]: ...

    @property
    def default_params(self) -> dict[str, float]: ...

    @property
    def flat_order(self) -> int: ...

    @property
    def relative_degree(self) -> int: ...

    @property
    def limits(self) -> dict[str, float]: ...


    def dynamics(self, state: Any, inputs: Any, params: Any = None) -> Any: ...

    def flat_to_state(self, jet: Any, params: Any = None) -> Any: ...

    def flat_to_input(self, jet: Any, params: Any = None) -> Any: ...

    def state_to_flat(self, state: Any, params: Any = None) -> Any: ...

    def limit_values(self, jet: Any, params: Any = None) -> dict[str, Any]: ...

    def state_to_jet(self, state: Any, params: Any = None) -> Any: ...

    def decouple(self, state: Any, w: Any, params: Any = None, *, epsilon: float = 0.0) -> Any: ...

    def casadi_functions(self) -> dict[str, Any]: ...

#: the Richardson step at a rest, as a fraction of the duration
REST_STEP = 1e-3


def _times(t: ArrayLike, where: str) -> FloatArray:
    """Times ``t`` as a non-empty finite 1-d array (``FlatTrajectory.eval`` checks the range)."""
    tt = np.atleast_1d(np.asarray(t, dtype=float)).reshape(-1)
    if not len(tt) or not np.all(np.isfinite(tt)):
        raise ValueError(f"{where}: expected finite times, got {t!r}")
    return tt


def model_names() -> list[str]:
    """The robot models a scenario or an export may name (:func:`flatsim.models.names`)."""
    from flatsim import models

    return list(models.names())


def resolve(model: str | Model) -> Model:
    """The ``Model`` named ``model`` (:func:`flatsim.models.get`), or ``model`` itself."""
    if not isinstance(model, str):
        return model
    from flatsim import models

    found: Model = models.get(model)
    return found


def model_jet(model: str | Model, traj: FlatTrajectory, t: ArrayLike) -> FloatArray:
    """Rows ``F .. F^(K)`` ``(len(t), K + 1, 2)`` of ``traj`` at ``t``, ``K = Model.flat_order``."""
    return traj.eval(_times(t, "t"), order=resolve(model).flat_order)


def _maps(m: Model, jet: FloatArray, params: Any) -> tuple[FloatArray, FloatArray]:
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        return np.asarray(m.flat_to_state(jet, params), dtype=float), np.asarray(m.flat_to_input(jet, params),
                                                                                 dtype=float)


def _richardson(samples: FloatArray) -> FloatArray:
    """The limit at ``s = 0`` of values at ``s = h, h/2, h/4, ...`` (axis 0), smooth in ``s``."""
    table = [samples[i] for i in range(len(samples))]
    for level in range(1, len(samples)):
        table = [(2**level * table[i + 1] - table[i]) / (2**level - 1) for i in range(len(table) - 1)]
    return np.asarray(table[0])


def _rest_values(m: Model, traj: FlatTrajectory, t0: float, params: Any, fn: Any) -> FloatArray:
    """One-sided limit at ``t0`` of ``fn(jet)`` (from after ``t0``; before it at the end)."""
    T = traj.duration
    side = -1.0 if t0 >= T * (1 - 1e-12) else 1.0
    h = REST_STEP * T
    s = h / 2.0 ** np.arange(4)
    jets = traj.eval(np.clip(t0 + side * s, 0.0, T), order=m.flat_order)
    vals = np.asarray(fn(jets), dtype=float)
    unwrapped = np.unwrap(vals, axis=0)  # an angle straddling +-pi (no effect on smooth non-angles)
    out = _richardson(unwrapped)
    moved = np.any(unwrapped != vals, axis=0)
    return np.where(moved, wrap_angle(out), out)


def _rest_mask(jet: FloatArray) -> np.ndarray:
    scale = max(1.0, float(np.max(np.abs(jet[:, 1])))) if len(jet) else 1.0
    return np.asarray(np.linalg.norm(jet[:, 1], axis=-1) <= REST_TOL * scale)


def model_states(model: str | Model, traj: FlatTrajectory, t: ArrayLike, params: Any = None
                 ) -> tuple[FloatArray, FloatArray]:
    """State ``(len(t), n)`` and inputs ``(len(t), m)`` of ``model`` along ``traj``.

    ``Model.flat_to_state`` / ``flat_to_input`` on the jet (the model's flat parametrisation);
    at rest instants the one-sided limit (Richardson extrapolation, see the module text).
    Forward gear only: a reverse piece raises (the models' maps give the forward branch).
    """
    m = resolve(model)
    tt = _times(t, "t")
    if np.any(traj.gear_at(tt) < 0):
        raise ValueError("traj: a reverse piece; the model-aware maps are the forward branch (plan forward)")
    jet = traj.eval(tt, order=m.flat_order)
    state, inputs = _maps(m, jet, params)
    n = state.shape[-1]
    for i in np.flatnonzero(_rest_mask(jet)):
        both = _rest_values(m, traj, float(tt[i]), params, lambda j: np.concatenate(_maps(m, j, params), axis=-1))
        state[i], inputs[i] = both[:n], both[n:]
    return state, inputs


def plan_rest_to_rest(model: str | Model, start: ArrayLike, goal: ArrayLike, duration: float | None,
                      params: Any = None, *, limits: Mapping[str, float] | None = None, direction: str = "forward",
                      tangent_scale: float = 1.0) -> FlatTrajectory:
    """Rest-to-rest plan of ``model`` from pose ``start`` to ``goal`` with their headings met exactly.

    Poses are ``(x, y, theta)`` of the flat output (the axle midpoint of the body that carries
    it) and that body's heading. The path is :func:`flatsim.planning.rest_to_rest`'s (the eq 47
    time law made heading-aware); ``duration=None`` gives the shortest one meeting the model's
    limits updated by ``limits`` (:func:`min_duration_model`). Forward only by default: the
    model maps give the forward branch.
    """
    m = resolve(model)
    traj = rest_to_rest(start, goal, 1.0 if duration is None else duration, direction=direction,
                        tangent_scale=tangent_scale)
    if duration is None:
        traj = traj.scaled(min_duration_model(m, traj, params, limits))
    return traj


def limit_bounds(m: Model, limits: Mapping[str, float] | None) -> dict[str, float]:
    """``Model.limits`` updated by ``limits`` (keys: limit, state or input names; finite, > 0)."""
    bounds = {k: float(v) for k, v in m.limits.items()}
    known = set(bounds) | set(m.state_names) | set(m.input_names)
    for key, value in (limits or {}).items():
        if key not in known:
            raise ValueError(f"limits.{key}: unknown limit of model {m.name} (expected one of {sorted(known)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise ValueError(f"limits.{key} must be a finite positive number, got {value!r}")
        bounds[key] = float(value)
    return bounds


def _quantities_fn(m: Model, traj: FlatTrajectory, params: Any) -> Any:
    def quantities(t: FloatArray) -> dict[str, FloatArray]:
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # rest instants: replaced below
            return _quantities(t)

    def _quantities(t: FloatArray) -> dict[str, FloatArray]:
        state, inputs = model_states(m, traj, t, params)
        jet = traj.eval(t, order=m.flat_order)
        values = {k: np.abs(np.asarray(v, dtype=float)) for k, v in m.limit_values(jet, params).items()}
        names = list(values)

        def limited(j: FloatArray) -> FloatArray:
            return np.stack([np.abs(m.limit_values(j, params)[k]) for k in names], axis=-1)

        for i in np.flatnonzero(_rest_mask(jet)) if names else ():  # the same one-sided limit as the state
            lim = _rest_values(m, traj, float(t[i]), params, limited)
            for key, v in zip(names, lim, strict=True):
                values[key][i] = v
        for col, name in enumerate(m.state_names):
            values.setdefault(name, np.abs(state[:, col]))
        for col, name in enumerate(m.input_names):
            values.setdefault(name, np.abs(inputs[:, col]))
        return values
    return quantities


def check_model_limits(model: str | Model, traj: FlatTrajectory, params: Any = None,
                       limits: Mapping[str, float] | None = None, *, samples_per_piece: int = 400) -> LimitReport:
    """Maxima along ``traj`` of ``model``'s limited quantities, against its limits.

    Quantities: ``Model.limit_values`` (e.g. ``|delta|``, ``|curvature|``, the jack-knife
    angle) and the magnitude of every state and input by name. Bounds: ``Model.limits``
    updated by ``limits`` (keys: those names). Maxima are refined as in
    :func:`flatsim.planning.check_limits`.
    """
    m = resolve(model)
    if not isinstance(traj, FlatTrajectory):
        raise ValueError(f"traj: expected a FlatTrajectory, got {type(traj).__name__}")
    bounds = limit_bounds(m, limits)
    best_t, best_v = peak_times(traj, _quantities_fn(m, traj, params), samples_per_piece=samples_per_piece)
    peaks = {k: Peak(best_v[k], best_t[k], bounds.get(k)) for k in best_t}
    return LimitReport(traj.duration, peaks)


def scaling_powers(model: str | Model, traj: FlatTrajectory, params: Any = None,
                   report: LimitReport | None = None) -> dict[str, int]:
    """``p`` per quantity: under ``F_a(t) = F(t / a)`` the value at ``a t`` is ``a^-p`` times that at ``t``.

    Measured at each peak instant on the plan scaled by 2 (an integer for the homogeneous
    quantities of a flat parametrisation: 0 geometric, 1 speeds, 2 accelerations).
    """
    m = resolve(model)
    rep = report or check_model_limits(m, traj, params)
    slow = _quantities_fn(m, traj.scaled(2 * traj.duration), params)
    powers = {}
    for k, peak in rep.peaks.items():
        if peak.limit is None and report is not None:
            continue  # only the bounded quantities matter to min_duration_model
        if peak.value <= 1e-12:
            powers[k] = 0
            continue
        ratio = float(slow(np.array([2 * peak.time]))[k][0]) / peak.value
        p = -math.log2(ratio) if ratio > 0 else math.inf
        if not (math.isfinite(p) and abs(p - round(p)) < 1e-6):
            raise ValueError(f"limits.{k}: not homogeneous under time scaling (ratio {ratio:.6g}); "
                             "min_duration cannot scale it")
        powers[k] = round(p)
    return powers


def min_duration_model(model: str | Model, traj: FlatTrajectory, params: Any = None,
                       limits: Mapping[str, float] | None = None) -> float:
    """Shortest duration of ``traj``'s path (``traj.scaled``) meeting ``model``'s limits.

    ``a = max_k (peak_k / bound_k)^(1 / p_k)`` over the bounded quantities with ``p_k > 0``
    (:func:`scaling_powers`): the binding limit is then met with equality at its maximum.
    Geometric limits (``p = 0``) do not change with the duration: they are checked and a
    violated one raises.

    Raises
    ------
    ValueError
        If no bound scales with the duration, or a geometric bound is violated by the path.
    """
    m = resolve(model)
    report = check_model_limits(m, traj, params, limits)
    powers = scaling_powers(m, traj, params, report)
    factors = []
    for k, peak in report.peaks.items():
        if peak.limit is None:
            continue
        if powers[k] == 0:
            if not peak.ok:
                raise ValueError(f"limits.{k}: {peak.value:.6g} > {peak.limit:.6g} at t = {peak.time:.4g} s on this "
                                 "path whatever the duration (a geometric limit); plan a wider path")
            continue
        factors.append(peak.ratio ** (1.0 / powers[k]))
    if not factors:
        raise ValueError("limits: no limit that scales with the duration (give a speed, rate or acceleration, "
                         f"e.g. {m.state_names[-1]!r} or an input name)")
    a = float(max(factors))
    if not a > 0:
        raise ValueError("traj: the trajectory does not move, so it has no minimum duration")
    return traj.duration * a
