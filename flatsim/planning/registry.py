"""The one registry of leader planners (scenario key ``planner``).

A planner maps ``(start_pose, goal_pose, duration)`` to a :class:`FlatTrajectory`. To add
one, write it in its own module of this package and add it to :data:`PLANNERS`; scenarios,
sweeps and the CLI find it here by name.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike

from flatsim.planning.heading_aware import rest_to_rest
from flatsim.planning.polynomial import thesis_plan
from flatsim.planning.trajectory import FlatTrajectory

#: ``(start_pose, goal_pose, duration) -> FlatTrajectory``, poses ``(x, y, theta)``
Planner: TypeAlias = Callable[[ArrayLike, ArrayLike, float], FlatTrajectory]


def _quintic_planner(start: ArrayLike, goal: ArrayLike, duration: float) -> FlatTrajectory:
    """eqs 43-47: quintic in each flat output between the start and goal positions."""
    return thesis_plan(np.asarray(start, dtype=float)[:2], np.asarray(goal, dtype=float)[:2], duration)


def _rest_to_rest_planner(start: ArrayLike, goal: ArrayLike, duration: float) -> FlatTrajectory:
    """The heading-aware rest-to-rest plan (:func:`flatsim.planning.rest_to_rest`) between two poses."""
    return rest_to_rest(start, goal, duration)


#: the one registry of leader planners: name -> ``f(start_pose, goal_pose, duration)``
PLANNERS: dict[str, Planner] = {"quintic": _quintic_planner, "rest_to_rest": _rest_to_rest_planner}


def plan_between(planner: str, start: ArrayLike, goal: ArrayLike, duration: float,
                 plan_start: ArrayLike | None = None) -> FlatTrajectory:
    """The plan of ``planner`` (a :data:`PLANNERS` name) from ``start`` to ``goal`` poses.

    ``plan_start`` (``x, y``) overrides the start position of the plan (the robot may start
    elsewhere, to study an initial tracking error); the start heading is kept.
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner: unknown planner {planner!r} (expected one of {tuple(PLANNERS)})")
    pose = np.asarray(start, dtype=float)
    xy = pose[:2] if plan_start is None else np.asarray(plan_start, dtype=float)
    return PLANNERS[planner](np.append(xy, pose[2]), goal, duration)
