"""Open-loop runs of the derived and the printed reduced models under a plan's torques.

The plan's open-loop torques are eq 19 solved for ``tau`` along the plan
(:meth:`flatsim.planning.FlatTrajectory.states`); the models are the derived one
(:func:`flatsim.model.dynamics`) and eqs 23 and 24 as printed (``generated/printed_model.py``,
emitted by ``make derive`` from the transcriptions). RK4 is :func:`flatsim.integrate.rk4`.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import numpy as np

from flatsim import model, planning
from flatsim.integrate import rk4
from flatsim.params import RobotParams
from generated import printed_model

#: open-loop consequence runs: 15 s at this step
DT, DURATION = 0.01, 15.0
#: Table 3
PARAMS = RobotParams()

Model = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _models() -> dict[str, Model]:
    p = PARAMS.as_array()
    return {
        "derived": lambda x, u: model.dynamics(x, u, PARAMS),
        "eq 23": lambda x, u: printed_model.eq23_dynamics(x, u, p),
        "eq 24": lambda x, u: printed_model.eq24_dynamics(x, u, p),
    }


@cache
def plan(name: str) -> planning.FlatTrajectory:
    """``thesis``: Table 4's rest-to-rest quintic (eq 47); ``turning``: a 90 degree turn.

    The turn goes from (0, 0) heading east at 0.1 m/s to (1, 1) heading north at 0.1 m/s in
    15 s (speed between 0.1 and 0.115 m/s, never at rest), for the consequences the
    straight Table 4 plan cannot show.
    """
    if name == "thesis":
        return planning.thesis_plan()
    if name == "turning":
        return planning.quintic([[0.0, 0.0], [0.1, 0.0], [0.0, 0.0]], [[1.0, 1.0], [0.0, 0.1], [0.0, 0.0]], DURATION)
    raise KeyError(f"plan: unknown plan {name!r} (thesis, turning)")


def _steps() -> int:
    return int(round(DURATION / DT))


@cache
def plan_grid(name: str) -> tuple[np.ndarray, np.ndarray]:
    """State and open-loop torques of a plan on the RK4 half-step grid (eq 19 solved for tau)."""
    tt = np.arange(2 * _steps() + 1) * (DT / 2)
    return plan(name).states(tt, PARAMS)


def plan_states(name: str) -> np.ndarray:
    """The plan's own state on the RK4 grid, ``(n + 1, 5)``."""
    return plan_grid(name)[0][::2]


@cache
def open_loop(model_name: str, plan_name: str, theta0: float | None = None) -> np.ndarray:
    """RK4 (10 ms) of ``model_name`` under the open-loop torques of a plan; ``(n + 1, 5)``.

    Starts at the plan's initial state, or with heading ``theta0`` if given. The torques
    are tabulated on the half-step grid, so the rate at ``t`` reads index ``2 t / DT``.
    """
    state, torque = plan_grid(plan_name)
    rate_fn = _models()[model_name]
    x0 = state[0].copy()
    if theta0 is not None:
        x0[2] = theta0
    times = np.arange(_steps() + 1) * DT
    return rk4(lambda t, xx: rate_fn(xx, torque[int(round(2 * t / DT))]), x0, times)
