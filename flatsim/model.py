"""The robot model, through the generated code only.

Thin wrappers over ``generated/numpy_model.py`` (emitted by ``make derive``) that accept
:class:`~flatsim.params.RobotParams` or raw parameter arrays, validate shapes, and
broadcast over leading batch axes. No SymPy at import or run time.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from typing import TYPE_CHECKING, Protocol, TypeAlias

import numpy as np
import numpy.typing as npt

from flatsim._generated import numpy_model as _generated_numpy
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


def params_array(p: ParamsLike | None) -> FloatArray:
    """``[m, I, b, d, r]`` from RobotParams (default Table 3) or an array ``(..., 5)``."""
    if p is None:
        return RobotParams().as_array()
    if isinstance(p, RobotParams):
        return p.as_array()
    arr = np.asarray(p, dtype=float)
    if arr.shape[-1:] != (5,):
        raise ValueError(f"params: expected shape (..., 5) [m, I, b, d, r], got {arr.shape}")
    return arr


def _last(name: str, a: npt.ArrayLike, n: int) -> FloatArray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim < 1 or arr.shape[-1] != n:
        raise ValueError(f"{name}: expected shape (..., {n}), got {arr.shape}")
    return arr


def _jet(name: str, a: npt.ArrayLike, rows: int) -> FloatArray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim < 2 or arr.shape[-1] != 2 or arr.shape[-2] < rows:
        raise ValueError(f"{name}: expected shape (..., {rows}, 2) (rows F, F', ...), got {arr.shape}")
    return arr[..., :rows, :]


def dynamics(state: npt.ArrayLike, torque: npt.ArrayLike, p: ParamsLike | None = None) -> FloatArray:
    """State derivative of the reduced torque model, ``(...,5), (...,2) -> (...,5)``.

    State ``[x, y, theta, v, omega]``, torque ``[tau_r, tau_l]`` (derived eqs 20-24).
    """
    return _gen.dynamics(_last("state", state, 5), _last("torque", torque, 2), params_array(p))


def inverse_dynamics(state: npt.ArrayLike, rates: npt.ArrayLike, p: ParamsLike | None = None) -> FloatArray:
    """Torques ``(..., 2)`` that give rates ``[v_dot, omega_dot]`` at ``state`` (eq 19)."""
    return _gen.inverse_dynamics(_last("state", state, 5), _last("rates", rates, 2), params_array(p))


def constraint_force(state: npt.ArrayLike, torque: npt.ArrayLike, p: ParamsLike | None = None) -> FloatArray:
    """Lateral no-side-slip constraint force ``lambda`` in newtons, shape ``(...)``."""
    out = _gen.constraint_force(_last("state", state, 5), _last("torque", torque, 2), params_array(p))
    return out[..., 0]


def wheel_speeds(v: npt.ArrayLike, omega: npt.ArrayLike, p: ParamsLike | None = None) -> FloatArray:
    """Wheel spin rates ``[theta_r_dot, theta_l_dot]`` (eq 11), shape ``(..., 2)``."""
    v_bar = np.stack(np.broadcast_arrays(np.asarray(v, float), np.asarray(omega, float)), axis=-1)
    return _gen.wheel_speeds(v_bar, params_array(p))


def flat_to_state(flat: npt.ArrayLike, p: ParamsLike | None = None) -> tuple[FloatArray, FloatArray]:
    """State ``(..., 5)`` and torques ``(..., 2)`` from flat rows ``F, F', F'', F'''``.

    ``flat`` has shape ``(..., 4, 2)`` (extra rows are ignored). Forward branch
    ``v = |F'|``; undefined where ``F' = 0`` (see :class:`flatsim.planning.FlatTrajectory`
    for the limits at rest).
    """
    return _gen.flat_to_state(_jet("flat", flat, 4), params_array(p))


def state_to_flat(state: npt.ArrayLike, torque: npt.ArrayLike, p: ParamsLike | None = None) -> FloatArray:
    """Flat rows ``F, F', F''`` ``(..., 3, 2)`` from state and torques."""
    return _gen.state_to_flat(_last("state", state, 5), _last("torque", torque, 2), params_array(p))


def kin_dynamics(state: npt.ArrayLike, inputs: npt.ArrayLike) -> FloatArray:
    """Extended kinematic model (eq 37): ``[x, y, theta, v]``, ``[u_bar, omega]`` -> rate."""
    return _gen.kin_dynamics(_last("state", state, 4), _last("inputs", inputs, 2))


def kin_flat_to_state(flat: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Extended kinematic state ``(..., 4)`` and inputs ``(..., 2)`` from ``F, F', F''`` (eq 39)."""
    return _gen.kin_flat_to_state(_jet("flat", flat, 3))


def kin_state_to_flat(state: npt.ArrayLike, inputs: npt.ArrayLike) -> FloatArray:
    """``F, F', F''`` ``(..., 3, 2)`` from the extended kinematic state and inputs (eq 40)."""
    return _gen.kin_state_to_flat(_last("state", state, 4), _last("inputs", inputs, 2))


def kin_decouple(state: npt.ArrayLike, delta: npt.ArrayLike, epsilon: float) -> FloatArray:
    """Inputs ``[u_bar, omega]`` realising ``F'' = delta``, ``1/v`` regularised by ``epsilon``."""
    return _gen.kin_decouple(_last("state", state, 4), _last("delta", delta, 2), np.atleast_1d(epsilon))


def kin_decouple_rate(state: npt.ArrayLike, delta: npt.ArrayLike, delta_dot: npt.ArrayLike, epsilon: float
                      ) -> FloatArray:
    """Rates ``[u_bar_dot, omega_dot]`` of :func:`kin_decouple` along the closed loop."""
    return _gen.kin_decouple_rate(
        _last("state", state, 4), _last("delta", delta, 2), _last("delta_dot", delta_dot, 2),
        np.atleast_1d(epsilon),
    )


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
    """
    a = np.asarray(a, dtype=float)[..., None]
    return _gen.torque_decouple(_last("state", state, 5), a, _last("mu", mu, 2), np.atleast_1d(epsilon))


def formation_reference_flat(leader_flat: npt.ArrayLike, l_phi: npt.ArrayLike) -> FloatArray:
    """Follower reference rows ``F..F'''`` from the leader's flat rows ``F..F''''``."""
    return _gen.formation_reference_flat(_jet("leader_flat", leader_flat, 5), _last("l_phi", l_phi, 2))


def formation_measure(leader_pose: npt.ArrayLike, follower_position: npt.ArrayLike) -> FloatArray:
    """``[l, phi]`` of a follower at ``[x_i, y_i]`` to a leader at ``[x_j, y_j, theta_j]``."""
    return _gen.formation_measure(
        _last("leader_pose", leader_pose, 3), _last("follower_position", follower_position, 2)
    )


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
