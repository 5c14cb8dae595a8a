"""The closed loop of a team: every robot's law and plant, written once over backend columns.

:func:`robot_rates` is one set of robots with known references (evaluated on NumPy
columns, or built once as a CasADi expression by :mod:`flatsim.sim.casadi_graph`);
:func:`closed_loop_rate` evaluates the whole team level by level on NumPy.
:class:`ClosedLoop` is what the integrators take: the team, the plant and the law
settings of a scenario, with the step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
import numpy.typing as npt

from flatsim import control
from flatsim.backend import NumpyBackend
from flatsim.control import FLAT_GAINS, PID_GAINS
from flatsim.scenarios import Perturbations, Scenario
from flatsim.sim.layout import AUX, BC, EXO, KIND_FLATNESS, KIND_PID, LAW_NAMES, NOMINAL, STATE, E, N, P, S
from flatsim.sim.plant import Plant, inner_loop_torques, plant_for, wheel_torques
from flatsim.sim.references import follower_reference
from flatsim.sim.team import Team, build_team

if TYPE_CHECKING:
    from flatsim.backend import Backend, Col, Cols, Rows
    from flatsim.model import FloatArray


@dataclass(frozen=True)
class ClosedLoop:
    """A team's closed loop as the integrators see it.

    ``team`` the batch layout, ``plant`` the robots, ``epsilon`` the regularisation speed of
    eq 38's ``1/v`` (m/s), ``pid_filter`` the PID derivative filter ``N`` (rad/s),
    ``perturbations`` the exogenous signals, ``h`` the RK4 step (s) and ``n_steps`` the
    steps of the horizon, ``record_every`` the steps between recorded samples.
    """

    team: Team
    plant: Plant
    epsilon: float
    pid_filter: float
    perturbations: Perturbations
    h: float
    n_steps: int
    record_every: int

    @classmethod
    def of(cls, sc: Scenario, team: Team | None = None) -> ClosedLoop:
        """The closed loop of scenario ``sc`` (its team laid out by :func:`build_team`)."""
        n_steps = int(round(sc.duration / sc.dt))
        return cls(team if team is not None else build_team(sc), plant_for(sc), sc.epsilon, sc.pid_filter,
                   sc.perturbations, sc.duration / n_steps, n_steps, sc.record_every)

    @property
    def delayed(self) -> bool:
        """Whether followers of leaders receive a delayed broadcast."""
        return self.perturbations.leader_delay > 0

    @property
    def laws(self) -> frozenset[str]:
        """The laws present in the team (only those are built)."""
        return laws_of(self.team.kind)


def laws_of(kinds: npt.NDArray[np.int_]) -> frozenset[str]:
    """Names of the laws of robots of ``kinds`` (:data:`flatsim.sim.layout.LAW_NAMES`)."""
    return frozenset(LAW_NAMES[int(k)] for k in np.unique(kinds))


def follower_inputs(B: Backend, parent_bc: Cols, params: Cols) -> tuple[Rows, Cols, Col]:
    """What a follower's law takes from its parent's :data:`BC` broadcast: its reference rows
    (eqs 28-30, on the parent's pose or relayed reference by ``follow``), the heading jet of
    the frame they were built in, and the parent's speed (eq 68 as printed). The one place
    this wiring is written: the NumPy team rate, the CasADi graph and the fused kernel use it."""
    l, phi = params[P.l_phi]  # noqa: E741 (the dissertation's l)
    ref, frame = follower_reference(B, parent_bc, l, phi, params[P.follow_reference])
    return ref, frame, parent_bc[BC.speed]


def robot_rates(B: Backend, X: Cols, ref: Rows, frame: Cols | None, lead_speed: Col, nominal: Cols, exo: Cols,
                params: Cols, eps: Col, n_filter: Col, laws: frozenset[str], plant: Plant) -> tuple[Cols, Cols, Cols]:
    """Closed-loop rates of a set of robots with known references (columns, any backend).

    ``X`` the state columns (:data:`STATE`), ``ref`` rows ``F_ref..F_ref'''`` and ``frame``
    the heading jet they were built with (``None`` for leaders, which relay their own
    motion as the reference their ``follow = "reference"`` descendants rest on),
    ``lead_speed`` the parent's broadcast speed (eq 68 as printed), ``nominal``
    the :data:`NOMINAL` open-loop signals, ``exo`` the :data:`EXO` columns (wheel
    disturbance torques, then the noise on ``x, y, theta, v`` that the controller
    measures), ``params`` the columns of the parameter layout :data:`P`; the kind masks
    blend the laws in ``laws`` (only those are built). On the torque plant the laws' speed
    and yaw-rate commands go through the inner loop of
    :func:`flatsim.sim.plant.inner_loop_torques`; the flatness law then feeds back the
    *measured* speed ``v`` (the compensator state ``v_c`` of eq 37 becomes the inner loop's
    speed command, ``v_dot = u_bar + k_v (v_c - v)``, which makes ``v_c - v`` an integral of
    any unmodelled acceleration: a constant wheel torque leaves no steady position error).
    Returns ``(rates, aux, broadcast)`` (:data:`STATE`, :data:`AUX`, :data:`BC` columns).
    """
    m_ol, m_fl, m_pid = params[P.masks]
    # what the controller measures (without noise, the very same expressions as the state,
    # so that CasADi shares sin/cos of the heading between the law and the plant)
    noise = exo[E.noise_pose]
    pose = [X[i] + noise[i] for i in range(3)] if plant.noisy else X[S.pose]
    v_c = X[S.v_c]
    # the speed the flatness law feeds back: on the kinematic plant the compensator state of
    # eq 37 *is* the robot's speed; on the torque plant the robot's measured speed (the
    # compensator state is then the controller's internal speed command for the inner loop)
    v_meas = v_c if plant.kind == "kinematic" else (X[S.v] + exo[E.noise_speed] if plant.noisy else X[S.v])
    zero = B.zeros_like(X[0])
    v_cmd, omega, u_bar, u_bar_dot, omega_dot, omega_ddot = zero, zero, zero, zero, zero, zero
    d_int, d_filt = [zero, zero], [zero, zero]
    rx, ry = ref[0][0], ref[0][1]
    if "flatness" in laws:
        gains = dict(zip(FLAT_GAINS, params[P.flat_gains], strict=True))
        fo = control.flatness_law(B, pose, v_meas, ref, gains, eps)
        v_cmd, omega, u_bar = m_fl * v_c, m_fl * fo.omega, m_fl * fo.u_bar
        u_bar_dot, omega_dot, omega_ddot = m_fl * fo.u_bar_dot, m_fl * fo.omega_dot, m_fl * fo.omega_ddot
    if "pid" in laws:
        gains = dict(zip(PID_GAINS, params[P.pid_gains], strict=True))
        po = control.pid_law(B, pose, ref, lead_speed, X[S.integral], X[S.filt], gains, n_filter,
                             params[P.printed], eps)
        v_cmd, omega = v_cmd + m_pid * po.v, omega + m_pid * po.omega
        d_int = [m_pid * e for e in po.integral_dot]
        d_filt = [m_pid * e for e in po.filter_dot]
    if "open_loop" in laws:
        nv, nw, nu, nwd, nrx, nry = nominal[N.open_loop]
        v_cmd, omega, u_bar = v_cmd + m_ol * nv, omega + m_ol * nw, u_bar + m_ol * nu
        omega_dot = omega_dot + m_ol * nwd
        rx, ry = m_ol * nrx + (1 - m_ol) * rx, m_ol * nry + (1 - m_ol) * ry
    # the speed a robot reports: the measured one where the flatness law feeds it back
    v_bc = v_cmd if plant.kind == "kinematic" or "flatness" not in laws else v_cmd + m_fl * (v_meas - v_c)
    rows, head = control.broadcast(B, pose, v_bc, u_bar, omega, u_bar_dot, omega_dot, omega_ddot)
    if frame is None:  # a leader: its reference for the descendants is its own motion
        relay_rows, relay_frame = rows, head
    else:
        relay_rows, relay_frame = ref, frame
    controller_rates = [m_fl * u_bar, *d_int, *d_filt]
    if plant.kind == "kinematic":
        c, s = B.cos(X[2]), B.sin(X[2])
        rates = [v_cmd * c, v_cmd * s, omega, zero, zero, *controller_rates]
        aux = [v_cmd, omega, rx, ry, zero, zero]
    else:
        measured = [*pose, v_meas, X[S.omega]]
        nominal_params = [B.full_like(X[0], v) for v in plant.nominal]
        command = inner_loop_torques(B, nominal_params, measured, v_cmd, omega, u_bar, omega_dot, plant.inner_gains)
        tau = wheel_torques(B, plant, X[S.body], command, exo)
        actual = [B.full_like(X[0], v) for v in plant.actual]
        rates = [*B.call("dynamics", X[S.body], tau, actual), *controller_rates]
        applied = [B.clip(t, -plant.torque_limit, plant.torque_limit) for t in command] \
            if plant.torque_limit is not None else command
        aux = [X[S.v], X[S.omega], rx, ry, *applied]
    bc = [*[c for row in rows for c in row], *head, v_bc, *[c for row in relay_rows[:4] for c in row], *relay_frame]
    return rates, aux, bc


def closed_loop_rate(B: Backend, loop: ClosedLoop, X: Cols, plan_rows: Rows, nominal: Cols, exo: Cols,
                     delayed: Cols | None = None) -> tuple[Cols, dict[str, Col]]:
    """Rates of the whole team, level by level (columns over robots; NumPy backend).

    Leaders track ``plan_rows`` (rows ``F_d..F_d'''``), followers the reference eqs 28-30
    build from their parent's broadcast. ``nominal`` holds the :data:`NOMINAL` columns of
    the open-loop robots only (order of ``team.open_loop``); ``exo`` the :data:`EXO`
    columns, one entry per robot or one shared by all; ``delayed``, if given, the leaders'
    broadcast columns that their followers receive instead of the live ones.
    Returns ``(rates, aux)`` (aux by :data:`AUX` name).
    """
    team = loop.team
    n = team.n
    snap = [c[0] for c in nominal[N.plan_snap]]
    nominal = [B.scatter(c, team.open_loop, n) for c in nominal]
    Pm = team.param_matrix()
    rates_parts: list[Cols] = []
    aux_parts: list[Cols] = []
    bc_parts: list[Cols] = []
    for g in team.groups:
        s = g.robots
        n_s = s.stop - s.start
        Ps = [Pm[:, k][s] for k in range(P.size)]
        if g.level == 0:
            ref = [[B.full(n_s, plan_rows[r][0]), B.full(n_s, plan_rows[r][1])] for r in range(4)]
            ref.append([B.full(n_s, snap[0]), B.full(n_s, snap[1])])
            frame, lead_speed = None, B.full(n_s, 0.0)
        else:
            bc = [B.gather(B.concat([part[k] for part in bc_parts]), team.parent[s]) for k in range(BC.size)]
            ref, frame, lead_speed = follower_inputs(B, bc, Ps)
        exo_s = [c[s] if len(c) == n else B.full(n_s, c[0]) for c in exo]
        rates, aux, bc_s = robot_rates(
            B, [c[s] for c in X], ref, frame, lead_speed, [c[s] for c in nominal], exo_s, Ps,
            B.full(n_s, loop.epsilon), B.full(n_s, loop.pid_filter), laws_of(team.kind[s]), loop.plant,
        )
        rates_parts.append(rates)
        aux_parts.append(aux)
        bc_parts.append([c[s] for c in delayed] if delayed is not None and g.level == 0 else bc_s)
    team_rates = [B.concat([p[k] for p in rates_parts]) for k in range(len(STATE))]
    team_aux = {name: B.concat([p[k] for p in aux_parts]) for k, name in enumerate(AUX)}
    return team_rates, team_aux


class NumpyRate(Protocol):
    """The team's rate over NumPy arrays (see :func:`numpy_rate`)."""

    def __call__(self, X: FloatArray, plan_rows: FloatArray, nominal: FloatArray, exo: FloatArray,
                 delayed: FloatArray | None = None) -> tuple[FloatArray, FloatArray]: ...


