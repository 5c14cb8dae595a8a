"""Tracking and formation metrics (dissertation chapter 5, Table 6).

Per robot and controller: the position tracking error ``|p - p_ref|``; for followers the
separation-distance error ``l - l_ref`` and the bearing error ``phi - phi_ref`` (wrapped
to ``(-pi, pi]``), both measured with eq 27 in the convention that inverts eq 28.
"""

from __future__ import annotations

import numpy as np

from flatsim import model


def wrap(angle):
    """Angle wrapped to ``(-pi, pi]``."""
    return np.pi - np.mod(np.pi - np.asarray(angle), 2 * np.pi)


def settling_time(time: np.ndarray, error: np.ndarray, fraction: float = 0.02) -> float | None:
    """First time after which ``|error|`` stays within ``fraction`` of ``|error[0]|``.

    ``0.0`` if the initial error is zero and stays zero; ``None`` if it never settles.
    """
    bound = fraction * abs(float(error[0]))
    outside = np.flatnonzero(np.abs(error) > bound)
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(error) - 1:
        return None
    return float(time[outside[-1] + 1])


def summary(time: np.ndarray, error: np.ndarray, settle: bool = True) -> dict:
    """``{min, max, rms, final[, initial, settling_time]}`` of a signed or unsigned error."""
    out = {
        "min": float(np.min(error)),
        "max": float(np.max(error)),
        "rms": float(np.sqrt(np.mean(error**2))),
        "final": float(error[-1]),
    }
    if settle:
        out["initial"] = float(error[0])
        out["settling_time"] = settling_time(time, error)
    return out


def formation_errors(leader_pose: np.ndarray, follower_xy: np.ndarray, l_phi) -> tuple[np.ndarray, np.ndarray]:
    """Distance and bearing errors ``(n,)`` of a follower to its leader (eq 27)."""
    measured = model.formation_measure(leader_pose, follower_xy)
    return measured[:, 0] - l_phi[0], wrap(measured[:, 1] - l_phi[1])


def team_metrics(result) -> dict:
    """Metrics of every controller and robot, in the layout of ``results/metrics.json``."""
    sc = result.scenario
    parents = {f.name: f.parent for f in sc.followers}
    geometry = {f.name: (f.l, f.phi) for f in sc.followers}
    out: dict = {"scenario": sc.name, "controllers": {}}
    t = result.time
    for variant in sc.controllers:
        states, refs = result.states[variant], result.references[variant]
        robots = {}
        for robot, st in states.items():
            pos_err = np.linalg.norm(st[:, :2] - refs[robot], axis=-1)
            entry = {"position_error": summary(t, pos_err, settle=False)}
            if robot != "leader":
                dist, bear = formation_errors(states[parents[robot]][:, :3], st[:, :2], geometry[robot])
                entry["distance_error"] = summary(t, dist)
                entry["bearing_error"] = summary(t, bear)
            robots[robot] = entry
        out["controllers"][variant] = robots
    return out
