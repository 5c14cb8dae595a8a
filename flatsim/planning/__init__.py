"""Trajectory planning in flat output space (dissertation section 4.3, eqs 41-48, and beyond).

A :class:`FlatTrajectory` is a piecewise polynomial ``F(t) = (x(t), y(t))`` on
``[0, duration]`` with a driving direction (gear) per piece. States and torques follow
from it through the generated flatness map; at instants of rest (``F' = 0``), where that
map is singular, the limits are computed exactly from the polynomial (heading from the
first non-vanishing derivative).

Modules, one concept each
-------------------------
:mod:`~flatsim.planning.trajectory`
    :class:`FlatTrajectory`, its states (rest limits, :func:`reverse_branch`), :func:`taylor_shift`.
:mod:`~flatsim.planning.polynomial`
    The dissertation's eq 47 (:func:`quintic`, :func:`thesis_plan`, :func:`eq47_matrix`,
    :func:`polynomial_coefficients`) and :func:`hermite` (degree ``2k + 1``, ``k = 2`` is eq 47).
    Rest-to-rest they give a straight line, so the heading at rest is the line's direction.
:mod:`~flatsim.planning.heading_aware`
    Heading-aware :func:`rest_to_rest` and :func:`chain` (e.g. forward then reverse).
:mod:`~flatsim.planning.limits`
    :func:`check_limits` (maxima of ``|v|``, ``|omega|``, wheel speeds and torques, dense
    sampling refined by golden-section search) and :func:`min_duration` (exact time scaling).
:mod:`~flatsim.planning.optimal`
    Optimal rest-to-rest plans with CasADi + IPOPT (``optimal.plan``, ``optimal.solve``).
:mod:`~flatsim.planning.models`
    The same for any robot model of :mod:`flatsim.models` (``plan_rest_to_rest``,
    ``model_states``, ``check_model_limits``, ``min_duration_model``);
    :mod:`~flatsim.planning.optimal_models` its optimal plans (``plan_model``).
:mod:`~flatsim.planning.registry`
    :data:`PLANNERS`, the one registry of leader planners, and :func:`plan_between`.

Headings are wrapped with :func:`flatsim.angles.wrap_angle`, to ``(-pi, pi]``.
"""

from flatsim.angles import wrap_angle
from flatsim.planning import optimal
from flatsim.planning.heading_aware import CUSP_TOL, TIME_LAW, chain, rest_to_rest
from flatsim.planning.limits import (
    QUANTITIES,
    SCALING_POWER,
    LimitReport,
    Limits,
    LimitsLike,
    Peak,
    check_limits,
    min_duration,
)
from flatsim.planning.polynomial import eq47_matrix, hermite, polynomial_coefficients, quintic, thesis_plan
from flatsim.planning.registry import PLANNERS, Planner, plan_between
from flatsim.planning.trajectory import REST_TOL, FlatTrajectory, reverse_branch, taylor_shift

__all__ = [
    "CUSP_TOL",
    "PLANNERS",
    "QUANTITIES",
    "REST_TOL",
    "SCALING_POWER",
    "TIME_LAW",
    "FlatTrajectory",
    "LimitReport",
    "Limits",
    "LimitsLike",
    "Peak",
    "Planner",
    "chain",
    "check_limits",
    "eq47_matrix",
    "hermite",
    "min_duration",
    "optimal",
    "plan_between",
    "polynomial_coefficients",
    "quintic",
    "rest_to_rest",
    "reverse_branch",
    "taylor_shift",
    "thesis_plan",
    "wrap_angle",
]