def numpy_rate(loop: ClosedLoop) -> NumpyRate:
    """The team's rate over NumPy arrays: ``rate(X (n, n_state), plan_rows (4, 2),
    nominal (n_ol, 6), exo (n_exo, 6), delayed=None) -> (X', aux (n, len(AUX)))``."""
    B = NumpyBackend()

    def rate(X: FloatArray, plan_rows: FloatArray, nominal: FloatArray, exo: FloatArray,
             delayed: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
        rows = [[plan_rows[r, 0], plan_rows[r, 1]] for r in range(4)]
        rates, aux = closed_loop_rate(
            B, loop, [X[:, i] for i in range(X.shape[1])], rows, [nominal[:, k] for k in range(nominal.shape[1])],
            [exo[:, k] for k in range(exo.shape[1])],
            None if delayed is None else [delayed[:, k] for k in range(BC.size)],
        )
        return np.stack(rates, axis=-1), np.stack([aux[k] for k in AUX], axis=-1)

    return rate


#: m, a position beyond which a run counts as a runaway
RUNAWAY = 1e6
#: RK4's stability limit on the negative real axis, ``|lambda| h < 2.785``
RK4_STABLE = 2.785


class DivergenceError(RuntimeError):
    """A run's state became non-finite or ran away (see :func:`check_divergence`)."""


def fastest_pole(loop: ClosedLoop) -> float:
    """Estimate (1/s) of the fastest closed-loop pole of the team, for the largest stable step.

    Flatness robots: the roots of ``s^2 + rho1 s + rho0`` (eqs 55-56). PID robots: the
    channel ``e' = -(kp e + ki I + kd N (e - z))``, ``I' = e``, ``z' = N (e - z)`` (eq 68
    with its derivative filter, unit plant gain, so an estimate). Torque plant: the inner
    loop's ``k_v``, ``k_omega``.
    """
    team = loop.team
    rates = [0.0]
    for i in range(team.n):
        if team.kind[i] == KIND_FLATNESS:
            r0x, r1x, r0y, r1y = team.flat_gains[i]
            for r0, r1 in ((r0x, r1x), (r0y, r1y)):
                rates.append(float(np.max(np.abs(np.roots([1.0, r1, r0])))))
        elif team.kind[i] == KIND_PID:
            n_f = loop.pid_filter
            for kp, ki, kd in (team.pid_gains[i, :3], team.pid_gains[i, 3:]):
                a = np.array([[-kp - kd * n_f, -ki, kd * n_f], [1.0, 0.0, 0.0], [n_f, 0.0, -n_f]])
                rates.append(float(np.max(np.abs(np.linalg.eigvals(a)))))
    if loop.plant.kind == "torque":
        rates.extend(abs(k) for k in loop.plant.inner_gains)
    return max(rates)


def check_divergence(loop: ClosedLoop, X: FloatArray, t: FloatArray | float) -> None:
    """Raise :class:`DivergenceError` if a state of ``X`` (``(n, n_state)`` or ``(n_t, n,
    n_state)`` at times ``t``) is non-finite or a position exceeds :data:`RUNAWAY`.

    The one-line message names the first bad (variant, robot), the time and the likely
    cause: a step above RK4's stability limit ``|lambda| dt < 2.785`` for the fastest pole of
    :func:`fastest_pole`, or else an unstable closed loop. Cheap: meant for each integration
    chunk, not each step.
    """
    Xs = X.reshape(-1, *X.shape[-2:])
    times = np.atleast_1d(np.asarray(t, dtype=float))
    bad = ~np.isfinite(Xs).all(axis=-1) | (np.abs(Xs[..., :2]) > RUNAWAY).any(axis=-1)
    if not bad.any():
        return
    k, i = (int(v[0]) for v in np.nonzero(bad))
    team = loop.team
    what = "non-finite state" if not np.isfinite(Xs[k, i]).all() else f"position beyond {RUNAWAY:g} m"
    pole = fastest_pole(loop)
    dt_max = RK4_STABLE / pole if pole > 0 else float("inf")
    cause = (f"the step dt = {loop.h:g} s exceeds RK4's stable limit {dt_max:.3g} s for the fastest closed-loop pole "
             f"(about {pole:.3g} 1/s): lower dt") if loop.h > dt_max else \
        f"an unstable closed loop (gains, perturbations or limits), not the step (dt = {loop.h:g} s <= {dt_max:.3g} s)"
    when = times[min(k, len(times) - 1)]
    raise DivergenceError(f"run diverged: {team.variant[i]}/{team.robot[i]} has a {what} at t = {when:.4g} s; "
                          f"likely cause: {cause}")


def initial_state(team: Team) -> FloatArray:
    """``(n, len(STATE))``: every robot at rest at its scenario pose, controller states zero."""
    X0 = np.zeros((team.n, len(STATE)))
    X0[:, S.pose] = team.start
    return X0


__all__ = ["EXO", "NOMINAL", "RUNAWAY", "ClosedLoop", "DivergenceError", "check_divergence", "closed_loop_rate",
           "fastest_pole", "initial_state", "laws_of", "numpy_rate",
           "robot_rates"]
