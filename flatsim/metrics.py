"""Tracking and formation metrics (dissertation chapter 5, Table 6).

Per robot and controller: the position tracking error ``|p - p_ref|``; for followers the
separation-distance error ``l_ref - l`` and the bearing error ``phi_ref - phi`` (wrapped
to ``(-pi, pi]``), with ``(l, phi)`` measured by eq 27 (in the convention that inverts
eq 28) on the simulated poses of the follower and its parent. The sign is eq 49's,
*reference minus measured*, the one the dissertation's own Table 6 uses (its flatness row
reads 0.018 > 0 only as ``l_ref - l``): a positive distance error is a follower closer
to its parent than wanted.

Settling times use an absolute band tied to the task, not a fraction of the initial error
alone (which is meaningless when that error is tiny): the error settles once it stays
within ``max(2 % of |initial error|, floor)``, the floor :data:`SETTLING_FLOOR` 1 mm for
distances and positions, 1 mrad for bearings.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from flatsim import model
from flatsim.angles import wrap_angle
from flatsim.model import FloatArray
from flatsim.proximity import closest_approach

if TYPE_CHECKING:
    from flatsim.sim.runner import Result

#: fraction of the initial error that bounds the settling band
SETTLING_FRACTION = 0.02
#: absolute floor of the settling band by kind of error: m for distances, rad for bearings
SETTLING_FLOOR = {"distance": 1e-3, "bearing": 1e-3}


def settling_time(time: FloatArray, error: FloatArray, fraction: float = SETTLING_FRACTION,
                  floor: float = 0.0) -> float | None:
    """First time after which ``|error|`` stays within ``max(fraction |error[0]|, floor)``.

    ``0.0`` if it never leaves the band; ``None`` if it is outside the band at the end.
    """
    bound = settling_band(error, fraction, floor)
    outside = np.flatnonzero(np.abs(error) > bound)
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(error) - 1:
        return None
    return float(time[outside[-1] + 1])


def settling_band(error: FloatArray, fraction: float = SETTLING_FRACTION, floor: float = 0.0) -> float:
    """The settling band ``max(fraction |error[0]|, floor)`` of :func:`settling_time`."""
    return max(fraction * abs(float(error[0])), floor)


def summary(time: FloatArray, error: FloatArray, settle: bool = True, floor: float = 0.0) -> dict[str, float | None]:
    """``{min, max, rms, final[, initial, settling_time, settling_band]}`` of a signed or
    unsigned error; the settling band is ``max(2 % of |initial|, floor)``."""
    out: dict[str, float | None] = {
        "min": float(np.min(error)),
        "max": float(np.max(error)),
        "rms": float(np.sqrt(np.mean(error**2))),
        "final": float(error[-1]),
    }
    if settle:
        out["initial"] = float(error[0])
        out["settling_time"] = settling_time(time, error, floor=floor)
        out["settling_band"] = settling_band(error, floor=floor)
    return out


def torque_summary(time: FloatArray, torque: FloatArray, limit: float | None) -> dict[str, float]:
    """Peak commanded wheel torque and, under a limit, the time spent saturated (s)."""
    peak = np.max(np.abs(torque), axis=1)
    out = {"max_abs": float(peak.max()), "saturated_time": 0.0}
    if limit is not None and len(time) > 1:
        dt = np.diff(time)
        out["saturated_time"] = float(np.sum(dt[peak[:-1] >= limit * (1 - 1e-12)]))
    return out


def formation_errors(leader_pose: FloatArray, follower_xy: FloatArray, l_phi: Sequence[float] | FloatArray
                     ) -> tuple[FloatArray, FloatArray]:
    """Distance and bearing errors ``(n,)`` of a follower to its leader, eq 49's sign:
    ``l_ref - l`` and ``phi_ref - phi`` wrapped to ``(-pi, pi]``, ``(l, phi)`` by eq 27."""
    measured = model.formation_measure(leader_pose, follower_xy)
    return l_phi[0] - measured[:, 0], wrap_angle(l_phi[1] - measured[:, 1])


def row_summaries(time: FloatArray, errors: FloatArray, settle: bool = True, floor: float = 0.0
                  ) -> list[dict[str, float | None]]:
    """:func:`summary` of every row of ``errors`` ``(k, n_t)`` at once (one robot per row).

    The same numbers as ``[summary(time, e, settle, floor) for e in errors]``: the reductions
    run along each contiguous row, as NumPy reduces a 1-D array, in ``O(k n_t)`` array
    operations instead of ``k`` Python calls.
    """
    e = np.ascontiguousarray(errors, dtype=np.float64)
    cols: dict[str, list[float | None]] = {
        "min": e.min(axis=1).tolist(), "max": e.max(axis=1).tolist(),
        "rms": np.sqrt(np.mean(e**2, axis=1)).tolist(), "final": e[:, -1].tolist()}
    if settle:
        band = np.maximum(SETTLING_FRACTION * np.abs(e[:, 0]), floor)
        outside = np.abs(e) > band[:, None]
        n_t = e.shape[1]
        last = n_t - 1 - np.argmax(outside[:, ::-1], axis=1)
        ever: list[bool] = np.asarray(outside.any(axis=1)).tolist()
        t_after = np.asarray(time, dtype=np.float64)[np.minimum(last + 1, n_t - 1)]
        cols["initial"] = e[:, 0].tolist()
        cols["settling_time"] = [0.0 if not ev else (None if lt == n_t - 1 else ta)
                                 for ev, lt, ta in zip(ever, last.tolist(), t_after.tolist(), strict=True)]
        cols["settling_band"] = band.tolist()
    keys = list(cols)
    return [dict(zip(keys, vals, strict=True)) for vals in zip(*cols.values(), strict=True)]


def team_metrics(result: Result) -> dict[str, Any]:
    """Metrics of every controller and robot, in the layout of ``results/metrics.json``.

    Nested JSON-ready dicts (controllers, robots, error summaries), hence ``Any`` values.
    Every error is computed for all robots at once (:func:`row_summaries`), the closest
    approach by :func:`flatsim.proximity.closest_approach`: ``O(N log N)`` or better per
    instant, no per-robot Python loop beyond assembling the dicts.
    """
    sc = result.scenario
    parents = {f.name: f.parent for f in sc.followers}
    geometry = {f.name: (f.l, f.phi) for f in sc.followers}
    out: dict[str, Any] = {"scenario": sc.name, "controllers": {}, "team": {}}
    t = result.time
    for variant in sc.controllers:
        states, refs = result.states[variant], result.references[variant]
        names = list(states)
        index = {r: i for i, r in enumerate(names)}
        pose = np.stack([states[r][:, :3] for r in names])  # (n_robots, n_t, 3)
        ref = np.stack([refs[r] for r in names])
        pos_err = np.linalg.norm(pose[..., :2] - ref, axis=-1)  # (n_robots, n_t), rows contiguous
        position = row_summaries(t, pos_err, settle=False)
        followers = [r for r in names if r != "leader"]
        distance: dict[str, dict[str, float | None]] = {}
        bearing: dict[str, dict[str, float | None]] = {}
        if followers:
            fi = np.array([index[r] for r in followers])
            pi = np.array([index[parents[r]] for r in followers])
            n_f, n_t = len(followers), len(t)
            lp = np.array([geometry[r] for r in followers], dtype=float)
            measured = model.formation_measure(pose[pi].reshape(-1, 3), pose[fi, :, :2].reshape(-1, 2))
            dist = lp[:, :1] - measured[:, 0].reshape(n_f, n_t)
            bear = wrap_angle(lp[:, 1:] - measured[:, 1].reshape(n_f, n_t))
            distance = dict(zip(followers, row_summaries(t, dist, floor=SETTLING_FLOOR["distance"]), strict=True))
            bearing = dict(zip(followers, row_summaries(t, bear, floor=SETTLING_FLOOR["bearing"]), strict=True))
        robots: dict[str, dict[str, dict[str, float | None] | dict[str, float]]] = {}
        for robot, pos in zip(names, position, strict=True):
            entry: dict[str, dict[str, float | None] | dict[str, float]] = {"position_error": pos}
            if robot != "leader":
                entry["distance_error"] = distance[robot]
                entry["bearing_error"] = bearing[robot]
            if result.torques:
                entry["torque"] = torque_summary(t, result.torques[variant][robot], sc.perturbations.torque_limit)
            robots[robot] = entry
        out["controllers"][variant] = robots
        out["team"][variant] = _team_summary(sc, t, names, pose, pos_err)
    return out


def safety_warnings(metrics: dict[str, Any]) -> list[str]:
    """One line per controller whose robots came closer than the safety radius."""
    lines = []
    for variant, team in metrics.get("team", {}).items():
        if team.get("first_below_safety_radius") is not None:
            a, b = team["min_distance_pair"]
            lines.append(
                f"warning: {metrics['scenario']} {variant}: robots come within {team['min_distance']:.3g} m "
                f"(< safety radius {team['safety_radius']} m) first at t = {team['first_below_safety_radius']:.3g} s; "
                f"closest: {a} and {b} at t = {team['min_distance_time']:.3g} s"
            )
    return lines


def team_summary(result: Result, variant: str) -> dict[str, Any]:
    """Whole-team figures for one controller: formation error, closest approach, safety."""
    states, refs = result.states[variant], result.references[variant]
    names = list(states)
    pose = np.stack([states[r][:, :3] for r in names])
    pos_err = np.linalg.norm(pose[..., :2] - np.stack([refs[r] for r in names]), axis=-1)
    return _team_summary(result.scenario, result.time, names, pose, pos_err)


def _team_summary(sc: Any, t: FloatArray, names: list[str], pose: FloatArray, pos_err: FloatArray) -> dict[str, Any]:
    """:func:`team_summary` from the stacked poses ``(n_robots, n_t, 3)`` and position errors."""
    out: dict[str, Any] = {"safety_radius": sc.safety_radius}
    followers = [i for i, r in enumerate(names) if r != "leader"]
    if followers:
        err = pos_err[followers]
        out["formation_error_max"] = float(err.max())
        out["formation_error_rms"] = float(np.sqrt(np.mean(err**2)))
    xy = np.ascontiguousarray(pose[..., :2].transpose(1, 0, 2))  # (n_t, n_robots, 2)
    dist, when, (i, j), minima = closest_approach(t, xy)
    out["min_distance"] = dist if np.isfinite(dist) else None
    out["min_distance_time"] = when
    out["min_distance_pair"] = [names[i], names[j]]
    below = np.flatnonzero(minima < sc.safety_radius)
    out["first_below_safety_radius"] = float(t[below[0]]) if len(below) else None
    return out
