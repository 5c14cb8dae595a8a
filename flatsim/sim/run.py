"""Simulating a scenario: lay out the team, plan, integrate, collect the result and its metrics."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from flatsim import control
from flatsim.backend import NumpyBackend
from flatsim.metrics import team_metrics
from flatsim.planning import FlatTrajectory
from flatsim.scenarios import Scenario
from flatsim.scenarios import load as load_scenario
from flatsim.sim.closed_loop import ClosedLoop, initial_state, laws_of, numpy_rate, robot_rates
from flatsim.sim.exogenous import Exogenous
from flatsim.sim.integrators import integrate_casadi, integrate_numpy
from flatsim.sim.layout import BC, EXO, KIND_PID, NOMINAL, A, N, S
from flatsim.sim.references import open_loop_signals, plan_for
from flatsim.sim.team import Team

if TYPE_CHECKING:
    from flatsim.model import FloatArray

#: per controller, per robot: an array over the recorded time
PerRobot = dict[str, dict[str, "FloatArray"]]

BACKENDS = ("casadi", "numpy")


@dataclass
class Result:
    """A simulated scenario.

    ``time`` ``(n_steps,)``; ``states[controller][robot]`` ``(n_steps, 4)`` rows
    ``[x, y, theta, v]`` (``v`` the applied speed); for convenience ``states[robot]`` is the
    same for the primary controller (``flatness`` when simulated, else the last one).
    ``references[controller][robot]`` ``(n_steps, 2)`` the reference position each robot
    tracked; ``inputs`` the applied ``[v, omega]``; on the torque plant ``torques`` the
    commanded (saturated) wheel torques; ``metrics`` the JSON-ready metrics of
    :mod:`flatsim.metrics`. ``states`` holds both layouts (a controller's dict of robots, and
    a robot's array), so its values are typed ``Any``.
    """

    scenario: Scenario
    time: FloatArray
    states: dict[str, Any]
    references: PerRobot
    inputs: PerRobot
    plan: FlatTrajectory
    metrics: dict[str, Any] = field(default_factory=dict)
    torques: PerRobot = field(default_factory=dict)

    @property
    def primary(self) -> str:
        c = self.scenario.controllers
        return "flatness" if "flatness" in c else c[-1]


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
    loop = ClosedLoop.of(sc)
    team = loop.team
    plan = plan_for(sc)
    half = np.linspace(0.0, sc.duration, 2 * loop.n_steps + 1)
    plan_jets = plan.eval(half, order=3)
    nominal = open_loop_signals(team, plan, half, sc.params)
    X0 = initial_state(team)
    # bumpless PID start: derivative-filter states equal the initial body-frame errors
    e_start = Exogenous(loop.perturbations, loop.h, team.n).stages(0, 1)[0][0]
    aux0 = numpy_rate(loop)(X0, plan_jets[0], nominal[0], e_start)[1]
    e0 = control.body_errors(NumpyBackend(), [X0[:, 0], X0[:, 1], X0[:, 2]],
                             [aux0[:, A.reference][:, 0], aux0[:, A.reference][:, 1]])
    is_pid = team.kind == KIND_PID
    filt = np.column_stack(e0)
    X0[is_pid, S.filt] = filt[is_pid]
    delayed = None
    if loop.delayed and sc.followers:
        delayed = delayed_leader_broadcast(sc, loop, X0, plan, plan_jets, backend, compiled)
    if backend == "casadi":
        rec = integrate_casadi(loop, X0, plan_jets, nominal, compiled, delayed)
    else:
        rec = integrate_numpy(loop, X0, plan_jets, nominal, delayed)
    return collect(sc, team, plan, rec.steps * loop.h, rec.X, rec.aux)


def delayed_leader_broadcast(sc: Scenario, loop: ClosedLoop, X0: FloatArray, plan: FlatTrajectory,
                             plan_jets: FloatArray, backend: str, compiled: bool | None) -> FloatArray:
    """What followers receive under ``leader_delay``: ``(2 n_steps + 1, n_leaders, BC.size)``.

    Leaders do not depend on followers, so they are simulated first on their own (same
    inputs, same random draws); their broadcast is evaluated at every step and delayed by
    linear interpolation on the step grid, held at its initial value before ``t = delay``.
    """
    lead_sc = dataclasses.replace(sc, followers=(),
                                  perturbations=dataclasses.replace(sc.perturbations, leader_delay=0.0))
    lead_loop = ClosedLoop.of(lead_sc)
    lead = lead_loop.team
    n_steps, h = loop.n_steps, loop.h
    half = np.linspace(0.0, sc.duration, 2 * n_steps + 1)
    nominal = open_loop_signals(lead, plan, half, sc.params)
    X0_lead = np.ascontiguousarray(X0[: lead.n])
    if backend == "casadi":
        rec = integrate_casadi(lead_loop, X0_lead, plan_jets, nominal, compiled, every=1)
    else:
        rec = integrate_numpy(lead_loop, X0_lead, plan_jets, nominal, every=1)
    n_t, n_l = n_steps + 1, lead.n
    B = NumpyBackend()
    Pm = np.tile(lead.param_matrix(), (n_t, 1))
    steps = plan_jets[::2]
    ref = [[np.repeat(steps[:, r, i], n_l) for i in range(2)] for r in range(4)]
    ref.append([np.repeat(nominal[::2, 0, N.plan_snap.start + i], n_l) for i in range(2)])
    nom = np.zeros((n_t, n_l, len(NOMINAL)))
    nom[:, lead.open_loop] = nominal[::2][:, : len(lead.open_loop)]
    exo = np.broadcast_to(Exogenous(lead_loop.perturbations, h, n_l).stages(0, n_t)[0], (n_t, n_l, len(EXO)))

    def columns(a: FloatArray) -> list[FloatArray]:
        return [a[..., k].reshape(-1) for k in range(a.shape[-1])]

    zero = np.zeros(n_t * n_l)
    _, _, bc = robot_rates(B, columns(rec.X), ref, None, zero, columns(nom), columns(exo), columns(Pm),
                           np.full(n_t * n_l, sc.epsilon), np.full(n_t * n_l, sc.pid_filter), laws_of(lead.kind),
                           lead_loop.plant)
    history = np.stack([np.broadcast_to(c, (n_t * n_l,)) for c in bc], axis=-1).reshape(n_t, n_l, BC.size)
    t_back = np.clip(half - sc.perturbations.leader_delay, 0.0, sc.duration)
    grid = np.arange(n_t) * h
    out = np.empty((len(half), n_l, BC.size))
    for i in range(n_l):
        for k in range(BC.size):
            out[:, i, k] = np.interp(t_back, grid, history[:, i, k])
    return np.ascontiguousarray(out)


def collect(sc: Scenario, team: Team, plan: FlatTrajectory, time: npt.NDArray[np.floating[Any]], hist: FloatArray,
            aux: FloatArray) -> Result:
    """The :class:`Result` of a recording: per controller and robot, then its metrics."""
    # the step times are float64 already (asarray returns them as they are); NumPy's stubs
    # type an int array times a float as floating[Any]
    t: FloatArray = np.asarray(time, dtype=np.float64)
    states: dict[str, Any] = {}
    refs: PerRobot = {}
    inputs: PerRobot = {}
    torques: PerRobot = {}
    for i, (variant, robot) in enumerate(zip(team.variant, team.robot, strict=True)):
        states.setdefault(variant, {})[robot] = np.column_stack([hist[:, i, S.pose], aux[:, i, A.v]])
        refs.setdefault(variant, {})[robot] = aux[:, i, A.reference]
        inputs.setdefault(variant, {})[robot] = aux[:, i, A.inputs]
        if sc.plant == "torque":
            torques.setdefault(variant, {})[robot] = aux[:, i, A.torques]
    result = Result(sc, t, states, refs, inputs, plan, torques=torques)
    for robot, arr in states[result.primary].items():
        states.setdefault(robot, arr)
    result.metrics = team_metrics(result)
    return result
