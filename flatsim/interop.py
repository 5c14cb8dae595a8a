"""Interoperability with python-control's ``flatsys`` (optional extra ``flatsim[interop]``).

:func:`to_flatsys` wraps the generated maps as a ``control.flatsys.FlatSystem``, so
python-control's ``point_to_point`` and ``solve_flat_optimal`` can plan on this toolkit's
model. python-control needs a *static* map from (state, input) to the flag of the flat
outputs, so the systems are:

``kind="torque"`` (default)
    The reduced torque model with the dynamic extension of
    :mod:`flatsim.torque_control`: states ``[x, y, theta, v, omega, a]`` (``a = v_dot``),
    inputs ``[a_dot, omega_dot]``; flags ``F, F', F'', F'''`` per output (4 each,
    4 + 4 = 6 states + 2 inputs). Outputs ``[x, y, tau_r, tau_l]``: the flat outputs and
    the wheel torques (eq 19), the one place where the robot's parameters enter. The torque
    plant's own input cannot be the flatsys input: ``F'''`` depends on the torques' rate.
``kind="kinematic"``
    The extended kinematic model of eq 37: states ``[x, y, theta, v]``, inputs
    ``[u_bar, omega]``, flags ``F, F', F''`` (eqs 39-40), outputs ``[x, y]``.

python-control conventions are kept: arrays are time-last (``SystemTrajectory.eval`` returns
``x (nstates, n)``, ``u (ninputs, n)``), and ``params`` dicts are honoured. The system's
``params`` default to the robot given to :func:`to_flatsys` (``{"m", "I", "b", "d", "r"}``,
torque model only) plus ``"gear"`` (+1 forward branch ``v = |F'|``, -1 reverse); a dict
passed to ``point_to_point``, ``forward``, ``reverse`` or ``output`` overrides those keys.
Unknown keys and invalid values raise ValueError naming the key.

Rest (``F' = 0``): ``reverse`` returns the exact limit from the first non-zero derivative in
the flag (as :meth:`flatsim.planning.FlatTrajectory.states` does; heading along it, the
robot leaving the instant in that direction: a flag cannot tell an arrival from a departure,
which differ by pi when that derivative's order is even, e.g. ``F''''`` at the end of
python-control's plan between all-zero rest flags) and raises ValueError when the flag does not
determine it: the heading when every derivative given is zero, ``omega`` or ``omega_dot``
when they depend on rows the flag lacks. python-control's ``point_to_point`` flags have 4
rows, which never fix ``omega_dot`` at rest; evaluate its plans at rest instants with a
longer flag (``traj.flaglen = [N + 3, N + 3]`` for an ``N``-coefficient polynomial basis).
Its plan between rest states is the straight line (the heading at rest is the line's
direction); :func:`rest_to_rest` gives the heading-aware plan as a ``SystemTrajectory``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import cache
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flatsim import control, model, planning
from flatsim.angles import wrap_angle
from flatsim.backend import NumpyBackend
from flatsim.model import ParamsLike
from flatsim.params import RobotParams

MODELS = ("torque", "kinematic")

#: python-control parameter names: the robot's (torque model) and the branch of ``reverse``
PARAM_KEYS = ("m", "I", "b", "d", "r", "gear")

#: float64 arrays: states, inputs, flags
FloatArray = NDArray[np.float64]


def _require_control() -> tuple[ModuleType, ModuleType]:
    try:
        import control as ct
        from control import flatsys
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError("flatsim.interop needs python-control: pip install control "
                          "(or pip install -e '.[interop]' from a clone)") from exc
    return ct, flatsys


def _flag_rows(zflag: Sequence[ArrayLike], rows: int) -> FloatArray:
    """The flag ``[z_x, z_y]`` (each ``F, F', ...``) as rows ``(n, 2)``, ``n >= rows``."""
    try:
        z = [np.asarray(zi, dtype=float).reshape(-1) for zi in zflag]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"zflag: expected 2 flat outputs with >= {rows} derivatives each, got {zflag!r}") from exc
    if len(z) != 2 or any(len(zi) < rows for zi in z) or len(z[0]) != len(z[1]):
        raise ValueError(f"zflag: expected 2 flat outputs with the same number (>= {rows}) of derivatives, "
                         f"got lengths {[len(zi) for zi in z]}")
    if not all(np.all(np.isfinite(zi)) for zi in z):
        raise ValueError("zflag: the flat flag must be finite")
    return np.stack(z, axis=-1)


