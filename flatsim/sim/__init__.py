"""The team simulation, one concept per module (imports go down this list, never up):

- :mod:`~flatsim.sim.layout`: named per-robot columns (state, parameters, broadcast, ...).
- :mod:`~flatsim.sim.team`: every (controller variant, robot) of a scenario as one batch.
- :mod:`~flatsim.sim.references`: the leader's plan, formation references, open-loop signals.
- :mod:`~flatsim.sim.plant`: the unicycle or torque plant with its perturbations.
- :mod:`~flatsim.sim.exogenous`: disturbance torques and measurement noise at the RK4 stages.
- :mod:`~flatsim.sim.closed_loop`: laws and plant over backend columns; :class:`ClosedLoop`.
- :mod:`~flatsim.sim.casadi_graph`: the closed loop as one CasADi Function.
- :mod:`~flatsim.sim.kernel`: the fused per-robot RK4 kernel (generated C, OpenMP over robots).
- :mod:`~flatsim.sim.integrators`: RK4 over the horizon on NumPy, the fused kernel, or CasADi mapaccum.
- :mod:`~flatsim.sim.runner`: :func:`run` a scenario into a :class:`Result`.

Users call :func:`flatsim.simulate.run`; this package is the machinery behind it.
"""

from flatsim.sim.closed_loop import ClosedLoop
from flatsim.sim.runner import BACKENDS, Result, run

__all__ = ["BACKENDS", "ClosedLoop", "Result", "run"]
