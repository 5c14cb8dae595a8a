"""Post-steps of a simulated scenario, run by the CLI and the reports, not by every ``run()``.

A simulation (:func:`flatsim.simulate.run`) returns the team's trajectories and metrics.
Two further facts are asked of a scenario's *report*, not of each run (a sweep runs
thousands and needs neither):

- the leader's plan at both ends against the requested rest poses of Table 4
  (:func:`boundary_facts`): at rest the heading of a flat plan is that of its first
  non-vanishing derivative, so the dissertation's quintic (eq 47) starts and ends on the
  heading of the straight start-goal line, ``atan2(0.5, 1.5)`` = 0.3218 rad, not the printed 0;
- with a scenario's ``[torque_level]`` table, the leader driven on the torque plant
  (:func:`torque_plant_runs`): the torque-level flatness law against the dissertation's
  kinematic design through an inner loop (:mod:`flatsim.torque_control`), free and saturated.

:func:`attach` stores both, JSON-ready, as ``result.metrics["corrected"]`` (the key the
reports and ``results/*/metrics.json`` have always used).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import numpy as np

from flatsim import model, torque_control
from flatsim.angles import wrap_angle
from flatsim.params import RobotParams
from flatsim.planning import FlatTrajectory

if TYPE_CHECKING:
    from flatsim.scenarios import TorqueLevel
    from flatsim.simulate import Result

#: the key of ``metrics`` that holds the post-step's facts
KEY = "corrected"

#: every this many integration steps a sample of the torque-plant series is kept for the figure
SERIES_EVERY = 10


def boundary_facts(plan: FlatTrajectory, start: tuple[float, ...], goal: tuple[float, ...],
                   params: RobotParams) -> dict[str, dict[str, float]]:
    """The plan's state at both ends against the requested rest poses (Table 4).

    Parameters
    ----------
    plan : FlatTrajectory
        The leader's plan (eqs 43-47 or the rest-to-rest plan of :mod:`flatsim.planning`).
    start, goal : tuple of float
        Requested poses ``[x, y, theta]`` at ``t = 0`` and ``t = T``.
    params : RobotParams
        Robot parameters (Table 3) for the plan's states and rates (eqs 37-40).

    Returns
    -------
    dict
        ``{"start": {...}, "goal": {...}}``, each with ``requested_heading``, ``heading``,
        ``heading_error`` (wrapped to ``(-pi, pi]``), ``v``, ``v_dot`` and ``omega``.
    """
    T = plan.duration
    state, torque = plan.states(np.array([0.0, T]), params)
    rates = model.dynamics(state, torque, params)
    out = {}
    for i, (end, want) in enumerate((("start", start), ("goal", goal))):
        out[end] = {
            "requested_heading": float(want[2]),
            "heading": float(state[i, 2]),
            "heading_error": float(wrap_angle(state[i, 2] - want[2])),
            "v": float(state[i, 3]), "v_dot": float(rates[i, 3]), "omega": float(state[i, 4]),
        }
    return out


def torque_plant_runs(plan: FlatTrajectory, params: RobotParams, cfg: TorqueLevel,
                      x0: np.ndarray | None = None) -> dict[str, Any]:
    """The leader on the torque plant: torque-level law and kinematic cascade, free and saturated.

    Parameters
    ----------
    plan : FlatTrajectory
        The leader's plan, tracked by both controllers.
    params : RobotParams
        Robot parameters (Table 3) of the torque plant (eqs 3-4).
    cfg : TorqueLevel
        The scenario's ``[torque_level]`` table: poles of the torque-level law, rest
        regularisation ``epsilon``, step ``dt``, optional ``torque_limit`` and its
        ``saturation`` mode, inner-loop gain ``k_omega`` of the cascade.
    x0 : ndarray, optional
        Initial torque-plant state ``(1, 5)``; default: the plan's own (exact initial conditions).

    Returns
    -------
    dict
        ``{"config": asdict(cfg), "runs": {name: summary}}``; names ``torque_flatness``,
        ``kinematic_cascade`` and, with a torque limit, the same with ``_saturated``. Each summary
        holds :meth:`flatsim.torque_control.TorqueRun.summary` and a ``torque_series`` (every
        :data:`SERIES_EVERY`-th sample) for :func:`flatsim.plots.torque_figure`.
    """
    runs = {}
    limits = [None] if cfg.torque_limit is None else [None, cfg.torque_limit]
    for limit in limits:
        tag = "" if limit is None else "_saturated"
        t_run = torque_control.simulate(plan, params, poles=cfg.poles, dt=cfg.dt, x0=x0, epsilon=cfg.epsilon,
                                        torque_limit=limit, saturation=cfg.saturation)
        # the cascade divides by the speed: a strictly positive regularisation even when epsilon = 0
        c_run = torque_control.simulate_cascade(plan, params, k_omega=cfg.k_omega, dt=cfg.dt, x0=x0,
                                                epsilon=max(cfg.epsilon, 1e-6), torque_limit=limit,
                                                saturation=cfg.saturation)
        for run in (t_run, c_run):
            summary = {k: (v[0] if isinstance(v, list) else v) for k, v in run.summary().items()}
            k = SERIES_EVERY
            summary["torque_series"] = {"time": run.time[::k].tolist(),
                                        "tau_r": run.torque[::k, 0, 0].tolist(),
                                        "tau_l": run.torque[::k, 0, 1].tolist(),
                                        "position_error": run.position_error[::k, 0].tolist()}
            runs[run.controller + tag] = summary
    return {"config": asdict(cfg), "runs": runs}


def facts(result: Result, cfg: TorqueLevel | None = None) -> dict[str, Any]:
    """The post-step's JSON-ready facts of a simulated scenario.

    Parameters
    ----------
    result : flatsim.simulate.Result
        A simulated scenario; its ``plan`` is the leader's plan.
    cfg : TorqueLevel, optional
        ``[torque_level]`` configuration; default: the scenario's own (``None``: no torque-plant runs).

    Returns
    -------
    dict
        ``planner``, ``plan`` (:func:`boundary_facts`), ``leader_final_heading_error`` (rad, of the
        primary controller, wrapped to ``(-pi, pi]``) and, with ``[torque_level]``, ``torque_level``
        (:func:`torque_plant_runs`).
    """
    sc = result.scenario
    cfg = sc.torque_level if cfg is None else cfg
    plan = result.plan
    out: dict[str, Any] = {"planner": sc.leader.planner,
                           "plan": boundary_facts(plan, sc.leader.start, sc.leader.goal, sc.params)}
    leader = result.states.get(result.primary, {}).get("leader")
    if leader is not None:
        out["leader_final_heading_error"] = float(wrap_angle(leader[-1, 2] - sc.leader.goal[2]))
    if cfg is not None:
        x0 = None
        if sc.leader.plan_start is not None and tuple(sc.leader.plan_start) != tuple(sc.leader.start[:2]):
            # the robot starts off the plan: the torque plant starts at rest on the robot's pose
            x0 = np.array([[*sc.leader.start, 0.0, 0.0]])
        out["torque_level"] = torque_plant_runs(plan, sc.params, cfg, x0)
    return out


def attach(result: Result) -> Result:
    """Store :func:`facts` in ``result.metrics["corrected"]`` and return ``result``."""
    result.metrics[KEY] = facts(result)
    return result