def _vector(name: str, a: ArrayLike, n: int) -> FloatArray:
    arr = np.asarray(a, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} values, got shape {np.shape(a)}")
    return arr


def _gear(value: object) -> float:
    if value not in (1, -1) or isinstance(value, bool):
        raise ValueError(f"params.gear: expected +1 (forward branch) or -1 (reverse), got {value!r}")
    return float(value)


def resolve_params(base: RobotParams, params: Mapping[str, object] | None, kind: str = "torque"
                   ) -> tuple[FloatArray, float]:
    """``([m, I, b, d, r], gear)`` from the system's robot and a python-control ``params`` dict.

    Keys of ``params`` override the robot's fields (validated as :class:`RobotParams`) and
    the gear (+1 / -1, default +1). The kinematic model has no physical parameters, so only
    ``gear`` is accepted there.

    Raises
    ------
    ValueError
        Naming the key: unknown, not allowed for ``kind``, or an invalid value.
    """
    if params is None:
        return base.as_array(), 1.0
    if not isinstance(params, Mapping):
        raise ValueError(f"params: expected a python-control dict {{name: value}}, got {type(params).__name__}")
    values = dict(params)
    gear = _gear(values.pop("gear", 1))
    for key in values:
        if key not in PARAM_KEYS:
            raise ValueError(f"params.{key}: unknown parameter (expected some of {list(PARAM_KEYS)})")
        if kind == "kinematic":
            raise ValueError(f"params.{key}: the kinematic model has no physical parameters (only 'gear')")
    if not values:
        return base.as_array(), gear
    merged = {name: getattr(base, name) for name in ("m", "I", "b", "d", "r")} | values
    try:
        robot = RobotParams.from_mapping(merged)
    except ValueError as exc:
        raise ValueError(str(exc).replace("RobotParams.", "params.")) from None
    return robot.as_array(), gear


def torque_forward(x: ArrayLike, u: ArrayLike, params: ParamsLike | None = None) -> FloatArray:
    """Rows ``F..F'''`` ``(4, 2)`` of the extended torque model at state ``x`` (6,), input ``u`` (2,).

    Valid at rest too (``F' = v h`` and its derivatives, eqs 41-42 read forwards).
    """
    p = model.params_array(params)
    xa, ua = _vector("x", x, 6), _vector("u", u, 2)
    state, a = xa[:5], xa[5]
    tau = model.inverse_dynamics(state, np.array([a, ua[1]]), p)
    rows = model.state_to_flat(state, tau, p)  # F, F', F''
    B = NumpyBackend()
    col = [np.atleast_1d(v) for v in (*state[:3], state[3], a, state[4], ua[0], ua[1])]
    jet, _ = control.broadcast(B, col[:3], col[3], col[4], col[5], col[6], col[7])
    third = np.array([jet[3][0][0], jet[3][1][0]])
    return np.vstack([rows, third])


def torque_reverse(rows: ArrayLike, params: ParamsLike | None = None, gear: float = 1.0
                   ) -> tuple[FloatArray, FloatArray]:
    """State ``(6,)`` and input ``(2,)`` of the extended torque model from rows ``F, F', F'', F''', ...``.

    ``rows`` ``(n, 2)``, ``n >= 4``. Away from rest the forward branch of eqs 41-42
    (``gear = -1``: ``theta + pi``, ``v, a, a_dot -> -v, -a, -a_dot``); at rest
    (``|F'| <= REST_TOL``) the exact limit :func:`flatsim.model.rest_limit`, which needs
    ``F^(k+3)`` when ``F^(k+1)`` is the first non-zero row (so 6 rows where it is ``F'''``).

    Raises
    ------
    ValueError
        For a bad shape, or a rest the rows do not determine (the heading ``theta`` when
        every row after ``F'`` is zero; ``omega`` or ``omega_dot`` when rows are missing).
    """
    p = model.params_array(params)
    r = np.asarray(rows, dtype=float)
    if r.ndim != 2 or r.shape[0] < 4 or r.shape[1] != 2:
        raise ValueError(f"zflag: expected rows F, F', F'', F''' (, ...) of shape (n >= 4, 2), got {r.shape}")
    if np.linalg.norm(r[1]) <= model.REST_TOL:
        theta, omega, omega_dot, v_dot, v_ddot = model.rest_limit(model.taylor_of_rows(r), 3, gear=gear,
                                                                  name="zflag")
        return np.array([r[0, 0], r[0, 1], theta, 0.0, omega, v_dot]), np.array([v_ddot, omega_dot])
    state, tau = model.flat_to_state(r[:4], p)
    rates = model.dynamics(state, tau, p)[3:5]
    a_dot = model.torque_decouple(state, rates[0], r[3], 0.0)[0]
    x, u = np.append(state, rates[0]), np.array([a_dot, rates[1]])
    if gear < 0:
        x[2], x[3], x[5], u[0] = wrap_angle(x[2] + math.pi), -x[3], -x[5], -u[0]
    return x, u


