"""Optimal flat trajectories with CasADi (``casadi.Opti`` + IPOPT).

The flat output is one Bernstein polynomial of degree ``N`` in ``tau = t / T`` with
control points ``P_0..P_N``. The rest-to-rest boundary conditions with the requested
headings hold *by construction*, not as constraints:

- ``P_0 = P_1 = P_2 = start``, so ``F'(0) = F''(0) = 0`` (``v = v_dot = 0``);
- ``P_k = start + alpha_k g u(theta_0)`` for ``k = 3, 4, 5`` with ``alpha_3 >= alpha_min > 0``:
  ``F'''(0) = N (N-1) (N-2) alpha_3 g u(theta_0) / T^3`` is the first non-vanishing
  derivative, so the heading at rest is ``theta_0`` exactly (``g`` the gear), and
  ``F''''(0)``, ``F'''''(0)`` on the same line make ``omega = omega_dot = 0`` there: the
  robot is fully at rest and the torques start at zero, as with
  :func:`flatsim.planning.rest_to_rest`;
- the mirror image at the goal, ``P_{N-k} = goal - alpha'_k g u(theta_1)``.

The decision variables are the interior control points ``P_6..P_{N-6}`` and the six
magnitudes ``alpha``. Costs: ``"jerk"`` (integral of ``|F'''|^2``) or ``"snap"``
(``|F''''|^2``), exact by Gauss-Legendre quadrature. Constraints on an interior grid of
``grid`` instants (denser towards the rest ends, see :func:`constraint_grid`), through
the generated CasADi maps (``flat_to_state``, ``wheel_speeds``, and ``dynamics`` /
``inverse_dynamics`` for the reverse branch): ``|v|``, ``|omega|``, wheel speeds and wheel
torques within ``limits * (1 - margin)``; positions, on a uniform grid
``OBSTACLE_FACTOR`` times denser (they are linear in the decision variables), outside
each circular obstacle enlarged by ``margin``. After the solve the plan is checked on a
uniform grid ``check_factor`` (10) times denser than the limit grid, end points included,
with the NumPy maps (:func:`verify`); if anything is violated there the margin is
doubled and the problem solved again.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike

from flatsim import model
from flatsim.model import ParamsLike
from flatsim.planning._common import FloatArray, as_pose, check_duration
from flatsim.planning.heading_aware import rest_to_rest
from flatsim.planning.limits import Limits, LimitsLike
from flatsim.planning.trajectory import FlatTrajectory

#: quadratic costs in the control points (a torque-squared cost on the constraint grid was
#: tried and dropped: the optimiser hides torque peaks between the grid instants)
COSTS = ("jerk", "snap")


@dataclass(frozen=True)
class OptimalPlan:
    """Result of :func:`solve`: the trajectory and what the solver and the check found."""

    trajectory: FlatTrajectory
    cost: float
    status: str
    iterations: int
    solve_time: float
    attempts: int
    margin: float
    #: instants of the limit constraints (obstacles: ``OBSTACLE_FACTOR`` times more, uniform)
    grid: int
    #: instants of the dense check (uniform, ends included): ``check_factor`` times the densest grid
    check_grid: int
    #: over the dense check grid: ``1 - peak / limit`` per limited quantity (>= 0 means met)
    limit_margins: dict[str, float] = field(default_factory=dict)
    #: over the dense check grid: ``distance - radius`` per obstacle (>= 0 means clear)
    obstacle_clearance: list[float] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether every limit margin and obstacle clearance is non-negative (to 1e-9)."""
        return all(m >= -1e-9 for m in self.limit_margins.values()) and all(c >= -1e-9 for c in self.obstacle_clearance)


#: what the planner accepts as obstacles: ``(x, y, radius)`` triples
Obstacles: TypeAlias = Sequence[Sequence[float]] | FloatArray


def obstacle_array(obstacles: Obstacles) -> FloatArray:
    """``obstacles`` as an array ``(n, 3)`` of ``(x, y, radius)``, or ValueError (radius > 0, finite)."""
    arr = np.asarray(list(obstacles), dtype=float).reshape(-1, 3) if len(obstacles) else np.zeros((0, 3))
    if arr.ndim != 2 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)) or np.any(arr[:, 2] <= 0):
        raise ValueError("obstacles: expected (x, y, radius) triples with radius > 0")
    return arr


