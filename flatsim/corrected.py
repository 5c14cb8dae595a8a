"""Transitional shim, deleted by the next commit: the pieces of the old module live elsewhere.

- ``plan_for`` / ``PLANNERS``: :func:`flatsim.planning.plan_between` / :data:`flatsim.planning.PLANNERS`;
- ``boundary_facts``, ``torque_level``, ``extras``: :mod:`flatsim.postprocess` (run by the CLI);
- ``report_lines``, ``side_by_side``, ``main``: :mod:`flatsim.report` (``flatsim compare``);
- ``torque_figure``: :mod:`flatsim.plots`;
- ``TorqueLevel`` / ``parse_torque_level``: kept here only until they move to :mod:`flatsim.scenarios`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flatsim import planning, postprocess, torque_control
from flatsim.planning import FlatTrajectory

PLANNERS = tuple(planning.PLANNERS)


def plan_for(planner: str, start, goal, duration: float, plan_start=None) -> FlatTrajectory:
    """:func:`flatsim.planning.plan_between` (kept for ``flatsim.simulate`` until it calls the registry)."""
    return planning.plan_between(planner, start, goal, duration, plan_start)


@dataclass(frozen=True)
class TorqueLevel:
    """``[torque_level]``: the leader on the torque plant (see :mod:`flatsim.torque_control`)."""

    poles: tuple[float, float, float] = (-2.0, -2.5, -3.0)
    epsilon: float = 0.01
    dt: float = 0.01
    torque_limit: float | None = None
    saturation: str = "clip"
    k_omega: float = 20.0


def parse_torque_level(data, where: str = "scenario.torque_level", error=ValueError) -> TorqueLevel | None:
    """Validate a ``[torque_level]`` mapping (``None``: absent); ``error`` is raised with the field named."""
    if data is None:
        return None
    if not isinstance(data, dict):
        raise error(f"{where}: expected a table, got {type(data).__name__}")
    known = {"poles", "epsilon", "dt", "torque_limit", "saturation", "k_omega"}
    for key in data:
        if key not in known:
            raise error(f"{where}.{key}: unknown key")

    def number(key, default, positive=True, allow_zero=False):
        value = data.get(key, default)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise error(f"{where}.{key}: expected a finite number, got {value!r}")
        if positive and (value < 0 or (value == 0 and not allow_zero)):
            raise error(f"{where}.{key}: must be > 0, got {value!r}")
        return float(value)

    poles = data.get("poles", list(TorqueLevel.poles))
    if not (isinstance(poles, list) and len(poles) == 3 and all(
            isinstance(p, (int, float)) and not isinstance(p, bool) and math.isfinite(p) and p < 0 for p in poles)):
        raise error(f"{where}.poles: expected 3 negative real poles, got {poles!r}")
    saturation = data.get("saturation", "clip")
    if saturation not in torque_control.SATURATION_MODES:
        raise error(f"{where}.saturation: expected one of {torque_control.SATURATION_MODES}, got {saturation!r}")
    return TorqueLevel(tuple(float(p) for p in poles), number("epsilon", 0.01, allow_zero=True),
                       number("dt", 0.01), number("torque_limit", None), saturation, number("k_omega", 20.0))


def extras(result, cfg: TorqueLevel | None = None) -> dict:
    """:func:`flatsim.postprocess.facts` (kept for ``flatsim.simulate.run`` until it stops calling it)."""
    return postprocess.facts(result, cfg)