def kinematic_reverse(rows: ArrayLike, gear: float = 1.0) -> tuple[FloatArray, FloatArray]:
    """State ``[x, y, theta, v]`` and inputs ``[u_bar, omega]`` from rows ``F, F', F'', ...`` (eq 39).

    At rest the exact limit (``omega`` needs the row after the first non-zero one);
    ``gear = -1`` is the reverse branch (``theta + pi``, ``v, u_bar -> -v, -u_bar``).
    """
    r = np.asarray(rows, dtype=float)
    if r.ndim != 2 or r.shape[0] < 3 or r.shape[1] != 2:
        raise ValueError(f"zflag: expected rows F, F', F'' (, ...) of shape (n >= 3, 2), got {r.shape}")
    if np.linalg.norm(r[1]) <= model.REST_TOL:
        theta, omega, _, v_dot, _ = model.rest_limit(model.taylor_of_rows(r), 2, gear=gear, name="zflag")
        return np.array([r[0, 0], r[0, 1], theta, 0.0]), np.array([v_dot, omega])
    x, u = model.kin_flat_to_state(r)
    if gear < 0:
        x[2], x[3], u[0] = wrap_angle(x[2] + math.pi), -x[3], -u[0]
    return x, u


def torques(x: ArrayLike, u: ArrayLike, params: ParamsLike | None = None) -> FloatArray:
    """Wheel torques ``[tau_r, tau_l]`` of the extended torque model at ``(x, u)`` (eq 19).

    ``x`` ``(..., 6)`` and ``u`` ``(..., 2)`` time-first (use ``x.T``, ``u.T`` on
    python-control's time-last arrays); ``params`` as in :mod:`flatsim.model`.
    """
    xa, ua = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    if xa.ndim < 1 or xa.shape[-1] != 6 or ua.ndim < 1 or ua.shape[-1] != 2:
        raise ValueError(f"x, u: expected shapes (..., 6) and (..., 2) (time-first), got {xa.shape} and {ua.shape}")
    return model.inverse_dynamics(xa[..., :5], np.stack(np.broadcast_arrays(xa[..., 5], ua[..., 1]), axis=-1),
                                  params)


