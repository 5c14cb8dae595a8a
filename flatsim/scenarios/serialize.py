"""``dump(scenario) -> str``: a :class:`~flatsim.scenarios.types.Scenario` as a scenario file.

The text re-loads into an equal scenario (``from_mapping(tomllib.loads(dump(s))) == s``):
floats are written with ``repr`` (shortest round-trip form), every follower as an explicit
``[[followers]]`` table (a ``[formation]`` is written expanded), and a field is omitted only
when its value is the dataclass default the parser would give it anyway.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import fields
from typing import Any

from flatsim.scenarios.types import Follower, Leader, Perturbations, Scenario, TorqueLevel
from flatsim.schema import default_of


def value(v: Any) -> str:
    """One TOML value: a string (JSON escapes are valid TOML), bool, int, float, list or inline table."""
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write a non-finite number {v!r}")
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} to TOML")


def key(k: str) -> str:
    """A bare key when it may be one, else a quoted key."""
    return k if k and all(c.isalnum() or c in "_-" for c in k) and k.isascii() else json.dumps(k)


def _lines(items: Iterable[tuple[str, Any]]) -> list[str]:
    return [f"{key(k)} = {value(v)}" for k, v in items if v is not None]


def _non_default(obj: Any, names: Iterable[str]) -> list[tuple[str, Any]]:
    """``(name, value)`` of the fields of ``obj`` that differ from their defaults."""
    default = type(obj)()
    return [(n, getattr(obj, n)) for n in names if getattr(obj, n) != getattr(default, n)]


def _perturbations(p: Perturbations) -> list[str]:
    d = Perturbations()
    out = _lines(_non_default(p, ("torque_limit", "wheel_speed_limit", "seed", "leader_delay")))
    if (p.disturbance_kind, p.disturbance, p.frequency) != (d.disturbance_kind, d.disturbance, d.frequency):
        out += ["", "[perturbations.disturbance]"] + _lines(
            [("kind", p.disturbance_kind), ("amplitude", p.disturbance), ("frequency", p.frequency)])
    if (p.viscous, p.coulomb) != (d.viscous, d.coulomb):
        out += ["", "[perturbations.friction]"] + _lines([("viscous", p.viscous), ("coulomb", p.coulomb)])
    if p.mismatch != d.mismatch:
        out += ["", "[perturbations.mismatch]"] + _lines(zip(("m", "I", "b", "d", "r"), p.mismatch, strict=True))
    if (p.noise_pose, p.noise_speed) != (d.noise_pose, d.noise_speed):
        out += ["", "[perturbations.noise]"] + _lines([("pose", p.noise_pose), ("speed", p.noise_speed)])
    return out


def _leader(leader: Leader) -> list[str]:
    items: list[tuple[str, Any]] = [("start", leader.start), ("goal", leader.goal), ("planner", leader.planner),
             ("controller", leader.controller), ("plan_start", leader.plan_start)]
    if leader.flatness:
        items.append(("flatness", leader.flatness))
    return _lines(items)


def _follower(f: Follower) -> list[str]:
    items: list[tuple[str, Any]] = [("name", f.name), ("l", f.l), ("phi", f.phi), ("start", f.start),
                                    ("parent", f.parent), ("follow", f.follow)]
    items += [(g, getattr(f, g)) for g in ("flatness", "pid") if getattr(f, g)]
    items += [(k, getattr(f, k)) for k in ("model", "poles", "params") if getattr(f, k) != default_of(Follower, k)]
    return _lines(items)


def _torque_level(t: TorqueLevel) -> list[str]:
    return _lines((f.name, getattr(t, f.name)) for f in fields(TorqueLevel))


def dump(sc: Scenario) -> str:
    """The scenario file of ``sc`` (TOML text); re-loading it gives an equal :class:`Scenario`.

    ``source`` is not written (it is where a scenario was read from, not part of it).
    """
    top = [("name", sc.name), ("duration", sc.duration), ("dt", sc.dt), ("record_dt", sc.record_dt),
           ("controllers", list(sc.controllers)), ("plant", sc.plant), ("safety_radius", sc.safety_radius),
           ("max_memory_gb", sc.max_memory_gb)]
    out = ["# written by flatsim.scenarios.dump", *_lines(top)]
    out += ["", "[params]", *_lines((f.name, getattr(sc.params, f.name)) for f in fields(sc.params))]
    out += ["", "[leader]", *_leader(sc.leader)]
    out += ["", "[control]", *_lines([("epsilon", sc.epsilon), ("pid_filter", sc.pid_filter),
                                      ("inner_k_v", sc.inner_gains[0]), ("inner_k_omega", sc.inner_gains[1])])]
    pert = _perturbations(sc.perturbations)
    if pert:
        out += ["", "[perturbations]", *pert]
    if sc.torque_level is not None:
        out += ["", "[torque_level]", *_torque_level(sc.torque_level)]
    for f in sc.followers:
        out += ["", "[[followers]]", *_follower(f)]
    return "\n".join(out) + "\n"
