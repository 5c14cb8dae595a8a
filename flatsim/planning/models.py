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
  ``flat_to_input``; at an instant of rest (``F' = 0``, where those maps are ``0/0``: the
  heading is the direction of ``F'``, the curvature ``F' x F'' / |F'|^3``) the exact one-sided
  limit from the side the motion continues to (below).
- :func:`check_model_limits`: maxima of the model's limited quantities
  (``Model.limit_values``: steering angle, curvature, jack-knife angle, ...) and of the
  magnitude of every state and input (``"v"``, ``"a"``, ``"delta_dot"``, ...), against the
  model's default limits (``Model.limits``) updated by ``limits``.
- :func:`min_duration_model`: exact time scaling. Under ``F_a(t) = F(t / a)`` each quantity
  scales as ``a^-p`` at corresponding instants (``p = 0`` geometric: steering angle,
  curvature, jack-knife angle; ``p = 1`` speeds and rates; ``p = 2`` accelerations); ``p`` is
  measured on the plan scaled by 2. A violated geometric limit is no duration's to fix and
  raises.

Exact states at rest. About a rest instant ``t0`` the plan is a polynomial in ``s = t - t0``,
``F'(t0 + s) = s^k G(s)`` with ``G(0) != 0``, so every map of a model (a composition of
``+ - * /``, powers, ``sqrt``, ``atan``, ``atan2``, ``|.|``, ``sin``, ``cos``, ``tan`` of the jet
rows) is, for ``s > 0`` on the motion side, a quotient of power series in ``s`` whose
singular part cancels when the limit is finite. The model's own CasADi twin of the map
(``Model.casadi_functions()``, the same expression graph as the NumPy map) is therefore
evaluated instruction by instruction on *truncated power series* in ``u = s / h``: the jet
rows are exact polynomials in ``u`` (the piece's Taylor coefficients about ``t0``), sums
drop the leading coefficients that cancel (at most ``REST_TOL`` of the terms that formed
them: round-off of an exact zero), a quotient shifts the order by the divisor's leading
power, ``atan2(y, x)`` is the angle of the leading terms plus the integral of
``(x y' - y x') / (x^2 + y^2)``. The limit is the constant term (zero if the series starts
above order 0; an infinity if below, e.g. a curvature that diverges at the rest). Nothing is
sampled or extrapolated, so the result is the limit itself to round-off for every map of
this package's models: the heading is the direction of the first non-zero derivative of ``F``
(``F^(k+1)(t0)``, with ``(-1)^k`` before ``t0``), the car's steering angle ``atan(L kappa0)`` and
the trailer's hitch angle ``atan(d1 kappa0)`` with ``kappa0`` the limit of the curvature
(``2 (c_m x c_2m) / |c_m|^3``, times ``(-1)^(m-1)`` before ``t0``, in the Taylor coefficients
``c_j`` of ``F`` about ``t0`` when ``c_m`` is the first non-zero one and ``c_(m+1) .. c_(2m-1)`` are
parallel to it; otherwise the curvature diverges there), speeds 0, and rates such as
``delta_dot`` from the next terms. Near a rest at a break point (within ``NEAR_REST`` of the piece) the
maps are summed from the same series at ``t`` (the direct formulas lose ``eps (width / s)^3``
to the cancellation there: ``delta_dot`` of 9e6 rad/s 4e-8 s from a rest; and an instant so
near a rest that ``|F'| <= REST_TOL``, taken as a rest itself, gave a jack-knife angle of 1.15
rad for 0.93). Richardson extrapolation (over ``s = h, h/2, h/4, h/8``,
``h = REST_STEP T``, error ``O(h^4)`` plus the maps' round-off near ``F' = 0``) remains only
where no exact form exists: a map without a CasADi twin (a hand-written ``Model`` such as the
tests' bicycle may give only the NumPy ``limit_values``), an operation outside the list above,
or a limit that is not a power series (a fractional power of ``s``; a plan that does not move
on that side, whose heading is undetermined: the NumPy maps' values come out, NaN where they
divide by zero, as before).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from flatsim.angles import wrap_angle
from flatsim.planning._common import FloatArray, falling
from flatsim.planning.heading_aware import rest_to_rest
from flatsim.planning.limits import LimitReport, Peak, peak_times
from flatsim.planning.series import NoSeries, Series, const, exact, series_eval, series_limit
from flatsim.planning.trajectory import REST_TOL, FlatTrajectory, taylor_shift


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

#: the Richardson step at a rest (the fallback where no exact limit exists), as a fraction of the duration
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


def _rest_side(traj: FlatTrajectory, t0: float) -> float:
    """The side the motion continues to from a rest at ``t0``: +1 after it, -1 before it at the end."""
    return -1.0 if t0 >= traj.duration * (1 - 1e-12) else 1.0


def _richardson_values(m: Model, traj: FlatTrajectory, t0: float, fn: Any) -> FloatArray:
    """One-sided limit at ``t0`` of ``fn(jet)`` by Richardson extrapolation (the fallback, ``O(h^4)``)."""
    T = traj.duration
    side = _rest_side(traj, t0)
    h = REST_STEP * T
    s = h / 2.0 ** np.arange(4)
    jets = traj.eval(np.clip(t0 + side * s, 0.0, T), order=m.flat_order)
    vals = np.asarray(fn(jets), dtype=float)
    unwrapped = np.unwrap(vals, axis=0)  # an angle straddling +-pi (no effect on smooth non-angles)
    out = _richardson(unwrapped)
    moved = np.any(unwrapped != vals, axis=0)
    return np.where(moved, wrap_angle(out), out)


# ---- exact one-sided limits at rest: the model's CasADi maps on truncated power series --------


#: each model's CasADi maps, fetched once (keyed by ``id``; the model is kept so the id stays its own)
_CASADI: dict[int, tuple[Model, dict[str, Any]]] = {}


def _casadi_map(m: Model, which: str) -> Any:
    entry = _CASADI.get(id(m))
    if entry is None or entry[0] is not m:
        entry = _CASADI[id(m)] = (m, dict(m.casadi_functions()))
    return entry[1].get(f"{m.name}_{which}")


def param_vector(m: Model, params: Any) -> FloatArray:
    """``params`` (a dict updating ``default_params``, an array in ``param_names`` order, or None) as
    the vector the CasADi maps take."""
    if hasattr(m, "params_array"):
        return np.asarray(m.params_array(params), dtype=float).reshape(-1)
    names = tuple(m.param_names)
    if params is None or isinstance(params, Mapping):
        values = dict(m.default_params or {}) | dict(params or {})
        return np.array([float(values[k]) for k in names])
    return np.asarray(params, dtype=float).reshape(-1)


def _expansion(traj: FlatTrajectory, t0: float, side: float) -> tuple[FloatArray, float]:
    """Coefficients ``coef (2, deg + 1)`` of ``F(t0 + h u)`` in ``u`` on the side ``side`` of ``t0``, and ``h``.

    ``h = side width / (2 deg)``: the coefficients of a polynomial of degree ``deg`` bounded on
    its piece then fall off (``binomial(deg, i) / (2 deg)^i <= 1 / (2^i i!)``), so one scale per
    series tells a cancellation (``REST_TOL`` of it) from a term; no limit depends on ``h``.
    """
    b = traj.breaks
    k = int(np.clip(np.searchsorted(b, t0, side="right" if side > 0 else "left") - 1, 0, len(b) - 2))
    width = float(b[k + 1] - b[k])
    offset, c = t0 - b[k], traj.coeffs[k]
    if offset > width / 2:  # the expansion about the nearer end, as FlatTrajectory.eval
        offset, c = t0 - b[k + 1], traj.right_coeffs[k]
    deg = traj.degree
    h = side * width / (2 * max(deg, 1))
    shifted = taylor_shift(c, np.array(offset)) if offset != 0 else np.array(c, dtype=float)
    return shifted * h ** np.arange(deg + 1), h


def _rest_jet(traj: FlatTrajectory, t0: float, order: int, side: float) -> tuple[list[Series], int, float]:
    """Rows ``F .. F^(order)`` at ``t = t0 + h u`` as series in ``u`` (column-major, as CasADi's jet
    input) for a rest at ``t0`` (``F'(t0)`` taken as 0), the number of terms kept, and ``h``."""
    coef, h = _expansion(traj, t0, side)
    deg = traj.degree
    coef[:, 1] = 0.0  # t0 is the rest: F'(t0) = 0
    motion = float(np.max(np.abs(coef[:, 1:]))) if deg else 0.0
    for col in range(2):  # leading round-off (below REST_TOL of the motion) is no term: F''(t0) = 0 exactly
        lead = np.flatnonzero(np.abs(coef[col, 1:]) > REST_TOL * motion)
        coef[col, 1:1 + (int(lead[0]) if len(lead) else deg)] = 0.0
    terms = max(48, 3 * (deg + 1))
    rows: list[list[Series]] = [[], []]
    for j in range(order + 1):
        for col in range(2):
            series = np.zeros(terms)
            if j <= deg:
                series[:deg + 1 - j] = coef[col, j:] * np.array([falling(i, j) for i in range(j, deg + 1)]) / h**j
            rows[col].append(exact(0, series))
    return rows[0] + rows[1], terms, h


#: series about rests already evaluated: (model, trajectory, the series and h), by their ids and the rest
_SERIES_CACHE: dict[tuple[Any, ...], tuple[Model, FlatTrajectory, list[Series] | None, float]] = {}


def _rest_series(m: Model, traj: FlatTrajectory, t0: float, side: float, params: Any,
                 maps: tuple[str, ...]) -> tuple[list[Series] | None, float]:
    """The outputs of the model's maps ``maps`` (concatenated) about the rest ``t0`` on the side ``side``
    as series in ``u = (t - t0) / h``, and ``h``; None where no exact form exists (module text)."""
    pvec = param_vector(m, params)
    key = (id(m), id(traj), t0, side, maps, pvec.tobytes())
    hit = _SERIES_CACHE.get(key)
    if hit is not None and hit[0] is m and hit[1] is traj:
        return hit[2], hit[3]
    jet, terms, h = _rest_jet(traj, t0, m.flat_order, side)
    found: list[Series] = []
    out: list[Series] | None = found
    fns = [_casadi_map(m, which) for which in maps]
    try:
        for fn in fns:
            inputs = [jet, [const(float(v), terms) for v in pvec]][:fn.n_in()] if fn is not None else []
            if fn is None or fn.n_in() != len(inputs) or \
                    [fn.nnz_in(i) for i in range(fn.n_in())] != [len(x) for x in inputs]:
                raise NoSeries("no CasADi twin of the map")
            found.extend(series_eval(fn, inputs, terms)[0])
    except NoSeries:
        out = None
    if len(_SERIES_CACHE) >= 64:
        _SERIES_CACHE.pop(next(iter(_SERIES_CACHE)))
    _SERIES_CACHE[key] = (m, traj, out, h)
    return out, h


def _series_at(series: list[Series], u: FloatArray) -> FloatArray:
    """Values ``(len(u), len(series))`` of the series at ``u >= 0`` (the limits at ``u = 0``)."""
    width = max([len(sj.c) for sj in series] + [1])
    coef = np.zeros((width, len(series)))
    vals = np.zeros(len(series))
    for j, sj in enumerate(series):
        coef[:len(sj.c), j], vals[j] = sj.c, sj.val
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = u[:, None] ** vals * np.polynomial.polynomial.polyval(u, coef).T
    out[u == 0] = [series_limit(sj) for sj in series]
    return np.asarray(out, dtype=float)


def _rest_limits(m: Model, traj: FlatTrajectory, t0: float, params: Any, maps: tuple[str, ...]) -> FloatArray | None:
    """Exact one-sided limits at the rest ``t0`` of the model's maps ``maps`` (concatenated), or None
    where no exact form exists (a map without a CasADi twin, or the series fail: see the module text)."""
    series, _ = _rest_series(m, traj, t0, _rest_side(traj, t0), params, maps)
    return None if series is None else _series_at(series, np.zeros(1))[0]


def _rest_values(m: Model, traj: FlatTrajectory, t0: float, params: Any, maps: tuple[str, ...],
                 fn: Any) -> FloatArray:
    """One-sided limit at ``t0`` of the maps ``maps`` (``fn(jet)`` their NumPy values): exact by
    :func:`_rest_limits`, by Richardson extrapolation where no exact form exists."""
    exact = _rest_limits(m, traj, t0, params, maps)
    return exact if exact is not None else _richardson_values(m, traj, t0, fn)


#: within this fraction of a piece from a rest at its end, the maps are summed from their series
#: about the rest (the direct maps lose ~eps (width / s)^3 to cancellation at a distance s)
NEAR_REST = 0.01


def _map_values(m: Model, traj: FlatTrajectory, t: FloatArray, jet: FloatArray, params: Any,
                maps: tuple[str, ...], fn: Any) -> FloatArray:
    """``fn(jet)`` (the NumPy maps ``maps`` at ``t``), with the rests and their neighbourhoods exact.

    Near a break point at which the plan is at rest (its end points for a rest-to-rest plan),
    within ``NEAR_REST`` of the piece, the values are the maps' series about the rest summed at
    ``t`` (the limit at the rest itself); other rest instants (``F' = 0`` inside a piece) take
    :func:`_rest_values`.
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        values = np.array(fn(jet), dtype=float)
    done = np.zeros(len(t), dtype=bool)
    b = traj.breaks
    for k, t0 in enumerate(b.tolist()):
        for side in (-1.0, 1.0):  # at an inner break the motion after it wins
            if (side < 0 and k == 0) or (side > 0 and k == len(b) - 1):
                continue
            width = float(b[k + 1] - b[k]) if side > 0 else float(b[k] - b[k - 1])
            near = (side * (t - t0) >= 0) & (side * (t - t0) <= NEAR_REST * width)
            if not np.any(near):
                continue
            coef, _ = _expansion(traj, t0, side)
            motion = float(np.max(np.abs(coef[:, 1:]))) if traj.degree else 0.0
            if not (motion > 0 and float(np.max(np.abs(coef[:, 1]))) <= REST_TOL * motion):
                continue  # moving through this break
            series, h = _rest_series(m, traj, t0, side, params, maps)
            if series is None:
                continue
            values[near] = _series_at(series, (t[near] - t0) / h)
            done |= near
    for i in np.flatnonzero(_rest_mask(jet) & ~done):
        values[i] = _rest_values(m, traj, float(t[i]), params, maps, fn)
    return values


def _rest_mask(jet: FloatArray) -> np.ndarray:
    scale = max(1.0, float(np.max(np.abs(jet[:, 1])))) if len(jet) else 1.0
    return np.asarray(np.linalg.norm(jet[:, 1], axis=-1) <= REST_TOL * scale)


def model_states(model: str | Model, traj: FlatTrajectory, t: ArrayLike, params: Any = None
                 ) -> tuple[FloatArray, FloatArray]:
    """State ``(len(t), n)`` and inputs ``(len(t), m)`` of ``model`` along ``traj``.

    ``Model.flat_to_state`` / ``flat_to_input`` on the jet (the model's flat parametrisation);
    at rest instants the exact one-sided limit from the side the motion continues to (after
    ``t0``; before it at the end): the model's CasADi maps on the jet as truncated power
    series in the local time, exact for every model of :mod:`flatsim.models` (module text),
    and within ``NEAR_REST`` of such a rest the same series summed at ``t``; Richardson
    extrapolation only where a map has no exact series form.
    Forward gear only: a reverse piece raises (the models' maps give the forward branch).
    """
    m = resolve(model)
    tt = _times(t, "t")
    if np.any(traj.gear_at(tt) < 0):
        raise ValueError("traj: a reverse piece; the model-aware maps are the forward branch (plan forward)")
    jet = traj.eval(tt, order=m.flat_order)
    n = len(m.state_names)
    both = _map_values(m, traj, tt, jet, params, ("flat_to_state", "flat_to_input"),
                       lambda j: np.concatenate(_maps(m, j, params), axis=-1))
    state, inputs = both[:, :n], both[:, n:]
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
        names = list(m.limits)

        def limited(j: FloatArray) -> FloatArray:
            lim = m.limit_values(j, params)
            return np.stack([np.abs(np.asarray(lim[k], dtype=float)) for k in names], axis=-1)

        values: dict[str, FloatArray] = {}
        if names:  # the same exact rests as the state
            lim = np.abs(_map_values(m, traj, t, jet, params, ("limit_values",), limited))
            values = {key: lim[:, i] for i, key in enumerate(names)}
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