def to_flatsys(params: ParamsLike | None = None, *, kind: str = "torque", name: str = "flatsim") -> Any:
    """A ``control.flatsys.FlatSystem`` whose forward/reverse maps are the generated ones.

    Parameters
    ----------
    params : RobotParams or array [m, I, b, d, r], optional
        The robot (default Table 3): the system's default python-control ``params``
        (``sys.params``), which a ``params`` dict of a python-control call overrides.
    kind : {"torque", "kinematic"}
        See the module docstring.
    name : str
        System name.

    Raises
    ------
    ValueError
        For an unknown ``kind`` or invalid ``params``.
    """
    _, flatsys = _require_control()
    if kind not in MODELS:
        raise ValueError(f"kind must be one of {MODELS}, got {kind!r}")
    arr = model.params_array(params)
    if arr.shape != (5,):
        raise ValueError(f"params: expected one robot [m, I, b, d, r], got shape {arr.shape}")
    robot = RobotParams(*(float(v) for v in arr))
    if kind == "torque":

        def forward(x: ArrayLike, u: ArrayLike, params: Mapping[str, object] | None = None) -> list[FloatArray]:
            p, _ = resolve_params(robot, params)
            rows = torque_forward(x, u, p)
            return [rows[:, 0], rows[:, 1]]

        def reverse(zflag: Sequence[ArrayLike], params: Mapping[str, object] | None = None
                    ) -> tuple[FloatArray, FloatArray]:
            p, gear = resolve_params(robot, params)
            return torque_reverse(_flag_rows(zflag, 4), p, gear)

        def update(t: float, x: ArrayLike, u: ArrayLike, params: Mapping[str, object] | None = None) -> FloatArray:
            xa, ua = _vector("x", x, 6), _vector("u", u, 2)  # x' = [v h, omega, a, omega_dot, a_dot]
            return np.array([xa[3] * math.cos(xa[2]), xa[3] * math.sin(xa[2]), xa[4], xa[5], ua[1], ua[0]])

        def output(t: float, x: ArrayLike, u: ArrayLike, params: Mapping[str, object] | None = None) -> FloatArray:
            p, _ = resolve_params(robot, params)
            xa, ua = _vector("x", x, 6), _vector("u", u, 2)
            return np.concatenate([xa[:2], torques(xa, ua, p)])

        defaults: dict[str, float] = {k: getattr(robot, k) for k in PARAM_KEYS[:5]} | {"gear": 1.0}
        return flatsys.FlatSystem(forward, reverse, update, output, inputs=["a_dot", "omega_dot"],
                                  outputs=["x", "y", "tau_r", "tau_l"], states=["x", "y", "theta", "v", "omega", "a"],
                                  params=defaults, name=name)

    def kin_forward(x: ArrayLike, u: ArrayLike, params: Mapping[str, object] | None = None) -> list[FloatArray]:
        resolve_params(robot, params, "kinematic")
        rows = model.kin_state_to_flat(_vector("x", x, 4), _vector("u", u, 2))
        return [rows[:, 0], rows[:, 1]]

    def kin_reverse(zflag: Sequence[ArrayLike], params: Mapping[str, object] | None = None
                    ) -> tuple[FloatArray, FloatArray]:
        _, gear = resolve_params(robot, params, "kinematic")
        return kinematic_reverse(_flag_rows(zflag, 3), gear)

    def kin_update(t: float, x: ArrayLike, u: ArrayLike, params: Mapping[str, object] | None = None) -> FloatArray:
        return model.kin_dynamics(_vector("x", x, 4), _vector("u", u, 2))

    def kin_output(t: float, x: ArrayLike, u: ArrayLike, params: Mapping[str, object] | None = None) -> FloatArray:
        resolve_params(robot, params, "kinematic")
        return _vector("x", x, 4)[:2]

    return flatsys.FlatSystem(kin_forward, kin_reverse, kin_update, kin_output, inputs=["u_bar", "omega"],
                              outputs=["x", "y"], states=["x", "y", "theta", "v"], params={"gear": 1.0}, name=name)


@cache
def _basis_class() -> type:
    """``FlatTrajectoryBasis``, a ``control.flatsys.BasisFamily`` (built on first use: the extra is optional)."""
    _, flatsys = _require_control()
    base: Any = flatsys.BasisFamily

    class FlatTrajectoryBasis(base):  # type: ignore[misc]
        """One basis function per flat output: the plan's own ``F_x(t)``, ``F_y(t)`` (coefficient 1).

        ``eval_deriv(0, k, t, var)`` is ``d^k F_var / dt^k`` from
        :meth:`flatsim.planning.FlatTrajectory.eval` (exact two-sided expansions, so the
        approach to a rest is free of cancellation). The last time's jet is cached: python-
        control asks for every row of both outputs at each time.
        """

        def __init__(self, traj: planning.FlatTrajectory) -> None:
            super().__init__(1)
            self.traj = traj
            self.nvars = 2
            self.coef_offset = [0, 1]
            self.coef_length = [1, 1]
            self._cache: tuple[float, int, FloatArray] | None = None

        def eval_deriv(self, i: int, k: int, t: float, var: int | None = None) -> float:
            if i != 0 or var not in (0, 1):
                raise ValueError(f"FlatTrajectoryBasis: basis function 0 of output 0 or 1, got i={i}, var={var}")
            tt = float(t)
            if self._cache is None or self._cache[0] != tt or self._cache[1] < k:
                order = max(k, self.traj.degree + 3)
                self._cache = (tt, order, self.traj.eval([tt], order)[0])
            return float(self._cache[2][k, var])

    return FlatTrajectoryBasis


