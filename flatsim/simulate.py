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
STATE = ("x", "y", "theta", "v", "int_x", "int_y", "filt_x", "filt_y")
#: speed below which a reference is treated as at rest
REST_SPEED = 1e-9


@dataclass
class Result:
    """A simulated scenario.

    ``time`` ``(n_steps,)``; ``states[controller][robot]`` ``(n_steps, 4)`` rows
    ``[x, y, theta, v]`` (``v`` the applied speed); for convenience ``states[robot]`` is the
    same for the primary controller (``flatness`` when simulated, else the last one).
    ``references[controller][robot]`` ``(n_steps, 2)`` the reference position each robot
    tracked; ``metrics`` the JSON-ready metrics of :mod:`flatsim.metrics`.
    """

    scenario: Scenario
    time: np.ndarray
    states: dict
    references: dict
    inputs: dict
    plan: FlatTrajectory
    metrics: dict = field(default_factory=dict)

    @property
    def primary(self) -> str:
        c = self.scenario.controllers
        return "flatness" if "flatness" in c else c[-1]


def plan_for(scenario: Scenario) -> FlatTrajectory:
    """The leader's plan: eqs 43-47 from the Table 4 start and goal positions."""
    start = scenario.leader.plan_start or scenario.leader.start[:2]
    return thesis_plan(start, scenario.leader.goal[:2], scenario.duration)


def heading_jet(traj: FlatTrajectory, t: np.ndarray, params) -> np.ndarray:
    """``[theta, omega, omega_dot, 0]`` of a plan at ``t``: exact, rest limits included.

    ``omega_dot`` from the plan's torques through the model; the third derivative is not
    needed by any reference row used here and is set to 0.
    """
    state, torque = traj.states(t, params)
    rate = model.dynamics(state, torque, params)
    return np.column_stack([state[:, 2], state[:, 4], rate[:, 4], np.zeros(len(t))])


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
    """Nominal signals ``(len(t), n, 6)`` for the open-loop robots (zeros for the others):
    ``[v, omega, u_bar, omega_dot, x_ref, y_ref]``.

    Leaders: the plan's own inputs (rest limits exact). Followers: the inputs along their
    reference built by eqs 28-30 on the *planned* leader motion (no robot measures
    anything in open loop).
    """
    out = np.zeros((len(t), team.n, 6))
    state, torque = traj.states(t, params)
    rate = model.dynamics(state, torque, params)
    leader_nominal = np.column_stack([state[:, 3], state[:, 4], rate[:, 3], rate[:, 4]])
    rows = traj.eval(t, order=3)
    heading = heading_jet(traj, t, params)
    for i in np.flatnonzero(team.kind == KIND_OPEN_LOOP):
        if team.parent[i] < 0:
            out[:, i, :4] = leader_nominal
            out[:, i, 4:] = rows[:, 0]
        else:
            ref = model.formation_reference(rows, heading, team.l_phi[i])
            out[:, i, :4] = nominal_inputs(ref)
            out[:, i, 4:] = ref[:, 0]
    return out


