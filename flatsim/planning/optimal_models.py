"""Optimal rest-to-rest plans for any model of :mod:`flatsim.models` (CasADi ``Opti`` + IPOPT).

The construction of :mod:`flatsim.planning.optimal` (one Bernstein polynomial of degree
``N`` in ``tau = t / T``; rest and the requested headings at both ends by construction of
the first and last six control points; a jerk or snap cost, exact by Gauss-Legendre
quadrature; circular obstacles on a dense grid), with the limits of the model as path
constraints on the constraint grid (:func:`flatsim.planning.optimal.constraint_grid`), each
tightened by the margin ``margin`` so that the dense check after the solve passes:

- the model's own geometric limits (``Model.limits``: steering angle, curvature, jack-knife
  angle, updated by ``limits``) through its generated CasADi map ``<model>_limit_values``
  (the twin of ``Model.limit_values``);
- bounds on the magnitude of any state or input by name (``{"v": 0.5, "delta_dot": 0.8}``)
  through ``<model>_flat_to_state`` and ``<model>_flat_to_input`` (jet rows ``F .. F^(K)``).

After the solve the plan is checked on a grid ten times denser with
:func:`flatsim.planning.models.check_model_limits` (the NumPy maps, the exact limits at the
two rests). A violation there can only fall between grid points (or belong to a limit a
hand-written model gives without a CasADi twin, which is then checked only): the grid and the
margin are doubled and the plan solved again, from the last solution, up to ``max_attempts``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from flatsim.planning._common import as_pose, check_duration
from flatsim.planning.heading_aware import rest_to_rest
from flatsim.planning.models import Model, check_model_limits, limit_bounds, param_vector, resolve
from flatsim.planning.optimal import (
    COSTS,
    OBSTACLE_FACTOR,
    Obstacles,
    constraint_grid,
    control_point_structure,
    derivative_matrices,
    obstacle_array,
    push_out_of_obstacles,
    trajectory_from_points,
)
from flatsim.planning.trajectory import FlatTrajectory


def plan_model(model: str | Model, start: ArrayLike, goal: ArrayLike, duration: float,
               params: Mapping[str, float] | None = None, *, limits: Mapping[str, float] | None = None,
               obstacles: Obstacles = (), cost: str = "jerk", degree: int = 15, grid: int = 40,
               margin: float = 0.01, max_attempts: int = 4) -> FlatTrajectory:
    """Optimal rest-to-rest plan of ``model`` (forward gear) meeting ``limits`` and clearing ``obstacles``.

    Parameters
    ----------
    model : str or Model
    start, goal : poses ``(x, y, theta)`` of the flat output and its body's heading, met exactly.
    duration : float
    params : dict, optional
        Model parameters by ``param_names`` (default ``default_params``).
    limits : mapping, optional
        Updates of the model's own ``limits`` (``{"delta_max": 0.2}``) and bounds on state or
        input magnitudes by name (``{"v": 0.45}``); all are imposed on the constraint grid
        (``grid`` points, tightened by ``margin``) and checked on a grid ten times denser after
        the solve.
    grid, margin, max_attempts : int, float, int
        Constraint grid size, relative margin, and the solves allowed when the dense check
        finds a violation between grid points (each doubles ``grid`` and ``margin``).
    obstacles : sequence of (x, y, radius)
    cost : {"jerk", "snap"}

    Raises
    ------
    ValueError
        Bad input, no feasible plan, or a plan that still violates a limit after ``max_attempts``.
    """
    import casadi as ca

    m = resolve(model)
    p0, p1 = as_pose("start", start), as_pose("goal", goal)
    T = check_duration(duration)
    if cost not in COSTS:
        raise ValueError(f"cost must be one of {COSTS}, got {cost!r}")
    bounds = limit_bounds(m, limits)
    names = list(m.state_names) + list(m.input_names)
    imposed = {k: v for k, v in bounds.items() if k in names}
    obs = obstacle_array(obstacles)
    pvec = param_vector(m, params)
    funcs = m.casadi_functions()
    to_state, to_input = funcs[f"{m.name}_flat_to_state"], funcs[f"{m.name}_flat_to_input"]
    K = m.flat_order
    guess = rest_to_rest(p0, p1, T, direction="forward")
    N = degree
    A, b, n_free = control_point_structure(p0, p1, 1, N)
    heads = [2 * n_free, 2 * n_free + 3]
    alpha_min = 1e-3 * float(np.linalg.norm(p1[:2] - p0[:2]))
    fit_tau = np.linspace(0, 1, 8 * N)
    B0k = np.kron(derivative_matrices(N, fit_tau, [0])[0], np.eye(2))
    target = guess.eval(fit_tau * T, order=0)[:, 0].reshape(-1)
    z0 = np.asarray(np.linalg.lstsq(B0k @ A, target - B0k @ b, rcond=None)[0], dtype=float)
    z0[heads] = np.maximum(z0[heads], 10 * alpha_min)
    z0 = push_out_of_obstacles(z0, n_free, obs, p0, p1)
    xq, wq = np.polynomial.legendre.leggauss(N)
    order = 3 if cost == "jerk" else 4
    Dq = derivative_matrices(N, (xq + 1) / 2, [order])[0]
    jet_sym = ca.SX.sym("jet", K + 1, 2)
    args = [jet_sym, ca.DM(pvec)] if to_state.n_in() > 1 else [jet_sym]
    outs = [to_state(*args), to_input(*args)]
    lim_fn = funcs.get(f"{m.name}_limit_values")
    geometric: list[str] = []  # limit_values' outputs (|value|), in Model.limits order
    if lim_fn is not None and m.limits:
        geometric = list(m.limits)
        outs.append(lim_fn(*args[:lim_fn.n_in()]))
    point = ca.Function("point", [jet_sym], [ca.vertcat(*outs)])
    rows = {k: names.index(k) for k in imposed}
    squared = {k: len(names) + i for i, k in enumerate(geometric) if k not in rows}
    imposed |= {k: bounds[k] for k in squared}
    mrg, attempt = margin, 0
    while True:
        attempt += 1
        D = derivative_matrices(N, constraint_grid(grid), list(range(K + 1)))
        opti = ca.Opti()
        z = opti.variable(len(z0))
        P = ca.reshape(ca.mtimes(ca.DM(A), z) + ca.DM(b), 2, N + 1).T
        jets = [ca.mtimes(ca.DM(Dk), P) / T**k for k, Dk in enumerate(D)]
        for i in range(jets[0].size1()):
            out = point(ca.vertcat(*[J[i, :] for J in jets]))
            for k, row in rows.items():
                opti.subject_to(opti.bounded(-imposed[k] * (1 - mrg), out[row], imposed[k] * (1 - mrg)))
            for k, row in squared.items():  # |value|^2: smooth where the value changes sign (|.| is not)
                opti.subject_to(out[row] ** 2 <= (imposed[k] * (1 - mrg)) ** 2)
        if len(obs):
            tau_obs = np.arange(1, OBSTACLE_FACTOR * grid + 1) / (OBSTACLE_FACTOR * grid + 1)
            pos = ca.mtimes(ca.DM(derivative_matrices(N, tau_obs, [0])[0]), P)
            for cx, cy, r in obs:
                opti.subject_to((pos[:, 0] - cx) ** 2 + (pos[:, 1] - cy) ** 2 >= (r * (1 + mrg)) ** 2)
        for i in heads:
            opti.subject_to(z[i] >= alpha_min)
        Gq = ca.mtimes(ca.DM(Dq), P)
        J = ca.sum1(ca.DM(wq / 2) * ca.sum2(Gq**2)) / T ** (2 * order - 1)
        J0 = float(ca.Function("J", [z], [J])(z0))
        opti.minimize(J / max(J0, 1e-300))
        opti.set_initial(z, z0)
        opti.solver("ipopt", {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-9})
        try:
            sol = opti.solve()
        except RuntimeError:
            raise ValueError(f"limits/obstacles: IPOPT found no feasible plan of {m.name} in {T} s; relax the "
                             "limits, lengthen the duration (planning.models.min_duration_model) or move the "
                             "obstacles") from None
        zs = np.array(sol.value(z)).reshape(-1)
        traj = trajectory_from_points((A @ zs + b).reshape(N + 1, 2), T, 1)
        report = check_model_limits(m, traj, params, limits)
        t = np.linspace(0, T, 10 * OBSTACLE_FACTOR * grid + 1)
        pos_t = traj.eval(t, order=0)[:, 0]
        clear = all(float(np.min(np.hypot(pos_t[:, 0] - cx, pos_t[:, 1] - cy))) >= r for cx, cy, r in obs)
        if report.ok and clear:
            return traj
        if attempt >= max_attempts:
            worst = report.worst
            raise ValueError(f"limits.{worst[0]}: the optimal plan still reaches {worst[1]:.4g} of its bound after "
                             f"{max_attempts} attempts (between the points of a grid of {grid}; a limit without "
                             "a CasADi twin is checked only)")
        grid, mrg = 2 * grid, max(2 * mrg, 0.005)
        z0 = zs if math.isfinite(float(np.sum(zs))) else z0
