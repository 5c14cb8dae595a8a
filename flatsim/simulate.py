"""Closed-loop simulation of a leader-follower team (dissertation chapter 5): the public entry.

The plant of every robot is the unicycle of eq 9 driven by speed and yaw rate (or the
torque model of eqs 20-24 with ``plant = "torque"``); the flatness controller adds its
compensator state ``v`` (the extension of eq 37), the PID its integrator and
derivative-filter states. The whole team, for every controller variant of a scenario at
once, is one ODE integrated with classical fixed-step RK4 (default 1 ms): the references
are smooth, the step is far below the fastest closed-loop time constant (about 0.1 s for
the gains used here, 10 ms for the PID derivative filter), and a fixed step keeps runs
bit-reproducible and directly comparable between controllers.

The machinery lives in :mod:`flatsim.sim`; this module is what users import.
"""

from flatsim.sim.layout import AUX, EXO, STATE
from flatsim.sim.references import plan_for
from flatsim.sim.runner import BACKENDS, DivergenceError, Result, run

__all__ = ["AUX", "BACKENDS", "EXO", "STATE", "DivergenceError", "Result", "plan_for", "run"]