def closed_loop_rate(B, team: Team, X: list, plan_rows: list, nominal: list, eps, n_filter):
    """Rates of the closed-loop team state and what was applied (columns, any backend).

    Level by level: leaders track ``plan_rows`` (rows ``F_d..F_d'''``), followers the
    reference eqs 28-30 build from their parent's broadcast flat and heading jets.
    """
    cols = {name: [] for name in ("dx", "dy", "dth", "dv", "dix", "diy", "dzx", "dzy", "v", "omega", "rx", "ry")}
    bc_rows: list = [[[], []] for _ in range(4)]
    bc_head: list = [[] for _ in range(4)]
    for s in team.level_slices:
        n_s = s.stop - s.start
        pose = [X[0][s], X[1][s], X[2][s]]
        v_state = X[3][s]
        kind = team.kind[s]
        m_ol, m_fl, m_pid = ((kind == k).astype(float) for k in (KIND_OPEN_LOOP, KIND_FLATNESS, KIND_PID))
        if s.start == 0:
            ref = [[B.full(n_s, plan_rows[r][0]), B.full(n_s, plan_rows[r][1])] for r in range(4)]
            lead_speed = B.full(n_s, 0.0)
            lead_rate = B.full(n_s, 0.0)
        else:
            par = team.parent[s]
            prow = [[B.gather(B.concat(bc_rows[r][i]), par) for i in range(2)] for r in range(4)]
            phead = [B.gather(B.concat(bc_head[k]), par) for k in range(4)]
            ref = B.call("formation_reference", prow, phead, [team.l_phi[s, 0], team.l_phi[s, 1]])
            lead_speed = B.gather(B.concat(cols["v"]), par)
            lead_rate = phead[1]
        g = team.flat_gains[s]
        fo = control.flatness_law(B, pose, v_state, ref, [g[:, 0], g[:, 1], g[:, 2], g[:, 3]], B.full(n_s, eps))
        pg = team.pid_gains[s]
        po = control.pid_law(
            B, pose, ref, lead_speed, lead_rate, [X[4][s], X[5][s]], [X[6][s], X[7][s]],
            [pg[:, i] for i in range(6)], B.full(n_s, n_filter), team.printed[s],
        )
        nv, nw, nu, nwd, nrx, nry = (nominal[k][s] for k in range(6))
        v_app = m_fl * v_state + m_pid * po.v + m_ol * nv
        omega = m_fl * fo.omega + m_pid * po.omega + m_ol * nw
        u_bar = m_fl * fo.u_bar + m_ol * nu
        rows, head = control.broadcast(
            B, pose, v_app, u_bar, omega, m_fl * fo.u_bar_dot, m_fl * fo.omega_dot + m_ol * nwd
        )
        for r in range(4):
            for i in range(2):
                bc_rows[r][i].append(rows[r][i])
            bc_head[r].append(head[r])
        c, sn = B.cos(pose[2]), B.sin(pose[2])
        for name, value in (
            ("dx", v_app * c), ("dy", v_app * sn), ("dth", omega), ("dv", m_fl * fo.u_bar),
            ("dix", m_pid * po.integral_dot[0]), ("diy", m_pid * po.integral_dot[1]),
            ("dzx", m_pid * po.filter_dot[0]), ("dzy", m_pid * po.filter_dot[1]),
            ("v", v_app), ("omega", omega),
            ("rx", m_ol * nrx + (1 - m_ol) * ref[0][0]), ("ry", m_ol * nry + (1 - m_ol) * ref[0][1]),
        ):
            cols[name].append(value)
    full = {k: B.concat(v) for k, v in cols.items()}
    rates = [full[k] for k in ("dx", "dy", "dth", "dv", "dix", "diy", "dzx", "dzy")]
    return rates, full


def initial_state(team: Team) -> np.ndarray:
    """``(n, 8)``: every robot at rest at its scenario pose, controller states zero."""
    X0 = np.zeros((team.n, len(STATE)))
    X0[:, :3] = team.start
    return X0


AUX = ("v", "omega", "rx", "ry")
BACKENDS = ("casadi", "numpy")


def _numpy_rate(team: Team, sc: Scenario):
    B = NumpyBackend()

    def rate(X: np.ndarray, plan_rows: np.ndarray, nominal: np.ndarray):
        rows = [[plan_rows[r, 0], plan_rows[r, 1]] for r in range(4)]
        rates, aux = closed_loop_rate(
            B, team, [X[:, i] for i in range(X.shape[1])], rows, [nominal[:, k] for k in range(nominal.shape[1])],
            sc.epsilon, sc.pid_filter,
        )
        return np.stack(rates, axis=-1), np.stack([aux[k] for k in AUX], axis=-1)

    return rate


def casadi_rate(team: Team, sc: Scenario):
    """The closed-loop rate as one CasADi Function ``(X, plan_rows, nominal) -> (X', aux)``."""
    import casadi as ca

    from flatsim.backend import CasadiBackend

    B = CasadiBackend()
    n = team.n
    X = ca.SX.sym("X", n, len(STATE))
    P = ca.SX.sym("plan", 4, 2)
    N = ca.SX.sym("nominal", n, 6)
    rates, aux = closed_loop_rate(
        B, team, [X[:, i] for i in range(len(STATE))], [[P[r, 0], P[r, 1]] for r in range(4)],
        [N[:, k] for k in range(6)], sc.epsilon, sc.pid_filter,
    )
    return ca.Function("closed_loop_rate", [X, P, N], [ca.horzcat(*rates), ca.horzcat(*[aux[k] for k in AUX])])


def _integrate_numpy(team, sc, X0, plan_jets, nominal, n_steps, h):
    rate = _numpy_rate(team, sc)
    hist = np.empty((n_steps + 1, team.n, len(STATE)))
    aux_hist = np.empty((n_steps + 1, team.n, len(AUX)))
    X = X0
    for k in range(n_steps + 1):
        k1, aux = rate(X, plan_jets[2 * k], nominal[2 * k])
        hist[k], aux_hist[k] = X, aux
        if k == n_steps:
            break
        k2, _ = rate(X + h / 2 * k1, plan_jets[2 * k + 1], nominal[2 * k + 1])
        k3, _ = rate(X + h / 2 * k2, plan_jets[2 * k + 1], nominal[2 * k + 1])
        k4, _ = rate(X + h * k3, plan_jets[2 * k + 2], nominal[2 * k + 2])
        X = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return hist, aux_hist


