"""Optimal flat trajectories with CasADi + IPOPT: the planner lives in :mod:`flatsim.planning.optimal`.

This module keeps ``flatsim.optimal.plan(...)`` / ``solve(...)`` working; new code imports
``flatsim.planning.optimal``.
"""

from flatsim.planning.optimal import (
    COSTS,
    END_POINTS,
    OBSTACLE_FACTOR,
    OptimalPlan,
    bernstein_to_power,
    constraint_grid,
    plan,
    solve,
    trajectory_from_points,
    verify,
)

__all__ = ["COSTS", "END_POINTS", "OBSTACLE_FACTOR", "OptimalPlan", "bernstein_to_power", "constraint_grid", "plan",
           "solve", "trajectory_from_points", "verify"]
