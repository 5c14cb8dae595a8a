"""Closed-loop simulation of a leader-follower team (dissertation chapter 5).

The plant of every robot is the unicycle of eq 9 driven by speed and yaw rate; the
flatness controller adds its compensator state ``v`` (the extension of eq 37), the PID its
integrator and derivative-filter states. The whole team, for every controller variant of
a scenario at once, is one ODE integrated with classical fixed-step RK4 (default 1 ms):
the references are smooth, the step is far below the fastest closed-loop time constant
(about 0.1 s for the gains used here, 10 ms for the PID derivative filter), and a fixed
step keeps runs bit-reproducible and directly comparable between controllers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flatsim import control, model
from flatsim.backend import NumpyBackend
from flatsim.metrics import team_metrics
from flatsim.planning import FlatTrajectory, thesis_plan
from flatsim.scenarios import Scenario
from flatsim.scenarios import load as load_scenario
from flatsim.team import KIND_FLATNESS, KIND_OPEN_LOOP, KIND_PID, Team, build_team

#: closed-loop state of each robot
#: (``v, omega`` are the robot's on the torque plant; on the kinematic plant the applied
#: speed is algebraic and ``v_c``, the flatness compensator of eq 37, is the speed)
STATE = ("x", "y", "theta", "v", "omega", "v_c", "int_x", "int_y", "filt_x", "filt_y")
#: speed below which a reference is treated as at rest
REST_SPEED = 1e-9


@dataclass
class Result:
    """A simulated scenario.

    ``time`` ``(n_steps,)``; ``states[controller][robot]`` ``(n_steps, 4)`` rows
    ``[x, y, theta, v]`` (``v`` the applied speed); for convenience ``states[robot]`` is the
    same for the primary controller (``flatness`` when simulated, else the last one).
    ``references[controller][robot]`` ``(n_steps, 2)`` the reference position each robot
    tracked; ``inputs`` the applied ``[v, omega]``; on the torque plant ``torques`` the
    commanded (saturated) wheel torques; ``metrics`` the JSON-ready metrics of
    :mod:`flatsim.metrics`.
    """

    scenario: Scenario
    time: np.ndarray
    states: dict
    references: dict
    inputs: dict
    plan: FlatTrajectory
    metrics: dict = field(default_factory=dict)
    torques: dict = field(default_factory=dict)

    @property
    def primary(self) -> str:
        c = self.scenario.controllers
        return "flatness" if "flatness" in c else c[-1]


def plan_for(scenario: Scenario) -> FlatTrajectory:
    """The leader's plan from the Table 4 start and goal: eqs 43-47 (``planner = "quintic"``)
    or the heading-aware rest-to-rest plan (``"rest_to_rest"``, see :mod:`flatsim.corrected`)."""
    if scenario.leader.planner != "quintic":
        from flatsim.corrected import plan_for as corrected_plan

        return corrected_plan(scenario.leader.planner, scenario.leader.start, scenario.leader.goal,
                              scenario.duration, scenario.leader.plan_start)
    start = scenario.leader.plan_start or scenario.leader.start[:2]
    return thesis_plan(start, scenario.leader.goal[:2], scenario.duration)


def heading_jet(state: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """``[theta, omega, omega_dot, 0]`` of a plan from its states and state rates.

    From ``FlatTrajectory.states`` (exact, rest limits included) and the model's rate at
    them; the third derivative is not needed by any reference row used here and is 0.
    """
    return np.column_stack([state[:, 2], state[:, 4], rate[:, 4], np.zeros(len(state))])


def _fill_rest(values: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """Continue ``values`` from the nearest moving instant where the reference rests."""
    if moving.all():
        return values
    if not moving.any():
        return np.zeros_like(values)
    idx = np.flatnonzero(moving)
    here = np.arange(len(values))
    pos = np.searchsorted(idx, here)
    after = idx[np.clip(pos, 0, len(idx) - 1)]
    before = idx[np.clip(pos - 1, 0, len(idx) - 1)]
    nearest = np.where(np.abs(before - here) < np.abs(after - here), before, after)
    return np.where(moving, values, values[nearest])


def nominal_inputs(rows: np.ndarray) -> np.ndarray:
    """``[v, omega, u_bar, omega_dot]`` along a reference jet ``(n_t, 4, 2)`` (eq 39).

    Forward branch ``v = |F'|``; at rest instants the heading rate is continued from the
    nearest moving instant and ``v = 0`` (the map of eq 39 is 0/0 there).
    """
    speed = np.linalg.norm(rows[:, 1], axis=-1)
    moving = speed > REST_SPEED * max(1.0, float(speed.max(initial=0.0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        u_bar, omega = model.kin_flat_to_state(rows[:, :3])[1].T
        cross_dot = rows[:, 1, 0] * rows[:, 3, 1] - rows[:, 1, 1] * rows[:, 3, 0]
        dot12 = np.sum(rows[:, 1] * rows[:, 2], axis=-1)
        omega_dot = cross_dot / speed**2 - 2 * omega * dot12 / speed**2
    return np.column_stack(
        [speed, _fill_rest(omega, moving), _fill_rest(u_bar, moving), _fill_rest(omega_dot, moving)]
    )


def open_loop_signals(team: Team, traj: FlatTrajectory, t: np.ndarray, params) -> np.ndarray:
    """Nominal signals ``(len(t), n_open_loop, 6)`` for the open-loop robots (``team.open_loop``):
    ``[v, omega, u_bar, omega_dot, x_ref, y_ref]``.

    Leaders: the plan's own inputs (rest limits exact). Followers: the inputs along their
    reference built by eqs 28-30 on the *planned* leader motion (no robot measures
    anything in open loop).
    """
    out = np.zeros((len(t), max(1, len(team.open_loop)), 6))
    state, torque = traj.states(t, params)
    rate = model.dynamics(state, torque, params)
    leader_nominal = np.column_stack([state[:, 3], state[:, 4], rate[:, 3], rate[:, 4]])
    rows = traj.eval(t, order=3)
    heading = heading_jet(state, rate)
    for j, i in enumerate(team.open_loop):
        if team.parent[i] < 0:
            out[:, j, :4] = leader_nominal
            out[:, j, 4:] = rows[:, 0]
        else:
            ref = model.formation_reference(rows, heading, team.l_phi[i])
            out[:, j, :4] = nominal_inputs(ref)
            out[:, j, 4:] = ref[:, 0]
    return out


#: per-robot parameter rows (see :meth:`Team.param_matrix`)
PARAMS = ("m_ol", "m_fl", "m_pid", "rho0_x", "rho1_x", "rho0_y", "rho1_y",
          "kp_x", "ki_x", "kd_x", "kp_y", "ki_y", "kd_y", "printed", "l", "phi")
#: what a robot broadcasts: flat rows F..F''' (8), heading jet (4), speed (1)
BROADCAST = 13


@dataclass(frozen=True)
class Plant:
    """What the robots are: the unicycle of eq 9 (``kinematic``) or the torque model of
    eqs 22-24 (``torque``), with its perturbations. Built by :func:`plant_for`."""

    kind: str
    nominal: tuple[float, ...]
    actual: tuple[float, ...]
    inner_gains: tuple[float, float]
    torque_limit: float | None
    wheel_speed_limit: float | None
    viscous: float
    coulomb: float
    noisy: bool = False


def plant_for(sc: Scenario) -> Plant:
    """The plant of a scenario: nominal parameters for the controllers, perturbed for the robot."""
    pert = sc.perturbations
    nominal = tuple(float(v) for v in sc.params.as_array())
    actual = tuple(v * f for v, f in zip(nominal, pert.mismatch, strict=True))
    noisy = any(pert.noise_pose) or pert.noise_speed > 0
    return Plant(sc.plant, nominal, actual, sc.inner_gains, pert.torque_limit, pert.wheel_speed_limit,
                 pert.viscous, pert.coulomb, noisy)


#: speed scale of the smooth sign in Coulomb friction, rad/s
COULOMB_SMOOTHING = 0.01


def wheel_torques(B, plant: Plant, state: list, command: list, exo: list) -> list:
    """Torques reaching the wheels: saturated, cut at the speed limit, disturbed, minus friction."""
    tau = list(command)
    if plant.torque_limit is not None:
        tau = [B.clip(t, -plant.torque_limit, plant.torque_limit) for t in tau]
    rates = None
    if plant.wheel_speed_limit is not None or plant.viscous or plant.coulomb:
        n = len(plant.actual)
        rates = B.call("wheel_speeds", state[3:5], [B.full_like(state[0], plant.actual[k]) for k in range(n)])
    if plant.wheel_speed_limit is not None:
        # a motor at its speed limit delivers no torque that would push it faster
        tau = [t * (1 - B.positive(abs(w) - plant.wheel_speed_limit) * B.positive(t * w))
               for t, w in zip(tau, rates, strict=True)]
    tau = [t + d for t, d in zip(tau, exo[:2], strict=True)]
    if plant.viscous or plant.coulomb:
        tau = [t - plant.viscous * w - plant.coulomb * B.tanh(w / COULOMB_SMOOTHING)
               for t, w in zip(tau, rates, strict=True)]
    return tau


def robot_rates(B, X: list, ref: list, lead_speed, lead_rate, nominal: list, exo: list, P: list, eps, n_filter,
                laws: frozenset, plant: Plant):
    """Closed-loop rates of a set of robots with known references (columns, any backend).

    ``X`` the state columns (:data:`STATE`), ``ref`` rows ``F_ref..F_ref'''``, ``nominal``
    the six open-loop signals, ``exo`` the six exogenous columns (wheel disturbance
    torques, then the noise on ``x, y, theta, v`` that the controller measures), ``P`` the
    columns of :data:`PARAMS`; the kind masks blend the laws in ``laws`` (only those are
    built). On the torque plant the laws' speed and yaw-rate commands go through an inner
    loop ``v_dot = u_bar + k_v (v_cmd - v)``, ``omega_dot = omega_dot_ff + k_omega
    (omega_cmd - omega)`` and the controller's nominal inverse dynamics (eq 19).
    Returns ``(rates, aux[6], broadcast[13])``.
    """
    m_ol, m_fl, m_pid = P[0], P[1], P[2]
    # what the controller measures (without noise, the very same expressions as the state,
    # so that CasADi shares sin/cos of the heading between the law and the plant)
    pose = [X[0] + exo[2], X[1] + exo[3], X[2] + exo[4]] if plant.noisy else X[:3]
    v_c = X[5]
    zero = B.zeros_like(X[0])
    v_cmd, omega, u_bar, u_bar_dot, omega_dot = zero, zero, zero, zero, zero
    d_int, d_filt = [zero, zero], [zero, zero]
    rx, ry = ref[0][0], ref[0][1]
    if "flatness" in laws:
        fo = control.flatness_law(B, pose, v_c, ref, P[3:7], eps)
        v_cmd, omega, u_bar = m_fl * v_c, m_fl * fo.omega, m_fl * fo.u_bar
        u_bar_dot, omega_dot = m_fl * fo.u_bar_dot, m_fl * fo.omega_dot
    if "pid" in laws:
        po = control.pid_law(B, pose, ref, lead_speed, lead_rate, X[6:8], X[8:10], P[7:13], n_filter, P[13])
        v_cmd, omega = v_cmd + m_pid * po.v, omega + m_pid * po.omega
        d_int = [m_pid * e for e in po.integral_dot]
        d_filt = [m_pid * e for e in po.filter_dot]
    if "open_loop" in laws:
        nv, nw, nu, nwd, nrx, nry = nominal
        v_cmd, omega, u_bar = v_cmd + m_ol * nv, omega + m_ol * nw, u_bar + m_ol * nu
        omega_dot = omega_dot + m_ol * nwd
        rx, ry = m_ol * nrx + (1 - m_ol) * rx, m_ol * nry + (1 - m_ol) * ry
    rows, head = control.broadcast(B, pose, v_cmd, u_bar, omega, u_bar_dot, omega_dot)
    controller_rates = [m_fl * u_bar, *d_int, *d_filt]
    if plant.kind == "kinematic":
        c, s = B.cos(X[2]), B.sin(X[2])
        rates = [v_cmd * c, v_cmd * s, omega, zero, zero, *controller_rates]
        aux = [v_cmd, omega, rx, ry, zero, zero]
    else:
        k_v, k_w = plant.inner_gains
        v_m, w_m = (X[3] + exo[5] if plant.noisy else X[3]), X[4]
        accel = [u_bar + k_v * (v_cmd - v_m), omega_dot + k_w * (omega - w_m)]
        params = [B.full_like(X[0], v) for v in plant.nominal]
        command = B.call("inverse_dynamics", [*pose, v_m, w_m], accel, params)
        tau = wheel_torques(B, plant, X[:5], command, exo)
        actual = [B.full_like(X[0], v) for v in plant.actual]
        rates = [*B.call("dynamics", X[:5], tau, actual), *controller_rates]
        applied = [B.clip(t, -plant.torque_limit, plant.torque_limit) for t in command] \
            if plant.torque_limit is not None else command
        aux = [X[3], X[4], rx, ry, *applied]
    return rates, aux, [*rows[0], *rows[1], *rows[2], *rows[3], *head, v_cmd]


def _laws(kinds) -> frozenset:
    names = {KIND_OPEN_LOOP: "open_loop", KIND_FLATNESS: "flatness", KIND_PID: "pid"}
    return frozenset(names[int(k)] for k in np.unique(kinds))


def follower_reference(B, parent_bc: list, l, phi):  # noqa: E741 (the dissertation's l)
    """Reference rows of followers from their parents' broadcasts (eqs 28-30)."""
    rows = [[parent_bc[2 * r], parent_bc[2 * r + 1]] for r in range(4)]
    return B.call("formation_reference", rows, parent_bc[8:12], [l, phi])


def closed_loop_rate(B, team: Team, X: list, plan_rows: list, nominal: list, exo: list, eps, n_filter,
                     plant: Plant, delayed: list | None = None):
    """Rates of the whole team, level by level (columns over robots; NumPy backend).

    Leaders track ``plan_rows`` (rows ``F_d..F_d'''``), followers the reference eqs 28-30
    build from their parent's broadcast. ``nominal`` holds the six signal columns of the
    open-loop robots only (order of ``team.open_loop``); ``exo`` the :data:`EXO` columns,
    one entry per robot or one shared by all; ``delayed``, if given, the leaders'
    broadcast columns that their followers receive instead of the live ones.
    Returns ``(rates, aux)`` (:data:`AUX`).
    """
    n = team.n
    nominal = [B.scatter(c, team.open_loop, n) for c in nominal]
    P = team.param_matrix()
    rates_parts, aux_parts, bc_parts = [], [], []
    for g in team.groups:
        s = g.robots
        n_s = s.stop - s.start
        Ps = [P[:, k][s] for k in range(len(PARAMS))]
        if g.level == 0:
            ref = [[B.full(n_s, plan_rows[r][0]), B.full(n_s, plan_rows[r][1])] for r in range(4)]
            lead_speed = lead_rate = B.full(n_s, 0.0)
        else:
            bc = [B.gather(B.concat([part[k] for part in bc_parts]), team.parent[s]) for k in range(BROADCAST)]
            ref = follower_reference(B, bc, Ps[14], Ps[15])
            lead_speed, lead_rate = bc[12], bc[9]
        exo_s = [c[s] if len(c) == n else B.full(n_s, c[0]) for c in exo]
        rates, aux, bc_s = robot_rates(
            B, [c[s] for c in X], ref, lead_speed, lead_rate, [c[s] for c in nominal], exo_s, Ps,
            B.full(n_s, eps), B.full(n_s, n_filter), _laws(team.kind[s]), plant,
        )
        rates_parts.append(rates)
        aux_parts.append(aux)
        bc_parts.append([c[s] for c in delayed] if delayed is not None and g.level == 0 else bc_s)
    rates = [B.concat([p[k] for p in rates_parts]) for k in range(len(STATE))]
    aux = {name: B.concat([p[k] for p in aux_parts]) for k, name in enumerate(AUX)}
    return rates, aux


def initial_state(team: Team) -> np.ndarray:
    """``(n, len(STATE))``: every robot at rest at its scenario pose, controller states zero."""
    X0 = np.zeros((team.n, len(STATE)))
    X0[:, :3] = team.start
    return X0


AUX = ("v", "omega", "rx", "ry", "tau_r", "tau_l")
#: exogenous columns per stage: wheel disturbance torques, measurement noise on x, y, theta, v
EXO = ("d_r", "d_l", "n_x", "n_y", "n_theta", "n_v")
#: random draws come in blocks of this many steps, seeded by (seed, block, robot): identical
#: for every backend, chunking and team size
NOISE_BLOCK = 500


class Exogenous:
    """Disturbance torques and measurement noise at the RK4 stages of any run of steps."""

    def __init__(self, sc: Scenario, n: int):
        self.p = sc.perturbations
        self.h = sc.duration / int(round(sc.duration / sc.dt))
        self.n = n if self.p.random else 1
        dist_sd = list(self.p.disturbance) if self.p.disturbance_kind == "random" else [0.0, 0.0]
        self.scale = np.array([*dist_sd, *self.p.noise_pose, self.p.noise_speed])
        self._blocks: dict[int, np.ndarray] = {}

    def _draws(self, k0: int, m: int) -> np.ndarray:
        """Per-step random columns ``(m, n, 6)`` for steps ``k0 .. k0 + m - 1``."""
        out = np.zeros((m, self.n, 6))
        if not self.p.random:
            return out
        for b in range(k0 // NOISE_BLOCK, (k0 + m - 1) // NOISE_BLOCK + 1):
            if b not in self._blocks:  # per robot, so a robot's draws do not depend on the team size
                draws = [np.random.default_rng([self.p.seed, b, j]).standard_normal((NOISE_BLOCK, 6))
                         for j in range(self.n)]
                self._blocks = {b: np.stack(draws, axis=1) * self.scale}
            lo, hi = max(k0, b * NOISE_BLOCK), min(k0 + m, (b + 1) * NOISE_BLOCK)
            out[lo - k0 : hi - k0] = self._blocks[b][lo - b * NOISE_BLOCK : hi - b * NOISE_BLOCK]
        return out

    def stages(self, k0: int, m: int) -> list[np.ndarray]:
        """Three ``(m, n, 6)`` arrays: the columns at ``t_k``, ``t_k + h/2``, ``t_k + h``."""
        draws = self._draws(k0, m)
        t = (k0 + np.arange(m)) * self.h
        out = []
        for offset in (0.0, 0.5, 1.0):
            e = draws.copy()
            if self.p.disturbance_kind == "constant":
                e[..., :2] += np.asarray(self.p.disturbance)
            elif self.p.disturbance_kind == "sinusoid":
                wave = np.sin(2 * np.pi * self.p.frequency * (t + offset * self.h))
                e[..., :2] += wave[:, None, None] * np.asarray(self.p.disturbance)
            out.append(e)
        return out


BACKENDS = ("casadi", "numpy")
#: steps per ``mapaccum`` call (building one grows faster than linearly with its length)
CHUNK = 500


def _numpy_rate(team: Team, sc: Scenario):
    B = NumpyBackend()
    plant = plant_for(sc)

    def rate(X: np.ndarray, plan_rows: np.ndarray, nominal: np.ndarray, exo: np.ndarray, delayed=None):
        rows = [[plan_rows[r, 0], plan_rows[r, 1]] for r in range(4)]
        rates, aux = closed_loop_rate(
            B, team, [X[:, i] for i in range(X.shape[1])], rows, [nominal[:, k] for k in range(nominal.shape[1])],
            [exo[:, k] for k in range(exo.shape[1])], sc.epsilon, sc.pid_filter, plant,
            None if delayed is None else [delayed[:, k] for k in range(BROADCAST)],
        )
        return np.stack(rates, axis=-1), np.stack([aux[k] for k in AUX], axis=-1)

    return rate


def casadi_rate(team: Team, sc: Scenario):
    """The closed-loop rate as a CasADi Function ``(X (n_state, n), plan (8, 1),
    nominal (6, n_ol), exo (6, n_exo)) -> (X', aux)``, robots as columns.

    One robot's laws are built once as an SX Function (a leader's and a follower's) and
    mapped over the robots of each group, so the graph and the generated C grow with the
    depth of the tree, not with the number of robots.
    """
    import casadi as ca

    from flatsim.backend import CasadiBackend

    B = CasadiBackend()
    plant = plant_for(sc)
    laws = _laws(team.kind)
    x = ca.SX.sym("x", len(STATE))
    nom = ca.SX.sym("nominal", 6)
    exo = ca.SX.sym("exo", len(EXO))
    p = ca.SX.sym("p", len(PARAMS))

    def robot_functions(name: str, source, ref, lead_speed, lead_rate):
        """``{has_children: Function}``: robots nobody follows need no broadcast, and CasADi
        drops what only the broadcast used (the input rates, the reference jerk)."""
        rates, aux, bc = robot_rates(B, [x[i] for i in range(len(STATE))], ref, lead_speed, lead_rate,
                                     [nom[i] for i in range(6)], [exo[i] for i in range(len(EXO))],
                                     [p[i] for i in range(len(PARAMS))], ca.SX(sc.epsilon), ca.SX(sc.pid_filter),
                                     laws, plant)
        # the inlined generated maps each build their own sin/cos of the same angles:
        # casadi.cse merges identical subexpressions (a follower's trig count halves)
        outs = ca.cse([ca.vertcat(*rates), ca.vertcat(*aux), ca.vertcat(*bc)])
        ins = [x, source, nom, exo, p]
        return {True: ca.Function(f"{name}_parent", ins, outs),
                False: ca.Function(f"{name}_leaf", ins, outs[:2])}

    plan = ca.SX.sym("plan", 8)
    leader = robot_functions("leader_rates", plan, [[plan[2 * r], plan[2 * r + 1]] for r in range(4)],
                             ca.SX(0), ca.SX(0))
    parent_bc = ca.SX.sym("parent", BROADCAST)
    pbc = [parent_bc[k] for k in range(BROADCAST)]
    follower = robot_functions("follower_rates", parent_bc, follower_reference(B, pbc, p[14], p[15]),
                               pbc[12], pbc[9])

    n, n_ol = team.n, max(1, len(team.open_loop))
    n_exo = team.n if sc.perturbations.random else 1
    X = ca.MX.sym("X", len(STATE), n)
    PLAN = ca.MX.sym("plan", 8, 1)
    NOM = ca.MX.sym("nominal", 6, n_ol)
    EX = ca.MX.sym("exo", len(EXO), n_exo)
    n_lead = sum(g.robots.stop - g.robots.start for g in team.groups if g.level == 0)
    DELAY = ca.MX.sym("delayed", BROADCAST, n_lead) if sc.perturbations.leader_delay > 0 else None
    nominal = ca.MX.zeros(6, n)
    if len(team.open_loop):
        nominal[:, [int(i) for i in team.open_loop]] = NOM
    PAR = ca.DM(team.param_matrix().T)
    rates, aux, bcs = [], [], []
    for g in team.groups:
        s = g.robots
        n_s = s.stop - s.start
        if g.level == 0:
            fn, source = leader[g.has_children], ca.repmat(PLAN, 1, n_s)
        else:
            fn, source = follower[g.has_children], ca.horzcat(*bcs)[:, [int(i) for i in team.parent[s]]]
        ex = EX[:, s] if n_exo == n else ca.repmat(EX, 1, n_s)
        out = fn.map(n_s)(X[:, s], source, nominal[:, s], ex, PAR[:, s])
        rates.append(out[0])
        aux.append(out[1])
        if g.has_children:
            bcs.append(DELAY[:, s] if DELAY is not None and g.level == 0 else out[2])
    ins = [X, PLAN, NOM, EX] + ([DELAY] if DELAY is not None else [])
    return ca.Function("closed_loop_rate", ins, [ca.horzcat(*rates), ca.horzcat(*aux)])


def rk4_step_function(f, h: float):
    """One RK4 step of the CasADi rate ``f`` as a Function of the state and the stage inputs
    (plan, nominal, exogenous and delayed columns at ``t``, ``t + h/2``, ``t + h``)."""
    import casadi as ca

    X = ca.MX.sym("X", *f.size_in(0))
    S = [[ca.MX.sym(f"in{j}_{i}", *f.size_in(j)) for i in range(3)] for j in range(1, f.n_in())]
    k1, aux = f(X, *[s[0] for s in S])
    k2, _ = f(X + h / 2 * k1, *[s[1] for s in S])
    k3, _ = f(X + h / 2 * k2, *[s[1] for s in S])
    k4, _ = f(X + h * k3, *[s[2] for s in S])
    return ca.Function("rk4_step", [X, *[v for s in S for v in s]], [X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), aux])


class _Recorder:
    """Keeps every ``every``-th step of the state and the applied inputs."""

    def __init__(self, n_steps: int, every: int, n: int):
        self.every = every
        self.steps = np.arange(0, n_steps + 1, every)
        if self.steps[-1] != n_steps:
            self.steps = np.append(self.steps, n_steps)
        self.X = np.empty((len(self.steps), n, len(STATE)))
        self.aux = np.empty((len(self.steps), n, len(AUX)))
        self.slot = {int(k): i for i, k in enumerate(self.steps)}


def _integrate_numpy(team, sc, X0, plan_jets, nominal, n_steps, h, delayed=None, every=None):
    rate = _numpy_rate(team, sc)
    exo = Exogenous(sc, team.n)
    rec = _Recorder(n_steps, every or sc.record_every, team.n)
    X = X0

    def at(j: int):
        return None if delayed is None else delayed[j]

    for k in range(n_steps + 1):
        e0, eh, e1 = (a[0] for a in exo.stages(k, 1))
        k1, aux = rate(X, plan_jets[2 * k], nominal[2 * k], e0, at(2 * k))
        if k in rec.slot:
            rec.X[rec.slot[k]], rec.aux[rec.slot[k]] = X, aux
        if k == n_steps:
            break
        k2, _ = rate(X + h / 2 * k1, plan_jets[2 * k + 1], nominal[2 * k + 1], eh, at(2 * k + 1))
        k3, _ = rate(X + h / 2 * k2, plan_jets[2 * k + 1], nominal[2 * k + 1], eh, at(2 * k + 1))
        k4, _ = rate(X + h * k3, plan_jets[2 * k + 2], nominal[2 * k + 2], e1, at(2 * k + 2))
        X = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return rec


def _record_block(step, m: int):
    """``m`` RK4 steps as one Function returning the final state and the first step's aux."""
    import casadi as ca

    if m == 1:
        return step
    acc = step.mapaccum(f"rk4_{m}_steps", m)
    args = [ca.MX.sym(f"a{i}", acc.size_in(i)) for i in range(acc.n_in())]
    Xs, auxs = acc(*args)
    n = step.size_in(0)[1]
    return ca.Function(f"rk4_block_{m}", args, [Xs[:, -n:], auxs[:, :n]])


def _integrate_casadi(team, sc, X0, plan_jets, nominal, n_steps, h, compiled: bool | None, delayed=None,
                      every=None):
    """Run the horizon in calls of about CHUNK steps, recording every ``record_every``-th.

    Inputs and outputs go through CasADi buffers: a NumPy ``(n, k)`` C-ordered array is
    CasADi's ``(k, n)`` column-major matrix, so nothing is converted element by element.
    """
    from flatsim import compiled as cc

    f = casadi_rate(team, sc)
    step = rk4_step_function(f, h)
    n = team.n
    every = every or sc.record_every
    n_blocks, tail = divmod(n_steps, every)
    per_call = max(1, CHUNK // every)
    block = _record_block(step, every)
    calls = [(b0, min(per_call, n_blocks - b0)) for b0 in range(0, n_blocks, per_call)]
    functions = {("blocks", b): block.mapaccum(f"blocks_{b}", b) for b in sorted({b for _, b in calls})}
    if tail:
        functions[("tail", tail)] = _record_block(step, tail)
    functions[("rate", 0)] = f
    runners = dict(zip(functions, cc.maybe_compile(list(functions.values()), compiled), strict=True))
    plan = np.ascontiguousarray(plan_jets.reshape(len(plan_jets), 8))  # rows F..F''' row-major
    exo = Exogenous(sc, n)

    rec = _Recorder(n_steps, every, n)
    X = np.ascontiguousarray(X0)
    rec.X[0] = X

    def evaluate(fn, k0: int, m: int, count: int):
        """``fn`` over ``m`` steps from step ``k0``; returns (X (count, n, k), aux (count, n, 6))."""
        lo, hi = 2 * k0, 2 * (k0 + m)
        ins = [X, plan[lo:hi:2], plan[lo + 1 : hi : 2], plan[lo + 2 : hi + 1 : 2],
               nominal[lo:hi:2], nominal[lo + 1 : hi : 2], nominal[lo + 2 : hi + 1 : 2], *exo.stages(k0, m)]
        if delayed is not None:
            ins += [delayed[lo:hi:2], delayed[lo + 1 : hi : 2], delayed[lo + 2 : hi + 1 : 2]]
        ins = [np.ascontiguousarray(a) for a in ins]
        outs = [np.empty((count, n, len(STATE))), np.empty((count, n, len(AUX)))]
        buf, trigger = fn.buffer()
        for i, a in enumerate(ins):
            buf.set_arg(i, memoryview(a))
        for i, a in enumerate(outs):
            buf.set_res(i, memoryview(a))
        trigger()
        return outs

    slot = 1
    for b0, b in calls:
        Xs, auxs = evaluate(runners[("blocks", b)], b0 * every, b * every, b)
        rec.X[slot : slot + b] = Xs
        rec.aux[slot - 1 : slot - 1 + b] = auxs
        slot += b
        X = np.ascontiguousarray(Xs[-1])
    if tail:
        Xs, auxs = evaluate(runners[("tail", tail)], n_blocks * every, tail, 1)
        rec.X[slot], rec.aux[slot - 1] = Xs[0], auxs[0]
        X = np.ascontiguousarray(Xs[0])
    e_end = exo.stages(n_steps, 1)[0][0]
    last = [X.T, plan[-1], nominal[-1].T, e_end.T] + ([delayed[-1].T] if delayed is not None else [])
    rec.aux[-1] = np.array(runners[("rate", 0)](*last)[1]).T
    return rec


def run(scenario: Scenario | str, backend: str = "casadi", compiled: bool | None = None) -> Result:
    """Simulate every controller of ``scenario`` and compute its metrics.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario, or a name/path for :func:`flatsim.scenarios.load`.
    backend : {"casadi", "numpy"}
        ``casadi`` builds the closed-loop RK4 step from the generated CasADi functions and
        runs the horizon in ``mapaccum`` chunks, compiled to C when a compiler is available;
        ``numpy`` steps the same laws over NumPy arrays in Python (slower; the reference).
    compiled : bool or None
        With ``casadi``: force (True) or forbid (False) C compilation; ``None`` compiles
        when a C compiler is found, else runs CasADi's virtual machine.
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if backend not in BACKENDS:
        raise ValueError(f"backend: unknown backend {backend!r} (expected one of {BACKENDS})")
    team = build_team(sc)
    plan = plan_for(sc)
    n_steps = int(round(sc.duration / sc.dt))
    h = sc.duration / n_steps
    half = np.linspace(0.0, sc.duration, 2 * n_steps + 1)
    plan_jets = plan.eval(half, order=3)
    nominal = open_loop_signals(team, plan, half, sc.params)
    X0 = initial_state(team)
    # bumpless PID start: derivative-filter states equal the initial body-frame errors
    e_start = Exogenous(sc, team.n).stages(0, 1)[0][0]
    aux0 = _numpy_rate(team, sc)(X0, plan_jets[0], nominal[0], e_start)[1]
    e0 = control.body_errors(NumpyBackend(), [X0[:, 0], X0[:, 1], X0[:, 2]], [aux0[:, 2], aux0[:, 3]])
    is_pid = team.kind == KIND_PID
    X0[is_pid, STATE.index("filt_x")], X0[is_pid, STATE.index("filt_y")] = e0[0][is_pid], e0[1][is_pid]
    delayed = None
    if sc.perturbations.leader_delay > 0 and sc.followers:
        delayed = _delayed_leader_broadcast(sc, team, X0, plan, plan_jets, n_steps, h, backend, compiled)
    if backend == "casadi":
        rec = _integrate_casadi(team, sc, X0, plan_jets, nominal, n_steps, h, compiled, delayed)
    else:
        rec = _integrate_numpy(team, sc, X0, plan_jets, nominal, n_steps, h, delayed)
    result = _collect(sc, team, plan, rec.steps * h, rec.X, rec.aux)
    from flatsim.corrected import extras

    # plan boundary facts (Table 4) and, with [torque_level], the leader on the torque plant
    result.metrics["corrected"] = extras(result, sc.torque_level)
    return result


def _delayed_leader_broadcast(sc, team, X0, plan, plan_jets, n_steps, h, backend, compiled) -> np.ndarray:
    """What followers receive under ``leader_delay``: ``(2 n_steps + 1, n_leaders, 13)``.

    Leaders do not depend on followers, so they are simulated first on their own (same
    inputs, same random draws); their broadcast is evaluated at every step and delayed by
    linear interpolation on the step grid, held at its initial value before ``t = delay``.
    """
    import dataclasses

    lead_sc = dataclasses.replace(sc, followers=(),
                                  perturbations=dataclasses.replace(sc.perturbations, leader_delay=0.0))
    lead = build_team(lead_sc)
    half = np.linspace(0.0, sc.duration, 2 * n_steps + 1)
    nominal = open_loop_signals(lead, plan, half, sc.params)
    X0_lead = np.ascontiguousarray(X0[: lead.n])
    integrate = _integrate_casadi if backend == "casadi" else _integrate_numpy
    args = (compiled,) if backend == "casadi" else ()
    rec = integrate(lead, lead_sc, X0_lead, plan_jets, nominal, n_steps, h, *args, every=1)
    n_t, n_l = n_steps + 1, lead.n
    B = NumpyBackend()
    P = np.tile(lead.param_matrix(), (n_t, 1))
    steps = plan_jets[::2]
    ref = [[np.repeat(steps[:, r, i], n_l) for i in range(2)] for r in range(4)]
    nom = np.zeros((n_t, n_l, 6))
    nom[:, lead.open_loop] = nominal[::2][:, : len(lead.open_loop)]
    exo = np.broadcast_to(Exogenous(lead_sc, n_l).stages(0, n_t)[0], (n_t, n_l, len(EXO)))
    flat = lambda a: [a[..., k].reshape(-1) for k in range(a.shape[-1])]  # noqa: E731
    zero = np.zeros(n_t * n_l)
    _, _, bc = robot_rates(B, flat(rec.X), ref, zero, zero, flat(nom), flat(exo), flat(P),
                           np.full(n_t * n_l, sc.epsilon), np.full(n_t * n_l, sc.pid_filter), _laws(lead.kind),
                           plant_for(sc))
    history = np.stack([np.broadcast_to(c, (n_t * n_l,)) for c in bc], axis=-1).reshape(n_t, n_l, BROADCAST)
    t_back = np.clip(half - sc.perturbations.leader_delay, 0.0, sc.duration)
    grid = np.arange(n_t) * h
    out = np.empty((len(half), n_l, BROADCAST))
    for i in range(n_l):
        for k in range(BROADCAST):
            out[:, i, k] = np.interp(t_back, grid, history[:, i, k])
    return np.ascontiguousarray(out)


def _collect(sc: Scenario, team: Team, plan: FlatTrajectory, time, hist, aux) -> Result:
    states: dict = {}
    refs: dict = {}
    inputs: dict = {}
    torques: dict = {}
    for i, (variant, robot) in enumerate(zip(team.variant, team.robot, strict=True)):
        states.setdefault(variant, {})[robot] = np.column_stack([hist[:, i, :3], aux[:, i, 0]])
        refs.setdefault(variant, {})[robot] = aux[:, i, 2:4]
        inputs.setdefault(variant, {})[robot] = aux[:, i, 0:2]
        if sc.plant == "torque":
            torques.setdefault(variant, {})[robot] = aux[:, i, 4:6]
    result = Result(sc, time, states, refs, inputs, plan, torques=torques)
    for robot, arr in states[result.primary].items():
        states.setdefault(robot, arr)
    result.metrics = team_metrics(result)
    return result
