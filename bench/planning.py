"""Section 1, planning: the dissertation's rest-to-rest move (Table 4, ``T = 15 s``).

flatsim's closed-form plan (eq 47) plus states and inputs at the instants, against
python-control ``flatsys.point_to_point`` on an equivalent unicycle ``FlatSystem`` plus its
``eval``, and a CasADi/IPOPT multiple-shooting solution of the same move; with the endpoint
error of every state (heading included) of each.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bench.config import DURATION, GOAL, START, STATE_NAMES, Config
from bench.timing import measure, ratio
from flatsim import RobotParams, model, optimal, planning
from flatsim.angles import wrap_angle
from flatsim.integrate import rk4_step


def endpoint_errors(first: np.ndarray, last: np.ndarray) -> dict[str, dict[str, float]]:
    """Absolute errors of ``[x, y, theta, v, omega]`` at ``t = 0`` and ``t = T`` against
    Table 4 (heading difference wrapped, :func:`flatsim.angles.wrap_angle`)."""
    out = {}
    for where, got, want in (("start", first, START), ("goal", last, GOAL)):
        err = np.abs(np.asarray(got, dtype=float) - want)
        err[2] = abs(float(wrap_angle(got[2] - want[2])))
        out[where] = {n: float(e) for n, e in zip(STATE_NAMES, err, strict=True)}
    return out


def plan_flatsim(t: np.ndarray, heading_aware: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """flatsim's closed-form plan and its states ``(n, 5)`` and torques ``(n, 2)`` at ``t``.

    ``heading_aware=False`` is the dissertation's eq 47 quintic (:func:`flatsim.planning.thesis_plan`),
    ``True`` the heading-aware :func:`flatsim.planning.rest_to_rest`.
    """
    if heading_aware:
        traj = planning.rest_to_rest(START[:3], GOAL[:3], DURATION)
    else:
        traj = planning.thesis_plan(tuple(START[:2]), tuple(GOAL[:2]), DURATION)
    return traj.states(t)


def unicycle_flatsys() -> Any:
    """The unicycle ``x' = v cos theta, y' = v sin theta, theta' = omega`` as a python-control
    ``FlatSystem`` with flat output ``(x, y)`` and flag ``z, z', z''`` (``v' = 0`` in the
    forward map, as python-control's own vehicle example does; exact at rest)."""
    import control.flatsys as fs

    def forward(x, u, params=None):
        c, s = np.cos(x[2]), np.sin(x[2])
        v, w = u
        return [np.array([x[0], v * c, -v * w * s]), np.array([x[1], v * s, v * w * c])]

    def reverse(z, params=None):
        zx, zy = z
        v = math.hypot(zx[1], zy[1])
        theta = math.atan2(zy[1], zx[1])
        w = (zx[1] * zy[2] - zy[1] * zx[2]) / v**2 if v > 0 else 0.0
        return np.array([zx[0], zy[0], theta]), np.array([v, w])

    return fs.flatsys(forward, reverse, inputs=2, states=3, name="unicycle")