def bernstein_to_power(N: int) -> FloatArray:
    """``M`` with power coefficients ``c = M @ P`` of ``sum_i B_i^N(tau) P_i``."""
    M = np.zeros((N + 1, N + 1))
    for i in range(N + 1):
        for n in range(i, N + 1):
            M[n, i] = math.comb(N, i) * math.comb(N - i, n - i) * (-1) ** (n - i)
    return M


def _power_from_points(P: FloatArray) -> FloatArray:
    """Power coefficients ``(N+1, 2)`` from control points by forward differences (exact zeros
    for repeated points): ``c_k = C(N, k) Delta^k P_0``."""
    N = len(P) - 1
    return np.stack([math.comb(N, k) * np.diff(P, n=k, axis=0)[0] for k in range(N + 1)])


def trajectory_from_points(P: ArrayLike, duration: float, gear: int) -> FlatTrajectory:
    """The :class:`FlatTrajectory` of a Bernstein polynomial (control points ``(N+1, 2)``)."""
    P = np.asarray(P, dtype=float)
    n = np.arange(len(P))[:, None]
    left = _power_from_points(P) / duration**n
    right = _power_from_points(P[::-1]) / (-duration) ** n  # about tau = 1, u = 1 - tau = -s / T
    return FlatTrajectory(np.array([0.0, duration]), left.T[None], np.array([float(gear)]), right_coeffs=right.T[None])


def derivative_matrices(N: int, tau: FloatArray, orders: Iterable[int]) -> list[FloatArray]:
    """``D_k`` with ``G^(k)(tau_j) = D_k @ P`` (derivatives in tau)."""
    Mb = bernstein_to_power(N)
    n = np.arange(N + 1)
    out = []
    for k in orders:
        fall = np.array([math.perm(int(i), k) if i >= k else 0 for i in n], dtype=float)
        V = np.where(n >= k, tau[:, None] ** np.maximum(n - k, 0), 0.0) * fall
        out.append(V @ Mb)
    return out


def constraint_grid(n: int) -> FloatArray:
    """``n + 6`` interior instants in ``(0, 1)``: ``n`` at the mean of uniform and Chebyshev
    spacing (twice as dense near the rest ends, where the flat map divides by the small
    speed and the torques change fastest) plus 3 geometrically closer to each end
    (``tau_1 / 2, / 4, / 8``), stopping short of where the map's derivatives become
    ill-conditioned."""
    j = np.arange(1, n + 1) / (n + 1)
    core = (j + (1 - np.cos(np.pi * j)) / 2) / 2
    near = core[0] / np.array([2.0, 4.0, 8.0])
    return np.sort(np.concatenate([near, core, 1 - near]))


#: obstacles are checked on a uniform grid this many times denser than the limit grid
#: (positions are linear in the decision variables, so this is cheap)
OBSTACLE_FACTOR = 5


def _point_function(params: FloatArray, gear: int) -> Any:
    """CasADi Function ``jet (8,) -> [v, omega, wheel_r, wheel_l, tau_r, tau_l]`` through generated maps."""
    import casadi as ca

    f = model.casadi_functions()
    w = ca.SX.sym("jet", 8)
    flat = ca.reshape(w, 2, 4).T
    p = ca.DM(params)
    state, tau = f["flat_to_state"](flat, p)
    v = state[3]
    if gear < 0:
        rates = f["dynamics"](state, tau, p)[3:5]
        rev = ca.vertcat(state[0], state[1], state[2] + np.pi, -state[3], state[4])
        tau = f["inverse_dynamics"](rev, ca.vertcat(-rates[0], rates[1]), p)
        v = -state[3]
    wheels = f["wheel_speeds"](ca.vertcat(v, state[4]), p)
    return ca.Function("point", [w], [ca.vertcat(v, state[4], wheels, tau)])


#: control points fixed by the rest conditions at each end (P_0..P_5 and P_{N-5}..P_N)
END_POINTS = 6


