"""Simulating a scenario: lay out the team, plan, integrate, collect the result and its metrics."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from flatsim import control
from flatsim.backend import NumpyBackend
from flatsim.metrics import team_metrics
from flatsim.planning import FlatTrajectory
from flatsim.scenarios import Scenario
from flatsim.scenarios import load as load_scenario
from flatsim.sim.closed_loop import (
    ClosedLoop,
    DivergenceError,
    check_divergence,
    initial_state,
    laws_of,
    numpy_rate,
    robot_rates,
)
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

__all__ = ["BACKENDS", "DivergenceError", "Result", "chain_warnings", "mixed_chain_warnings", "run", "step_warnings"]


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

    def save(self, directory: str | Path) -> None:
        """Write this result into ``directory`` (:func:`flatsim.results.save`)."""
        from flatsim import results

        results.save(self, directory)


def run(scenario: Scenario | str, backend: str = "casadi", compiled: bool | None = None,
        check_step: bool = True, check_diverged: bool = True) -> Result:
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
    check_step : bool
        Re-run a subsample at twice the step (:func:`step_warnings`) to warn when the
        reported errors are not converged in the step.
    check_diverged : bool
        Raise :class:`DivergenceError` for a diverging run (default); ``False`` returns the
        result as it is (non-finite states included), for callers that record divergence
        per controller themselves (sweeps).

    ``result.metrics["warnings"]`` lists one-line warnings (:func:`chain_warnings`,
    :func:`step_warnings`), for mixed teams (:func:`flatsim.sim.mixed.run_scenario`) too, with
    :func:`mixed_chain_warnings` instead of :func:`chain_warnings`.
    Raises :class:`DivergenceError` (a ``RuntimeError``) when a state
    becomes non-finite or runs away (:func:`flatsim.sim.closed_loop.check_divergence`).
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if backend not in BACKENDS:
        raise ValueError(f"backend: unknown backend {backend!r} (expected one of {BACKENDS})")
    if any(f.model != "diffdrive" for f in sc.followers):  # issue 16: a mixed team (flatsim/sim/mixed.py)
        from flatsim.sim.mixed import run_scenario
        result = run_scenario(sc, check_diverged)  # raises DivergenceError itself, at the first bad step
        mixed_warnings = mixed_chain_warnings(result)
        if check_step:
            mixed_warnings += step_warnings(result, backend, compiled)
        result.metrics["warnings"] = mixed_warnings
        return result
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
    times: FloatArray = np.asarray(rec.steps * loop.h, dtype=np.float64)
    if check_diverged:
        check_divergence(loop, rec.X, times)
    result = collect(sc, team, plan, times, rec.X, rec.aux)
    warnings = chain_warnings(result)
    if check_step:
        warnings += step_warnings(result, backend, compiled)
    result.metrics["warnings"] = warnings
    return result


#: a chain link's max position error above this many times its parent's is reported
CHAIN_GROWTH = 100.0
#: m, errors below this are not reported as chain growth (rounding and truncation level)
CHAIN_FLOOR = 1e-6
#: m (or rad), the largest step-size error of a reported error a run may have unwarned
STEP_TOLERANCE = 1e-4
#: followers kept in the step-convergence re-run (a prefix: parents precede children)
STEP_CHECK_ROBOTS = 10


def chain_warnings(result: Result) -> list[str]:
    """One line per (controller, follower) whose max position error is more than
    :data:`CHAIN_GROWTH` times its parent follower's (and above :data:`CHAIN_FLOOR`):
    predecessor-following amplifies errors down the chain (string instability)."""
    sc = result.scenario
    parents = {f.name: f.parent for f in sc.followers}
    lines = []
    for variant, robots in result.metrics["controllers"].items():
        for robot, parent in parents.items():
            if parent == "leader":
                continue
            child, mother = robots[robot]["position_error"]["max"], robots[parent]["position_error"]["max"]
            if child > CHAIN_FLOOR and child > CHAIN_GROWTH * mother:
                lines.append(f"warning: {sc.name} {variant}: {robot}'s max formation error {child:.3g} m is "
                             f"{child / max(mother, 1e-300):.3g}x its parent {parent}'s ({mother:.3g} m): the chain "
                             f"amplifies errors (string instability); consider follow = \"reference\"")
    return lines


#: in a mixed team, a follower of a follower whose max position error is more than this many times
#: its parent's (and above :data:`MIXED_CHAIN_FLOOR`) is reported
MIXED_CHAIN_GROWTH = 10.0
#: m, the smallest max position error :func:`mixed_chain_warnings` reports
MIXED_CHAIN_FLOOR = 0.01


def mixed_chain_warnings(result: Result) -> list[str]:
    """One line per follower of a follower in a mixed team whose max position error is more than
    :data:`MIXED_CHAIN_GROWTH` times its parent's (and above :data:`MIXED_CHAIN_FLOOR`), with the
    parent's speed at that instant. Eqs 28-30 turn the child's reference with its parent's
    heading; the heading of a car or a trailer near rest follows its smallest motions, so a chain
    started at rest can swing (docs/SCENARIOS.md, "Mixed teams"), which :func:`chain_warnings`'
    100x threshold for string instability does not catch."""
    sc = result.scenario
    robots = result.metrics["controllers"]["flatness"]
    lines = []
    for f in sc.followers:
        if f.parent == "leader":
            continue
        child, mother = robots[f.name]["position_error"]["max"], robots[f.parent]["position_error"]["max"]
        if not (child > MIXED_CHAIN_FLOOR and child > MIXED_CHAIN_GROWTH * mother):
            continue
        err = np.linalg.norm(result.references["flatness"][f.name] - result.states["flatness"][f.name][:, :2], axis=1)
        k = int(np.argmax(err))
        speed = abs(float(result.states["flatness"][f.parent][k, 3]))
        lines.append(f"warning: {sc.name} flatness: {f.name}'s max formation error {child:.3g} m (t = "
                     f"{result.time[k]:.3g} s) is {child / max(mother, 1e-300):.3g}x its parent {f.parent}'s "
                     f"({mother:.3g} m), {f.parent} moving at {speed:.3g} m/s: eqs 28-30 turn {f.name}'s reference "
                     f"with {f.parent}'s heading, which near rest follows its smallest motions; start the chain "
                     f"moving, or let {f.name} follow the leader")
    return lines


def _reported_errors(metrics: dict[str, Any], variant: str, robots: list[str]) -> dict[tuple[str, str], float]:
    """The extreme values of the errors the metrics report, by (robot, field)."""
    out = {}
    for robot in robots:
        m = metrics["controllers"][variant][robot]
        out[(robot, "position max")] = m["position_error"]["max"]
        for key in ("distance_error", "bearing_error"):
            if key in m:
                out[(robot, f"{key} min")] = m[key]["min"]
                out[(robot, f"{key} max")] = m[key]["max"]
    return out


def step_warnings(result: Result, backend: str, compiled: bool | None) -> list[str]:
    """A line if the run is not converged in its step.

    Re-runs the primary controller, with the leader and the first :data:`STEP_CHECK_ROBOTS`
    followers only (a prefix keeps every parent), at twice the step, and compares the
    reported errors (max position error; min and max distance and bearing errors). RK4's
    error scales as ``dt^4``, so the error of the run at ``dt`` is about ``|e(2 dt) - e(dt)|
    / 15``; a line is returned when that exceeds :data:`STEP_TOLERANCE` (m or rad).
    """
    sc = result.scenario
    primary = result.primary
    keep = sc.followers[:STEP_CHECK_ROBOTS]
    coarse_sc = dataclasses.replace(sc, dt=2 * sc.dt, controllers=(primary,), followers=keep,
                                    record_dt=sc.record_dt if sc.record_dt is not None else 2 * sc.dt)
    try:
        coarse = run(coarse_sc, backend, compiled, check_step=False)
    except DivergenceError:
        return [f"warning: {sc.name} {primary}: not step-converged: the same run at dt = {2 * sc.dt:g} s diverges"]
    robots = ["leader", *[f.name for f in keep]]
    fine_e = _reported_errors(result.metrics, primary, robots)
    coarse_e = _reported_errors(coarse.metrics, primary, robots)
    worst = max(fine_e, key=lambda k: abs(coarse_e[k] - fine_e[k]))
    estimate = abs(coarse_e[worst] - fine_e[worst]) / 15
    if not estimate > STEP_TOLERANCE:
        return []
    robot, field_name = worst
    return [f"warning: {sc.name} {primary}: not step-converged at dt = {sc.dt:g} s: {robot}'s {field_name} error "
            f"is {fine_e[worst]:.4g} at dt and {coarse_e[worst]:.4g} at 2 dt (step error about {estimate:.2g} "
            f"> {STEP_TOLERANCE:g}); lower dt"]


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
    # every robot's [x, y, theta, v] in one robot-major array (one vectorised copy, not one per
    # robot); each robot's entry is a contiguous view of it
    pose_v = np.empty((team.n, len(t), 4), dtype=hist.dtype)
    pose_v[..., :3] = hist[:, :, S.pose].transpose(1, 0, 2)
    pose_v[..., 3] = aux[:, :, A.v].T
    for i, (variant, robot) in enumerate(zip(team.variant, team.robot, strict=True)):
        states.setdefault(variant, {})[robot] = pose_v[i]
        refs.setdefault(variant, {})[robot] = aux[:, i, A.reference]
        inputs.setdefault(variant, {})[robot] = aux[:, i, A.inputs]
        if sc.plant == "torque":
            torques.setdefault(variant, {})[robot] = aux[:, i, A.torques]
    result = Result(sc, t, states, refs, inputs, plan, torques=torques)
    for robot, arr in states[result.primary].items():
        states.setdefault(robot, arr)
    result.metrics = team_metrics(result)
    return result