def plan_python_control(sys_: Any, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``point_to_point`` on a quintic basis (the eq 47 problem exactly) and ``eval`` at ``t``:
    states ``(3, n)`` and inputs ``(2, n)``."""
    import control.flatsys as fs

    traj = fs.point_to_point(sys_, DURATION, START[:3], [0.0, 0.0], GOAL[:3], [0.0, 0.0],
                             basis=fs.PolyFamily(6, DURATION))
    return traj.eval(t)


def plan_ipopt(n_intervals: int, params: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Multiple-shooting CasADi ``Opti``/IPOPT solution of the move on the torque model.

    States ``[x, y, theta, v, omega]`` at ``n_intervals + 1`` nodes, torques piecewise
    constant, one RK4 step (:func:`flatsim.integrate.rk4_step` on CasADi symbols) of the
    generated CasADi ``dynamics`` (eqs 20-24) per interval, minimum ``integral |tau|^2``,
    every state fixed at both ends; initial guess: the straight line at rest heading 0.

    Returns
    -------
    X : ndarray, shape (5, n_intervals + 1)
    U : ndarray, shape (2, n_intervals)
    info : dict
        IPOPT return status and iteration count.
    """
    import casadi as ca

    p = RobotParams().as_array() if params is None else params
    dyn = model.casadi_functions()["dynamics"]
    h = DURATION / n_intervals
    x, u = ca.SX.sym("x", 5), ca.SX.sym("u", 2)
    step = ca.Function("rk4", [x, u], [rk4_step(lambda _t, z: dyn(z, u, p), 0.0, x, h)])
    opti = ca.Opti()
    X, U = opti.variable(5, n_intervals + 1), opti.variable(2, n_intervals)
    opti.minimize(h * ca.sumsqr(U))
    opti.subject_to(X[:, 1:] == step.map(n_intervals)(X[:, :-1], U))
    opti.subject_to(X[:, 0] == START)
    opti.subject_to(X[:, -1] == GOAL)
    s = np.linspace(0.0, 1.0, n_intervals + 1)
    opti.set_initial(X[0, :], GOAL[0] * s)
    opti.set_initial(X[1, :], GOAL[1] * s)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10})
    try:
        value = opti.solve().value
    except RuntimeError:  # not converged: report the last iterate and its status
        value = opti.debug.value
    st = opti.stats()
    return (np.asarray(value(X)).reshape(5, -1), np.asarray(value(U)).reshape(2, -1),
            {"status": st.get("return_status"), "iterations": st.get("iter_count")})


def bench_planning(cfg: Config) -> dict[str, Any]:
    """Planning comparison (section 1): times, ratios to flatsim's eq 47 plan and endpoint errors."""
    t = np.linspace(0.0, DURATION, cfg.plan_instants)
    out: dict[str, Any] = {"instants": cfg.plan_instants, "duration_s": DURATION, "start": START.tolist(),
                           "goal": GOAL.tolist(), "tools": {}}
    tools = out["tools"]
    for key, heading in (("flatsim_eq47", False), ("flatsim_rest_to_rest", True)):
        st, (state, _) = measure(lambda h=heading: plan_flatsim(t, h), repeats=cfg.plan_repeats)
        tools[key] = {"time": st, "endpoint_errors": endpoint_errors(state[0], state[-1])}
    st, (state, _) = measure(lambda: optimal.plan(START[:3], GOAL[:3], DURATION).states(t), repeats=cfg.plan_repeats)
    tools["flatsim_optimal"] = {"time": st, "endpoint_errors": endpoint_errors(state[0], state[-1])}
    eq47 = plan_flatsim(t)[0]
    try:
        sys_ = unicycle_flatsys()
        st, (xs, us) = measure(lambda: plan_python_control(sys_, t), repeats=cfg.pc_repeats)
        full = np.vstack([xs, us]).T
        tools["python_control"] = {
            "time": st, "endpoint_errors": endpoint_errors(full[0], full[-1]),
            "max_position_difference_to_flatsim_m": float(np.abs(full[:, :2] - eq47[:, :2]).max()),
        }
    except ImportError as exc:
        tools["python_control"] = {"skipped": f"python-control not installed ({exc})"}
    st, (X, U, info) = measure(lambda: plan_ipopt(cfg.ipopt_intervals), repeats=cfg.ipopt_repeats, warmup=False)
    tools["casadi_ipopt"] = {"time": st, "endpoint_errors": endpoint_errors(X[:, 0], X[:, -1]),
                             "intervals": cfg.ipopt_intervals, **info}
    base = tools["flatsim_eq47"]["time"]
    for entry in tools.values():
        if "time" in entry:
            entry["ratio_to_flatsim"] = ratio(entry["time"], base)
    return out