def control_point_structure(p0: FloatArray, p1: FloatArray, g: int, N: int) -> tuple[FloatArray, FloatArray, int]:
    """Control points as affine functions of the free variables.

    ``z = [Q (interior points, flattened), alpha_3, alpha_4, alpha_5, alpha'_3, alpha'_4, alpha'_5]``.
    Returns ``(A, b, n_free)`` with ``vec(P) = A z + b``, ``P`` row-major ``(N+1, 2)``.
    """
    n_free = N + 1 - 2 * END_POINTS
    nz = 2 * n_free + 6
    A = np.zeros((N + 1, 2, nz))
    b = np.zeros((N + 1, 2))
    u0 = g * np.array([np.cos(p0[2]), np.sin(p0[2])])
    u1 = g * np.array([np.cos(p1[2]), np.sin(p1[2])])
    for i in range(END_POINTS):
        b[i] = p0[:2]
        b[N - i] = p1[:2]
    for j, i in enumerate((3, 4, 5)):
        A[i, :, 2 * n_free + j] = u0
        A[N - i, :, 2 * n_free + 3 + j] = -u1
    for k in range(n_free):
        A[END_POINTS + k, 0, 2 * k] = 1.0
        A[END_POINTS + k, 1, 2 * k + 1] = 1.0
    return A.reshape(2 * (N + 1), nz), b.reshape(-1), n_free


