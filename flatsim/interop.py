"""Interoperability with python-control's ``flatsys`` (optional extra ``flatsim[interop]``).

:func:`to_flatsys` wraps the generated maps as a ``control.flatsys.FlatSystem``, so
python-control's ``point_to_point`` and ``solve_flat_optimal`` can plan on this toolkit's
model. python-control needs a *static* map from (state, input) to the flag of the flat
outputs, so the systems are:

``kind="torque"`` (default)
    The reduced torque model with the dynamic extension of
    :mod:`flatsim.torque_control`: states ``[x, y, theta, v, omega, a]`` (``a = v_dot``),
    inputs ``[a_dot, omega_dot]``; flags ``F, F', F'', F'''`` per output (4 each,
    4 + 4 = 6 states + 2 inputs). Forward: ``inverse_dynamics`` then ``state_to_flat`` for
    ``F..F''`` and the third row of :func:`flatsim.control.broadcast`; reverse:
    ``flat_to_state``, ``dynamics`` and ``torque_decouple``. The wheel torques are
    ``torques(x, u)`` (``inverse_dynamics(x[:5], [a, omega_dot])``). The torque plant's own
    input cannot be the flatsys input: ``F'''`` depends on the torques' rate.
``kind="kinematic"``
    The extended kinematic model of eq 37: states ``[x, y, theta, v]``, inputs
    ``[u_bar, omega]``, flags ``F, F', F''`` (eqs 39-40).

Both inherit the forward-branch singularity at rest (``v = 0``): python-control's
point-to-point plan between rest states is a straight line whose heading at rest is the
line's direction, the blind spot :func:`flatsim.planning.rest_to_rest` removes.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flatsim import control, model
from flatsim.backend import NumpyBackend
from flatsim.model import ParamsLike

MODELS = ("torque", "kinematic")

#: float64 arrays: states, inputs, flags
FloatArray = NDArray[np.float64]


def _require_control() -> tuple[ModuleType, ModuleType]:
    try:
        import control as ct
        from control import flatsys
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError("flatsim.interop needs python-control: pip install 'flatsim[interop]'") from exc
    return ct, flatsys


def _flag_rows(zflag: Sequence[ArrayLike], rows: int) -> FloatArray:
    z = [np.asarray(zi, dtype=float).reshape(-1) for zi in zflag]
    if len(z) != 2 or any(len(zi) < rows for zi in z):
        raise ValueError(f"zflag: expected 2 flat outputs with >= {rows} derivatives each")
    return np.stack([z[0][:rows], z[1][:rows]], axis=-1)  # (rows, 2)


def torque_forward(x: ArrayLike, u: ArrayLike, params: ParamsLike | None = None) -> FloatArray:
    """Rows ``F..F'''`` ``(4, 2)`` of the extended torque model at state ``x`` (6,), input ``u`` (2,)."""
    p = model.params_array(params)
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    state, a = x[:5], x[5]
    tau = model.inverse_dynamics(state, np.array([a, u[1]]), p)
    rows = model.state_to_flat(state, tau, p)  # F, F', F''
    B = NumpyBackend()
    col = [np.atleast_1d(v) for v in (*state[:3], state[3], a, state[4], u[0], u[1])]
    jet, _ = control.broadcast(B, col[:3], col[3], col[4], col[5], col[6], col[7])
    third = np.array([jet[3][0][0], jet[3][1][0]])
    return np.vstack([rows, third])


def torque_reverse(rows: ArrayLike, params: ParamsLike | None = None) -> tuple[FloatArray, FloatArray]:
    """State ``(6,)`` and input ``(2,)`` of the extended torque model from rows ``F..F'''``."""
    p = model.params_array(params)
    rows = np.asarray(rows, dtype=float)
    state, tau = model.flat_to_state(rows, p)
    rates = model.dynamics(state, tau, p)[3:5]
    a_dot = model.torque_decouple(state, rates[0], rows[3], 0.0)[0]
    return np.append(state, rates[0]), np.array([a_dot, rates[1]])


def torques(x: ArrayLike, u: ArrayLike, params: ParamsLike | None = None) -> FloatArray:
    """Wheel torques ``[tau_r, tau_l]`` of the extended torque model at ``(x, u)``."""
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    return model.inverse_dynamics(x[..., :5], np.stack([x[..., 5], u[..., 1]], axis=-1), model.params_array(params))


def to_flatsys(params: ParamsLike | None = None, *, kind: str = "torque", name: str = "flatsim") -> Any:
    """A ``control.flatsys.FlatSystem`` whose forward/reverse maps are the generated ones.

    Parameters
    ----------
    params : RobotParams, optional
        Robot parameters (default Table 3), bound into the maps (python-control's own
        ``params`` argument is ignored).
    kind : {"torque", "kinematic"}
        See the module docstring.
    name : str
        System name.
    """
    _, flatsys = _require_control()
    if kind not in MODELS:
        raise ValueError(f"kind must be one of {MODELS}, got {kind!r}")
    p = model.params_array(params)
    if kind == "torque":

        def forward(x: ArrayLike, u: ArrayLike, params: object = None) -> list[FloatArray]:
            rows = torque_forward(x, u, p)
            return [rows[:, 0], rows[:, 1]]

        def reverse(zflag: Sequence[ArrayLike], params: object = None) -> tuple[FloatArray, FloatArray]:
            return torque_reverse(_flag_rows(zflag, 4), p)

        def update(t: float, x: ArrayLike, u: ArrayLike, params: object = None) -> FloatArray:
            xa, ua = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
            tau = torques(xa, ua, p)
            return np.append(model.dynamics(xa[:5], tau, p), ua[0])

        return flatsys.FlatSystem(forward, reverse, update, inputs=["a_dot", "omega_dot"], outputs=["x", "y"],
                                  states=["x", "y", "theta", "v", "omega", "a"], name=name)

    def kin_forward(x: ArrayLike, u: ArrayLike, params: object = None) -> list[FloatArray]:
        rows = model.kin_state_to_flat(np.asarray(x, dtype=float), np.asarray(u, dtype=float))
        return [rows[:, 0], rows[:, 1]]

    def kin_reverse(zflag: Sequence[ArrayLike], params: object = None) -> tuple[FloatArray, FloatArray]:
        state, inputs = model.kin_flat_to_state(_flag_rows(zflag, 3))
        return state, inputs

    def kin_update(t: float, x: ArrayLike, u: ArrayLike, params: object = None) -> FloatArray:
        return model.kin_dynamics(np.asarray(x, dtype=float), np.asarray(u, dtype=float))

    return flatsys.FlatSystem(kin_forward, kin_reverse, kin_update, inputs=["u_bar", "omega"], outputs=["x", "y"],
                              states=["x", "y", "theta", "v"], name=name)