def flat_basis(traj: planning.FlatTrajectory) -> Any:
    """A python-control ``BasisFamily`` whose functions are the plan's flat outputs (see :func:`system_trajectory`)."""
    basis_class: Any = _basis_class()
    return basis_class(traj)


def system_trajectory(traj: planning.FlatTrajectory, sys: Any = None,
                      params: Mapping[str, object] | None = None) -> Any:
    """A python-control ``SystemTrajectory`` that evaluates a :class:`~flatsim.planning.FlatTrajectory`.

    ``traj.eval`` goes through python-control's ``SystemTrajectory.eval(t) -> (x, u)``
    (time-last) and this system's ``reverse``, with flags of ``degree + 4`` rows (the rows
    above the degree are exact zeros), so rest instants get their exact limits.

    Parameters
    ----------
    traj : FlatTrajectory
        One gear throughout (``reverse`` has one branch per call: split a chained plan at
        its gear changes), and not standing still (its flag carries no heading).
    sys : FlatSystem, optional
        From :func:`to_flatsys` (default: the torque model, Table 3).
    params : dict, optional
        python-control parameters for the trajectory (over ``sys.params``); the gear is the plan's.

    Raises
    ------
    ValueError
        For mixed gears, a trajectory that stands still, one that arrives at rest with a
        first non-zero derivative of even order (``F''``, ``F''''``, ...: there the flag alone
        gives the departure heading, off by pi), or bad ``params``.
    """
    ct, flatsys = _require_control()
    if not isinstance(traj, planning.FlatTrajectory):
        raise ValueError(f"traj: expected a flatsim.planning.FlatTrajectory, got {type(traj).__name__}")
    if np.any(traj.gear != traj.gear[0]):
        raise ValueError("traj.gear: the plan changes gear; python-control's reverse map has one branch per "
                         "trajectory: build one SystemTrajectory per single-gear segment")
    if np.all(traj.coeffs[..., 1:] == 0):
        raise ValueError("traj: the plan stands still; its heading (rest_heading) does not pass through the flat flag")
    end = traj.eval([traj.duration], traj.degree)[0]
    if np.linalg.norm(end[1]) <= model.REST_TOL:
        k = next((j - 1 for j in range(2, traj.degree + 1) if np.linalg.norm(end[j]) > model.REST_TOL), 0)
        if k % 2:
            raise ValueError(
                f"traj: the plan arrives at rest with F^({k + 1}) its first non-zero derivative (even order); "
                "reverse, which sees only the flag, reports the departure limit there (heading + pi): "
                "evaluate the end with FlatTrajectory.states"
            )
    system = to_flatsys() if sys is None else sys
    if not isinstance(system, flatsys.FlatSystem):
        raise ValueError(f"sys: expected a control.flatsys.FlatSystem (from to_flatsys), got {type(system).__name__}")
    merged = dict(system.params) | dict(params or {}) | {"gear": float(traj.gear[0])}
    rows = traj.degree + 4
    return flatsys.SystemTrajectory(system, flat_basis(traj), coeffs=[np.ones(1), np.ones(1)],
                                    flaglen=[rows, rows], params=merged)


def rest_to_rest(start: ArrayLike, goal: ArrayLike, duration: float | None, params: ParamsLike | None = None,
                 *, kind: str = "torque", **options: Any) -> Any:
    """The heading-aware rest-to-rest plan (:func:`flatsim.planning.rest_to_rest`) as a ``SystemTrajectory``.

    ``x, u = traj.eval(t)`` gives the states and inputs of :func:`to_flatsys` (``kind``)
    along the plan, time-last, with the requested headings at both rest ends;
    ``options`` go to the planner (``limits``, ``direction``, ``tangent_scale``).
    """
    plan = planning.rest_to_rest(start, goal, duration, params, **options)
    return system_trajectory(plan, to_flatsys(params, kind=kind))


def _decouple(m: Any, x: FloatArray, w: FloatArray, p: Any) -> FloatArray:
    return np.asarray(m.decouple(x, w, p), dtype=float)