def solve(
    start: ArrayLike,
    goal: ArrayLike,
    duration: float,
    params: ParamsLike | None = None,
    *,
    limits: LimitsLike = None,
    obstacles: Obstacles = (),
    cost: str = "jerk",
    degree: int = 15,
    grid: int = 40,
    margin: float = 0.01,
    check_factor: int = 10,
    direction: str = "auto",
    max_attempts: int = 4,
    ipopt_options: dict[str, Any] | None = None,
) -> OptimalPlan:
    """Optimal rest-to-rest flat trajectory (see the module docstring); full result.

    Parameters
    ----------
    start, goal : array_like, shape (3,)
        Poses ``(x, y, theta)``; met exactly (rest, headings) by construction.
    duration : float
        ``T > 0``.
    params : RobotParams, optional
        Default Table 3.
    limits : Limits or mapping, optional
        ``v``, ``omega``, ``wheel_speed``, ``torque`` bounds.
    obstacles : sequence of (x, y, radius)
        Circles the axle midpoint must stay out of (enlarge them by the robot's radius).
    cost : {"jerk", "snap"}
    degree : int
        Polynomial degree ``N`` in [13, 24] (``N - 11`` free interior control points).
    grid : int
        Interior constraint instants.
    margin : float
        Relative safety margin on the constraint grid (on a failed check both the margin and
        the grid are doubled and the problem is solved again, from the previous solution).
    check_factor : int
        The check grid is this many times denser than the constraint grid.
    direction : {"auto", "forward", "reverse"}
        Gear; ``"auto"`` takes :func:`flatsim.planning.rest_to_rest`'s choice.
    ipopt_options : dict, optional
        Extra IPOPT options (``{"max_iter": 500}`` ...).

    Raises
    ------
    ValueError
        Bad input, or IPOPT finds no feasible plan (e.g. limits too tight for ``T``:
        see :func:`flatsim.planning.min_duration`).
    """
    import casadi as ca

    p0, p1 = as_pose("start", start), as_pose("goal", goal)
    T = check_duration(duration)
    if cost not in COSTS:
        raise ValueError(f"cost must be one of {COSTS}, got {cost!r}")
    if not (isinstance(degree, int) and 13 <= degree <= 24):
        raise ValueError(f"degree must be an integer in [13, 24], got {degree!r}")
    if not (isinstance(grid, int) and grid >= 4):
        raise ValueError(f"grid must be an integer >= 4, got {grid!r}")
    if not (0 <= margin < 0.5):
        raise ValueError(f"margin must be in [0, 0.5), got {margin!r}")
    lim = Limits.coerce(limits)
    obs = obstacle_array(obstacles)
    pvec = model.params_array(params)
    # initial guess and gear from the closed-form heading-aware plan
    guess = rest_to_rest(p0, p1, T, direction=direction)
    g = int(guess.gear[0])
    N = degree
    A, b, n_free = control_point_structure(p0, p1, g, N)
    heads = [2 * n_free, 2 * n_free + 3]  # alpha_3 and alpha'_3: must stay positive
    chord = float(np.linalg.norm(p1[:2] - p0[:2]))
    alpha_min = 1e-3 * chord
    fit_tau = np.linspace(0, 1, 8 * N)
    B0 = derivative_matrices(N, fit_tau, [0])[0]  # (K, N+1)
    # least squares on positions: kron(B0, I2) (A z + b) ~ F_guess
    B0k = np.kron(B0, np.eye(2))
    target = guess.eval(fit_tau * T, order=0)[:, 0].reshape(-1)
    z0 = np.asarray(np.linalg.lstsq(B0k @ A, target - B0k @ b, rcond=None)[0], dtype=float)
    z0[heads] = np.maximum(z0[heads], 10 * alpha_min)
    z0 = push_out_of_obstacles(z0, n_free, obs, p0, p1)

    xq, wq = np.polynomial.legendre.leggauss(N)
    tq = (xq + 1) / 2
    Dq = {3: derivative_matrices(N, tq, [3])[0], 4: derivative_matrices(N, tq, [4])[0]}
    point1 = _point_function(pvec, g)
    names = {"v": [0], "omega": [1], "wheel_speed": [2, 3], "torque": [4, 5]}

    def build(m: float, cost: str, grid: int) -> tuple[ca.Opti, ca.MX, ca.MX]:
        D = derivative_matrices(N, constraint_grid(grid), [0, 1, 2, 3])
        tau_obs = np.arange(1, OBSTACLE_FACTOR * grid + 1) / (OBSTACLE_FACTOR * grid + 1)
        D_obs = derivative_matrices(N, tau_obs, [0])[0]
        point = point1.map(grid + 6)
        opti = ca.Opti()
        z = opti.variable(len(z0))
        P = ca.reshape(ca.mtimes(ca.DM(A), z) + ca.DM(b), 2, N + 1).T  # (N+1, 2)
        jets = [ca.mtimes(ca.DM(Dk), P) / T**k for k, Dk in enumerate(D)]  # (grid, 2) each
        stacked = ca.vertcat(*[J.T for J in jets])  # (8, n_grid)
        out = point(stacked)  # (6, n_grid)
        order = 3 if cost == "jerk" else 4
        Gq = ca.mtimes(ca.DM(Dq[order]), P)  # (nq, 2), derivatives in tau
        J = ca.sum1(ca.DM(wq / 2) * ca.sum2(Gq**2)) / T ** (2 * order - 1)
        for name, bound in lim.items().items():
            for row in names[name]:
                opti.subject_to(opti.bounded(-bound * (1 - m), out[row, :], bound * (1 - m)))
        if len(obs):
            pos = ca.mtimes(ca.DM(D_obs), P)
            for cx, cy, r in obs:
                d2 = (pos[:, 0] - cx) ** 2 + (pos[:, 1] - cy) ** 2
                opti.subject_to(d2 >= (r * (1 + m)) ** 2)
        for i in heads:
            opti.subject_to(z[i] >= alpha_min)
        return opti, z, J

    # scale the cost by its value at the initial guess (IPOPT prefers O(1))
    opts: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-9,
            "ipopt.max_iter": 1000}
    opts.update({f"ipopt.{k}": v for k, v in (ipopt_options or {}).items()})
    m = margin
    t0 = time.perf_counter()
    iterations = 0

    def run(m: float, cost: str, grid: int, z_init: FloatArray) -> tuple[ca.OptiSol, ca.MX, ca.MX]:
        opti, z, J = build(m, cost, grid)
        J0 = float(ca.Function("J", [z], [J])(z_init))
        opti.minimize(J / max(J0, 1e-300))
        opti.set_initial(z, z_init)
        opti.solver("ipopt", opts)
        try:
            sol = opti.solve()
        except RuntimeError:
            stats = opti.stats()
            raise ValueError(
                f"limits/obstacles: IPOPT found no feasible plan in {T} s ({stats.get('return_status')}); "
                f"relax the limits, lengthen the duration (see planning.min_duration) or move the obstacles"
            ) from None
        return sol, z, J

    attempt = 0
    while True:
        attempt += 1
        sol, z, J = run(m, cost, grid, z0)
        stats = sol.stats()
        iterations += int(stats.get("iter_count", 0))
        zs = np.array(sol.value(z)).reshape(-1)
        Pv = (A @ zs + b).reshape(N + 1, 2)
        traj = trajectory_from_points(Pv, T, g)
        n_check = check_factor * max(grid + 6, OBSTACLE_FACTOR * grid if len(obs) else 0)
        limit_margins, clearance, check_n = verify(traj, pvec, lim, obs, n_check)
        if all(v >= 0 for v in limit_margins.values()) and all(c >= 0 for c in clearance):
            break
        if attempt >= max_attempts:
            raise ValueError(f"limits/obstacles: the plan still violates the check grid after {max_attempts} attempts "
                             f"(margins {limit_margins}, clearance {clearance}); raise grid or margin")
        # between-grid peaks: refine the grid, and widen the margin
        grid *= 2
        m = max(2 * m, 0.005)
    return OptimalPlan(traj, float(sol.value(J)), str(stats.get("return_status")), iterations,
                       time.perf_counter() - t0, attempt, m, grid + 6, check_n, limit_margins, clearance)


