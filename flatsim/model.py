"""The robot model, through the generated code only.

Thin wrappers over ``generated/numpy_model.py`` (emitted by ``make derive``) that accept
:class:`~flatsim.params.RobotParams` or raw parameter arrays, validate shapes, and
broadcast over leading batch axes. No SymPy at import or run time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache
from typing import TYPE_CHECKING, Protocol, TypeAlias

import numpy as np
import numpy.typing as npt

from flatsim._generated import numpy_model as _generated_numpy
from flatsim.angles import wrap_angle
from flatsim.params import RobotParams

if TYPE_CHECKING:
    import casadi as ca

#: a float array; batch axes lead, one robot's quantities are the last axis (or two, for jets)
FloatArray: TypeAlias = npt.NDArray[np.float64]
#: model parameters: RobotParams, or ``[m, I, b, d, r]`` as an array ``(..., 5)``
ParamsLike: TypeAlias = RobotParams | npt.ArrayLike
#: a raw generated NumPy map: arrays in, one array (or a tuple of arrays) out
GeneratedMap: TypeAlias = Callable[..., "FloatArray | tuple[FloatArray, ...]"]


class _GeneratedNumpyModel(Protocol):
    """The signatures of ``generated/numpy_model.py`` (emitted untyped by ``make derive``)."""

    __all__: list[str]

    def dynamics(self, state: FloatArray, torque: FloatArray, params: FloatArray, /) -> FloatArray: ...

    def inverse_dynamics(self, state: FloatArray, rates: FloatArray, params: FloatArray, /) -> FloatArray: ...

    def constraint_force(self, state: FloatArray, torque: FloatArray, params: FloatArray, /) -> FloatArray: ...

    def wheel_speeds(self, v_bar: FloatArray, params: FloatArray, /) -> FloatArray: ...

    def flat_to_state(self, flat: FloatArray, params: FloatArray, /) -> tuple[FloatArray, FloatArray]: ...

    def state_to_flat(self, state: FloatArray, torque: FloatArray, params: FloatArray, /) -> FloatArray: ...

    def kin_dynamics(self, state: FloatArray, inputs: FloatArray, /) -> FloatArray: ...

    def kin_flat_to_state(self, flat: FloatArray, /) -> tuple[FloatArray, FloatArray]: ...

    def kin_state_to_flat(self, state: FloatArray, inputs: FloatArray, /) -> FloatArray: ...

    def kin_decouple(self, state: FloatArray, delta: FloatArray, epsilon: FloatArray, /) -> FloatArray: ...

    def kin_decouple_rate(self, state: FloatArray, delta: FloatArray, delta_dot: FloatArray, epsilon: FloatArray,
                          /) -> FloatArray: ...

    def torque_decouple(self, state: FloatArray, a: FloatArray, mu: FloatArray, epsilon: FloatArray,
                        /) -> FloatArray: ...

    def formation_reference(self, leader_flat: FloatArray, leader_heading: FloatArray, l_phi: FloatArray,
                            /) -> FloatArray: ...

    def formation_reference_flat(self, leader_flat: FloatArray, l_phi: FloatArray, /) -> FloatArray: ...

    def formation_measure(self, leader_pose: FloatArray, follower_position: FloatArray, /) -> FloatArray: ...


#: the generated module, seen through its signatures (the module itself carries no annotations)
_gen: _GeneratedNumpyModel = _generated_numpy


#: ``|F'|`` (m/s) at or below which an instant counts as rest, where the flatness map divides
#: by ``|F'|``; a higher row counts as non-zero above ``REST_TOL`` times the jet's scale
REST_TOL = 1e-9

#: the parameter vector's names, in order (only ``d`` may be zero)
_PARAM_NAMES = ("m", "I", "b", "d", "r")


def params_array(params: ParamsLike | None) -> FloatArray:
    """``[m, I, b, d, r]`` from RobotParams (default Table 3) or an array ``(..., 5)``.

    A raw array is validated like :class:`~flatsim.params.RobotParams` (finite; ``m``, ``I``,
    ``b``, ``r`` > 0 and ``d`` >= 0): the generated maps divide by ``m``, ``r``, ``b`` and
    ``I + m d^2``, so a zero would come back as ``inf``.

    Raises
    ------
    ValueError
        Naming the parameter, for a wrong shape, a non-finite or a non-positive value.
    """
    if params is None:
        return RobotParams().as_array()
    if isinstance(params, RobotParams):
        return params.as_array()
    try:
        arr = np.asarray(params, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"params: expected RobotParams or numbers [m, I, b, d, r], got {params!r}") from exc
    if arr.shape[-1:] != (5,):
        raise ValueError(f"params: expected shape (..., 5) [m, I, b, d, r], got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = _PARAM_NAMES[int(np.flatnonzero(~np.all(np.isfinite(arr.reshape(-1, 5)), axis=0))[0])]
        raise ValueError(f"params.{bad} must be finite, got {arr[..., _PARAM_NAMES.index(bad)]}")
    low = arr.reshape(-1, 5).min(axis=0)
    for i, name in enumerate(_PARAM_NAMES):
        if name == "d" and low[i] < 0:
            raise ValueError(f"params.d must be >= 0, got {float(low[i])!r}")
        if name != "d" and low[i] <= 0:
            raise ValueError(f"params.{name} must be > 0, got {float(low[i])!r}")
    return arr


def _last(name: str, a: npt.ArrayLike, n: int) -> FloatArray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected numbers of shape (..., {n}), got {a!r}") from exc
    if arr.ndim < 1 or arr.shape[-1] != n:
        raise ValueError(f"{name}: expected shape (..., {n}), got {arr.shape}")
    return arr


def _jet(name: str, a: npt.ArrayLike, rows: int) -> FloatArray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected numbers of shape (..., {rows}, 2), got {a!r}") from exc
    if arr.ndim < 2 or arr.shape[-1] != 2 or arr.shape[-2] < rows:
        raise ValueError(f"{name}: expected shape (..., {rows}, 2) (rows F, F', ...), got {arr.shape}")
    return arr


def _batch(**arrays: tuple[FloatArray, int]) -> None:
    """Check that the batch (leading) shapes of ``name=(array, core_ndim)`` broadcast, naming them."""
    shapes = {name: a.shape[: a.ndim - core] for name, (a, core) in arrays.items()}
    try:
        np.broadcast_shapes(*shapes.values())
    except ValueError:
        described = ", ".join(f"{name} {arrays[name][0].shape}" for name in shapes)
        raise ValueError(f"{' and '.join(shapes)}: batch shapes do not broadcast ({described})") from None


def _epsilon(epsilon: npt.ArrayLike, v: FloatArray) -> FloatArray:
    """``epsilon`` (scalar or per batch element) as ``(..., 1)``: finite, >= 0, and 0 only where no ``v`` is 0."""
    try:
        eps = np.asarray(epsilon, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"epsilon: expected a finite number >= 0, got {epsilon!r}") from exc
    if not np.all(np.isfinite(eps)) or np.any(eps < 0):
        raise ValueError(f"epsilon: expected a finite number >= 0 (the regularisation of 1/v), got {epsilon!r}")
    _batch(state=(v, 0), epsilon=(eps, 0))
    if np.any((eps == 0) & (v == 0)):
        raise ValueError("epsilon: 0 leaves 1/v unregularised, and the state has v = 0; pass epsilon > 0")
    return eps[..., None]


def rest_limit(taylor: npt.ArrayLike, level: int = 3, *, side: float = 1.0, gear: float = 1.0,
               complete: bool = False, name: str = "flat") -> FloatArray:
    """``[theta, omega, omega_dot, v_dot, v_ddot]`` at an instant of rest (``F' = 0``), exactly.

    The flatness map (eqs 41-42) divides by ``|F'|``; at rest the state is its limit. With
    ``F'(t + s) = s^k G(s)``, ``G(0) != 0`` (``F^(k+1)`` the first non-zero derivative), the
    direction of motion on the side ``side`` (+1 after ``t``, -1 before it) is that of
    ``side^k G(0)``; the heading is that direction times ``gear``, ``omega = G x G' / |G|^2``
    (with its rate), ``v = 0``, and ``v_dot``, ``v_ddot`` follow from ``v = gear |s|^k |G(s)|``.

    Parameters
    ----------
    taylor : array_like, shape (n, 2)
        Taylor coefficients of ``F'`` about the instant: ``taylor[j] = F^(j+1)(t) / j!``
        (``taylor[0] = F'``, zero at rest).
    level : {1, 2, 3}
        What must be determined: 1 ``theta`` and ``v_dot`` (needs ``G(0)``); 2 also ``omega``
        and ``v_ddot`` (``G'(0)``); 3 also ``omega_dot`` (``G''(0)``).
    side, gear : {+1, -1}
        ``side`` matters only for odd ``k``; there a non-zero ``taylor[0]`` (an instant near,
        not at, rest: ``|F'| <= REST_TOL``) overrides it with the side ``F'`` points to.
    complete : bool
        ``taylor`` holds every coefficient (a polynomial): the ones beyond it are zero.
        Otherwise a coefficient that ``level`` needs and ``taylor`` lacks raises.
    name : str
        The argument named in the errors.

    Returns
    -------
    ndarray, shape (5,)
        Heading wrapped to ``(-pi, pi]``. Entries beyond ``level`` are those of the
        zero-padded series (not determined by the rows).

    Raises
    ------
    ValueError
        If every derivative given is zero (the heading ``theta`` is undetermined), or a
        quantity ``level`` needs depends on derivatives not given (the error says how many
        rows are needed).
    """
    c = np.asarray(taylor, dtype=float).reshape(-1, 2)
    scale = max(1.0, float(np.max(np.abs(c)))) if len(c) else 1.0
    nonzero = [j for j in range(1, len(c)) if np.linalg.norm(c[j]) > REST_TOL * scale]
    if not nonzero:
        raise ValueError(
            f"{name}: at rest (F' = 0) every higher derivative given is zero, so the heading theta is "
            "undetermined by the flat outputs; give the first non-zero derivative of F (more rows)"
        )
    k = nonzero[0]
    if not complete and len(c) < k + level:
        missing = ("omega", "omega_dot")[len(c) - k - 1]
        raise ValueError(
            f"{name}: at this rest F^({k + 1}) is the first non-zero derivative, so {missing} depends on "
            f"F^({len(c) + 1}); pass rows F..F^({k + level}) ({k + level + 1} rows), got {len(c) + 1}"
        )
    along = float(c[0] @ c[k])
    if k % 2 and along != 0:  # near, not at, rest: the (tiny) F' itself tells arriving from leaving
        side = math.copysign(1.0, along)
    g = np.vstack([c[k:], np.zeros((3, 2))])
    sign = side**k
    G0, G1, G2 = sign * g[0], sign * g[1], sign * 2 * g[2]  # G(0), G'(0), G''(0) on the motion side
    n2 = float(G0 @ G0)
    cross01 = float(G0[0] * G1[1] - G0[1] * G1[0])
    cross02 = float(G0[0] * G2[1] - G0[1] * G2[0])
    omega = cross01 / n2
    omega_dot = (cross02 * n2 - 2 * cross01 * float(G0 @ G1)) / n2**2
    speed = math.sqrt(n2)
    v_dot = gear * sign * speed if k == 1 else 0.0
    v_ddot = gear * sign * (2 * float(G0 @ G1) / speed if k == 1 else 2 * speed if k == 2 else 0.0)
    heading = float(wrap_angle(math.atan2(gear * G0[1], gear * G0[0])))
    return np.array([heading, omega, omega_dot, v_dot, v_ddot])


def taylor_of_rows(rows: FloatArray) -> FloatArray:
    """Taylor coefficients of ``F'`` (for :func:`rest_limit`) from rows ``F, F', ...`` ``(n, 2)``: ``F^(j+1) / j!``."""
    out: FloatArray = rows[1:] / np.array([math.factorial(j) for j in range(len(rows) - 1)])[:, None]
    return out


def _rest_mask(flat: FloatArray) -> npt.NDArray[np.bool_]:
    return np.asarray(np.linalg.norm(flat[..., 1, :], axis=-1) <= REST_TOL)


def dynamics(state: npt.ArrayLike, torque: npt.ArrayLike, params: ParamsLike | None = None) -> FloatArray:
    """State derivative of the reduced torque model, ``(...,5), (...,2) -> (...,5)``.

    State ``[x, y, theta, v, omega]``, torque ``[tau_r, tau_l]`` (derived eqs 20-24).
    """
    x, u, p = _last("state", state, 5), _last("torque", torque, 2), params_array(params)
    _batch(state=(x, 1), torque=(u, 1), params=(p, 1))
    return _gen.dynamics(x, u, p)


def inverse_dynamics(state: npt.ArrayLike, rates: npt.ArrayLike, params: ParamsLike | None = None) -> FloatArray:
    """Torques ``(..., 2)`` that give rates ``[v_dot, omega_dot]`` at ``state`` (eq 19)."""
    x, r, p = _last("state", state, 5), _last("rates", rates, 2), params_array(params)
    _batch(state=(x, 1), rates=(r, 1), params=(p, 1))
    return _gen.inverse_dynamics(x, r, p)


def constraint_force(state: npt.ArrayLike, torque: npt.ArrayLike, params: ParamsLike | None = None) -> FloatArray:
    """Lateral no-side-slip constraint force ``lambda`` in newtons, shape ``(...)``."""
    x, u, p = _last("state", state, 5), _last("torque", torque, 2), params_array(params)
    _batch(state=(x, 1), torque=(u, 1), params=(p, 1))
    out = _gen.constraint_force(x, u, p)
    return out[..., 0]


def wheel_speeds(v: npt.ArrayLike, omega: npt.ArrayLike, params: ParamsLike | None = None) -> FloatArray:
    """Wheel spin rates ``[theta_r_dot, theta_l_dot]`` (eq 11), shape ``(..., 2)``."""
    va, wa = np.asarray(v, dtype=float), np.asarray(omega, dtype=float)
    _batch(v=(va, 0), omega=(wa, 0))
    p = params_array(params)
    v_bar = np.stack(np.broadcast_arrays(va, wa), axis=-1)
    _batch(v=(v_bar, 1), params=(p, 1))
    return _gen.wheel_speeds(v_bar, p)


def flat_to_state(flat: npt.ArrayLike, params: ParamsLike | None = None) -> tuple[FloatArray, FloatArray]:
    """State ``(..., 5)`` and torques ``(..., 2)`` from flat rows ``F, F', F'', F''', ...``.

    ``flat`` has shape ``(..., n, 2)``, ``n >= 4`` (eqs 41-42, forward branch ``v = |F'|``).
    At rest (``|F'| <= REST_TOL``) the state is the exact limit from the first non-zero
    derivative (:func:`rest_limit`, heading along it): that needs rows beyond ``F'''`` when
    ``F'' = 0``, so pass them (e.g. 6 rows at a rest where ``F'''`` is the first non-zero one).

    Raises
    ------
    ValueError
        For a bad shape, or a rest whose heading or rates the rows given do not determine.
    """
    f, p = _jet("flat", flat, 4), params_array(params)
    _batch(flat=(f, 2), params=(p, 1))
    rest = _rest_mask(f)
    if not np.any(rest):
        return _gen.flat_to_state(f[..., :4, :], p)
    with np.errstate(invalid="ignore", divide="ignore"):
        state, torque = _gen.flat_to_state(f[..., :4, :], p)
    shape = np.broadcast_shapes(f.shape[:-2], p.shape[:-1])
    state = np.broadcast_to(state, shape + (5,)).reshape(-1, 5).copy()
    torque = np.broadcast_to(torque, shape + (2,)).reshape(-1, 2).copy()
    f_b = np.broadcast_to(f, shape + f.shape[-2:]).reshape((-1,) + f.shape[-2:])
    p_b = np.broadcast_to(p, shape + (5,)).reshape(-1, 5)
    for i in np.flatnonzero(np.broadcast_to(rest, shape)):
        theta, omega, omega_dot, v_dot, _ = rest_limit(taylor_of_rows(f_b[i]), 3)
        state[i] = [f_b[i, 0, 0], f_b[i, 0, 1], theta, 0.0, omega]
        torque[i] = _gen.inverse_dynamics(state[i], np.array([v_dot, omega_dot]), p_b[i])
    state, torque = state.reshape(shape + (5,)), torque.reshape(shape + (2,))
    return state, torque


def state_to_flat(state: npt.ArrayLike, torque: npt.ArrayLike, params: ParamsLike | None = None) -> FloatArray:
    """Flat rows ``F, F', F''`` ``(..., 3, 2)`` from state and torques."""
    x, u, p = _last("state", state, 5), _last("torque", torque, 2), params_array(params)
    _batch(state=(x, 1), torque=(u, 1), params=(p, 1))
    return _gen.state_to_flat(x, u, p)


def kin_dynamics(state: npt.ArrayLike, inputs: npt.ArrayLike) -> FloatArray:
    """Extended kinematic model (eq 37): ``[x, y, theta, v]``, ``[u_bar, omega]`` -> rate."""
    x, u = _last("state", state, 4), _last("inputs", inputs, 2)
    _batch(state=(x, 1), inputs=(u, 1))
    return _gen.kin_dynamics(x, u)


def kin_flat_to_state(flat: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Extended kinematic state ``(..., 4)`` and inputs ``(..., 2)`` from ``F, F', F''`` (eq 39).

    ``flat`` has shape ``(..., n, 2)``, ``n >= 3`` (rows after ``F''`` are ignored). Forward
    branch ``v = |F'|``; undefined where ``F' = 0`` (NaN): the batched simulation
    (:mod:`flatsim.sim.references`) fills its rest instants itself. The exact rest limit
    from longer rows is :func:`rest_limit` (as :func:`flatsim.interop.kinematic_reverse` does).
    """
    f = _jet("flat", flat, 3)
    return _gen.kin_flat_to_state(f[..., :3, :])


def kin_state_to_flat(state: npt.ArrayLike, inputs: npt.ArrayLike) -> FloatArray:
    """``F, F', F''`` ``(..., 3, 2)`` from the extended kinematic state and inputs (eq 40)."""
    x, u = _last("state", state, 4), _last("inputs", inputs, 2)
    _batch(state=(x, 1), inputs=(u, 1))
    return _gen.kin_state_to_flat(x, u)


def kin_decouple(state: npt.ArrayLike, delta: npt.ArrayLike, epsilon: float) -> FloatArray:
    """Inputs ``[u_bar, omega]`` realising ``F'' = delta`` (eqs 50-51), ``1/v`` regularised by ``epsilon``.

    ``epsilon`` must be finite and >= 0; 0 (the exact inverse) only where ``v != 0``.
    """
    x, d = _last("state", state, 4), _last("delta", delta, 2)
    eps = _epsilon(epsilon, x[..., 3])
    _batch(state=(x, 1), delta=(d, 1))
    return _gen.kin_decouple(x, d, eps)


def kin_decouple_rate(state: npt.ArrayLike, delta: npt.ArrayLike, delta_dot: npt.ArrayLike, epsilon: float
                      ) -> FloatArray:
    """Rates ``[u_bar_dot, omega_dot]`` of :func:`kin_decouple` along the closed loop (``epsilon`` as there)."""
    x, d, dd = _last("state", state, 4), _last("delta", delta, 2), _last("delta_dot", delta_dot, 2)
    eps = _epsilon(epsilon, x[..., 3])
    _batch(state=(x, 1), delta=(d, 1), delta_dot=(dd, 1))
    return _gen.kin_decouple_rate(x, d, dd, eps)


def formation_reference(leader_flat: npt.ArrayLike, leader_heading: npt.ArrayLike, l_phi: npt.ArrayLike
                        ) -> FloatArray:
    """Follower reference rows from the leader's flat rows and heading jet (eqs 28-30).

    ``leader_flat`` ``(..., k, 2)`` rows ``F..F^(k-1)`` and ``leader_heading`` ``(..., k)``
    ``[theta_j, theta_j', ...]`` with ``k`` = 3 or 4; returns ``(..., k, 2)`` rows of the
    follower reference (row ``n`` depends on inputs of order ``<= n`` only). Never divides
    by the leader's speed, so it is valid when the leader is at rest.
    """
    flat = np.asarray(leader_flat, dtype=float)
    heading = np.asarray(leader_heading, dtype=float)
    k = flat.shape[-2] if flat.ndim >= 2 else 0
    if k not in (3, 4) or flat.shape[-1] != 2:
        raise ValueError(f"leader_flat: expected shape (..., 3 or 4, 2), got {flat.shape}")
    if heading.shape[-1:] != (k,):
        raise ValueError(f"leader_heading: expected shape (..., {k}) to match leader_flat, got {heading.shape}")
    if k == 3:
        flat = np.concatenate([flat, np.zeros(flat.shape[:-2] + (1, 2))], axis=-2)
        heading = np.concatenate([heading, np.zeros(heading.shape[:-1] + (1,))], axis=-1)
    return _gen.formation_reference(flat, heading, _last("l_phi", l_phi, 2))[..., :k, :]


def torque_decouple(state: npt.ArrayLike, a: npt.ArrayLike, mu: npt.ArrayLike, epsilon: float) -> FloatArray:
    """``[a_dot, omega_dot]`` realising ``F''' = mu`` on the torque model with ``a = v_dot``.

    ``a`` has shape ``(...)``; torques then follow from ``inverse_dynamics(state, [a, omega_dot])``.
    ``epsilon`` regularises ``1/v`` as in :func:`kin_decouple` (finite, >= 0; 0 only where ``v != 0``).
    """
    x, m = _last("state", state, 5), _last("mu", mu, 2)
    acc = np.asarray(a, dtype=float)[..., None]
    eps = _epsilon(epsilon, x[..., 3])
    _batch(state=(x, 1), a=(acc, 1), mu=(m, 1))
    return _gen.torque_decouple(x, acc, m, eps)


def formation_reference_flat(leader_flat: npt.ArrayLike, l_phi: npt.ArrayLike) -> FloatArray:
    """Follower reference rows ``F..F'''`` from the leader's flat rows ``F..F''''``."""
    f, lp = _jet("leader_flat", leader_flat, 5), _last("l_phi", l_phi, 2)
    _batch(leader_flat=(f, 2), l_phi=(lp, 1))
    return _gen.formation_reference_flat(f[..., :5, :], lp)


def formation_measure(leader_pose: npt.ArrayLike, follower_position: npt.ArrayLike) -> FloatArray:
    """``[l, phi]`` of a follower at ``[x_i, y_i]`` to a leader at ``[x_j, y_j, theta_j]``."""
    pose, pos = _last("leader_pose", leader_pose, 3), _last("follower_position", follower_position, 2)
    _batch(leader_pose=(pose, 1), follower_position=(pos, 1))
    return _gen.formation_measure(pose, pos)


def numpy_functions() -> dict[str, GeneratedMap]:
    """``{name: function}`` for every generated NumPy map, unwrapped (raw arrays, no checks).

    The batched closed loop (:mod:`flatsim.backend`) and the run-time checks call these
    directly: inputs are arrays ``(..., k)`` (jets ``(..., k, 2)``), parameters last.
    """
    return {name: getattr(_gen, name) for name in _gen.__all__}


@cache
def _casadi_functions() -> dict[str, ca.Function]:
    from flatsim._generated import casadi_model

    functions: dict[str, ca.Function] = casadi_model.functions()
    return functions


def casadi_functions() -> dict[str, ca.Function]:
    """``{name: casadi.Function}`` for every generated map (same names as above).

    Each takes one robot's inputs as column vectors (jets as ``k x 2`` matrices) and the
    parameters ``[m, I, b, d, r]`` as the last input where the NumPy twin has them.
    """
    return dict(_casadi_functions())