def rk4_step_function(f, h: float):
    """One RK4 step of the CasADi rate ``f`` as a Function of the state and stage inputs."""
    import casadi as ca

    X = ca.SX.sym("X", *f.size_in(0))
    P = [ca.SX.sym(f"plan{i}", *f.size_in(1)) for i in range(3)]
    N = [ca.SX.sym(f"nominal{i}", *f.size_in(2)) for i in range(3)]
    k1, aux = f(X, P[0], N[0])
    k2, _ = f(X + h / 2 * k1, P[1], N[1])
    k3, _ = f(X + h / 2 * k2, P[1], N[1])
    k4, _ = f(X + h * k3, P[2], N[2])
    return ca.Function("rk4_step", [X, *P, *N], [X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), aux])


#: steps per ``mapaccum`` call (building one grows faster than linearly with its length)
CHUNK = 500


def _integrate_casadi(team, sc, X0, plan_jets, nominal, n_steps, h):
    f = casadi_rate(team, sc)
    step = rk4_step_function(f, h)
    n = team.n
    accumulators: dict = {}

    def stack(a: np.ndarray) -> np.ndarray:  # (M, r, c) -> (r, c * M), blocks side by side
        return a.transpose(1, 0, 2).reshape(a.shape[1], -1)

    hist = np.empty((n_steps + 1, n, len(STATE)))
    aux_hist = np.empty((n_steps + 1, n, len(AUX)))
    hist[0] = X0
    for k0 in range(0, n_steps, CHUNK):
        m = min(CHUNK, n_steps - k0)
        if m not in accumulators:
            accumulators[m] = step.mapaccum("rk4_steps", m)
        j = slice(2 * k0, 2 * (k0 + m) + 1)
        P, N = plan_jets[j], nominal[j]
        Xs, auxs = accumulators[m](
            hist[k0], stack(P[0:-1:2]), stack(P[1::2]), stack(P[2::2]),
            stack(N[0:-1:2]), stack(N[1::2]), stack(N[2::2]),
        )
        hist[k0 + 1 : k0 + m + 1] = np.array(Xs).reshape(n, m, len(STATE)).transpose(1, 0, 2)
        aux_hist[k0 : k0 + m] = np.array(auxs).reshape(n, m, len(AUX)).transpose(1, 0, 2)
    aux_hist[-1] = np.array(f(hist[-1], plan_jets[-1], nominal[-1])[1])
    return hist, aux_hist


def run(scenario: Scenario | str, backend: str = "casadi") -> Result:
    """Simulate every controller of ``scenario`` and compute its metrics.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario, or a name/path for :func:`flatsim.scenarios.load`.
    backend : {"casadi", "numpy"}
        ``casadi`` builds the closed-loop RK4 step from the generated CasADi functions and
        runs the whole horizon in one ``mapaccum`` call; ``numpy`` steps the same laws over
        NumPy arrays in Python (slower; the reference implementation).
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
    rate0 = _numpy_rate(team, sc)
    aux0 = rate0(X0, plan_jets[0], nominal[0])[1]
    e0 = control.body_errors(NumpyBackend(), [X0[:, 0], X0[:, 1], X0[:, 2]], [aux0[:, 2], aux0[:, 3]])
    is_pid = team.kind == KIND_PID
    X0[is_pid, 6], X0[is_pid, 7] = e0[0][is_pid], e0[1][is_pid]
    integrate = _integrate_casadi if backend == "casadi" else _integrate_numpy
    hist, aux_hist = integrate(team, sc, X0, plan_jets, nominal, n_steps, h)
    time = np.linspace(0.0, sc.duration, n_steps + 1)
    return _collect(sc, team, plan, time, hist, aux_hist)


def _collect(sc: Scenario, team: Team, plan: FlatTrajectory, time, hist, aux) -> Result:
    states: dict = {}
    refs: dict = {}
    inputs: dict = {}
    for i, (variant, robot) in enumerate(zip(team.variant, team.robot, strict=True)):
        states.setdefault(variant, {})[robot] = np.column_stack([hist[:, i, :3], aux[:, i, 0]])
        refs.setdefault(variant, {})[robot] = aux[:, i, 2:4]
        inputs.setdefault(variant, {})[robot] = aux[:, i, 0:2]
    result = Result(sc, time, states, refs, inputs, plan)
    for robot, arr in states[result.primary].items():
        states.setdefault(robot, arr)
    result.metrics = team_metrics(result)
    return result