def _flat_input(m: Any, x: FloatArray, u: FloatArray, p: Any) -> FloatArray:
    """``w = F^(r)`` that ``Model.decouple`` maps to ``u`` at ``x``: decouple is affine in ``w``
    (``u = A(x) w + b(x)``, the decoupling of a flat system), so three evaluations invert it."""
    b = _decouple(m, x, np.zeros(2), p)
    A = np.column_stack([_decouple(m, x, e, p) - b for e in np.eye(2)])
    w: FloatArray = np.asarray(np.linalg.solve(A, u - b), dtype=np.float64)
    return w


def model_flatsys(model_: Any, params: Mapping[str, float] | None = None, *, name: str | None = None) -> Any:
    """A ``control.flatsys.FlatSystem`` of any model of :mod:`flatsim.models` (issue 16, item 3).

    States the model's *tracking state* (``tracking_state_names``: the state and its dynamic
    extension, e.g. the car's acceleration; the state itself for a model without one), inputs
    its tracking inputs, outputs the flat output. The flag of each flat output holds
    ``F .. F^(r)`` (``r = Model.relative_degree``): ``forward`` takes ``F .. F^(r-1)`` from
    ``Model.state_to_jet`` and ``F^(r)`` by inverting the affine ``Model.decouple`` (exact,
    ``epsilon = 0``); ``reverse`` is ``flat_to_tracking_state`` and ``decouple``. That is a
    static bijection when the tracking state has ``2 r`` entries (the package's models do);
    otherwise ValueError. ``params`` (a dict by ``Model.param_names``; default the model's)
    become the system's python-control ``params``, which a call's ``params`` dict overrides.
    Forward branch only, and away from rest (``F' = 0``, where the maps are singular).
    """
    _, flatsys = _require_control()
    from flatsim.planning.models import resolve

    m = resolve(model_)
    r = m.relative_degree
    states = list(getattr(m, "tracking_state_names", m.state_names))
    inputs = list(getattr(m, "tracking_input_names", m.input_names))
    n = len(states)
    if n != 2 * r:
        raise ValueError(f"model {m.name}: no static flag map (relative degree {r}, {n} tracking states; "
                         "needs 2 r)")
    to_state = getattr(m, "flat_to_tracking_state", None)
    rate = getattr(m, "tracking_dynamics", None) or m.dynamics
    defaults = dict(getattr(m, "default_params", {}) or {}) | dict(params or {})

    def merged(p: Mapping[str, object] | None) -> dict[str, Any] | None:
        out = defaults | dict(p or {})
        return out or None

    def forward(x: ArrayLike, u: ArrayLike, params: Mapping[str, object] | None = None) -> list[FloatArray]:
        p = merged(params)
        xa, ua = _vector("x", x, n), _vector("u", u, len(inputs))
        rows = np.vstack([np.asarray(m.state_to_jet(xa, p), dtype=float), _flat_input(m, xa, ua, p)])
        return [rows[:, 0], rows[:, 1]]

    def reverse(zflag: Sequence[ArrayLike], params: Mapping[str, object] | None = None
                ) -> tuple[FloatArray, FloatArray]:
        p = merged(params)
        rows = _flag_rows(zflag, r + 1)[: r + 1]
        if to_state is None:  # the state is the flat parametrisation's (flat_order = r)
            return np.asarray(m.flat_to_state(rows, p), dtype=float), np.asarray(m.flat_to_input(rows, p),
                                                                                 dtype=float)
        x = np.asarray(to_state(rows[:r], p), dtype=float)
        return x, _decouple(m, x, rows[r], p)

    def update(t: float, x: ArrayLike, u: ArrayLike, params: Mapping[str, object] | None = None) -> FloatArray:
        return np.asarray(rate(_vector("x", x, n), _vector("u", u, len(inputs)), merged(params)), dtype=float)

    def output(t: float, x: ArrayLike, u: ArrayLike, params: Mapping[str, object] | None = None) -> FloatArray:
        xa = _vector("x", x, n)[: len(m.state_names)]
        return np.asarray(m.state_to_flat(xa, merged(params)), dtype=float)

    return flatsys.FlatSystem(forward, reverse, update, output, inputs=inputs, outputs=["F_x", "F_y"],
                              states=states, params=defaults, name=name or m.name)