def verify(traj: FlatTrajectory, params: ParamsLike | None, limits: LimitsLike, obstacles: Obstacles,
           n: int) -> tuple[dict[str, float], list[float], int]:
    """Margins of a plan on a uniform grid of ``n + 1`` instants (ends included), NumPy maps.

    Returns ``({quantity: 1 - peak / limit}, [distance - radius per obstacle], n_points)``.
    """
    lim = Limits.coerce(limits)
    t = np.linspace(0, traj.duration, n + 1)
    state, torque = traj.states(t, params)
    wheels = np.abs(model.wheel_speeds(state[:, 3], state[:, 4], params))
    peaks = {"v": np.abs(state[:, 3]).max(), "omega": np.abs(state[:, 4]).max(),
             "wheel_speed": wheels.max(), "torque": np.abs(torque).max()}
    margins = {k: float(1 - peaks[k] / v) for k, v in lim.items().items()}
    obs = obstacle_array(obstacles) if len(obstacles) else np.zeros((0, 3))
    clearance = [float(np.min(np.hypot(state[:, 0] - cx, state[:, 1] - cy)) - r) for cx, cy, r in obs]
    return margins, clearance, n + 1


def push_out_of_obstacles(z: FloatArray, n_free: int, obs: FloatArray, p0: FloatArray,
                           p1: FloatArray) -> FloatArray:
    """Move free control points that lie inside an (enlarged) obstacle out of it, radially."""
    z = z.copy()
    chord = p1[:2] - p0[:2]
    normal = np.array([-chord[1], chord[0]]) / max(np.linalg.norm(chord), 1e-300)
    for k in range(n_free):
        q = z[2 * k : 2 * k + 2]
        for cx, cy, r in obs:
            d = q - (cx, cy)
            dist = float(np.linalg.norm(d))
            if dist < 1.3 * r:
                direction = d / dist if dist > 1e-9 * r else normal
                q = np.array([cx, cy]) + 1.5 * r * direction
        z[2 * k : 2 * k + 2] = q
    return z


def plan(
    start: ArrayLike,
    goal: ArrayLike,
    duration: float,
    params: ParamsLike | None = None,
    *,
    limits: LimitsLike = None,
    obstacles: Obstacles = (),
    cost: str = "jerk",
    **kwargs: Any,
) -> FlatTrajectory:
    """Optimal rest-to-rest :class:`FlatTrajectory` (see :func:`solve` for the options).

    The boundary conditions (rest, headings) hold exactly; the limits and obstacles hold
    on a check grid 10 times denser than the optimiser's (ends included).
    """
    return solve(start, goal, duration, params, limits=limits, obstacles=obstacles, cost=cost, **kwargs).trajectory


__all__ = ["COSTS", "OptimalPlan", "bernstein_to_power", "plan", "solve", "trajectory_from_points",
           "verify"]
