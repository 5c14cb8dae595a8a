"""What the robots are: the unicycle of eq 9 or the torque model of eqs 20-24 with its
perturbations, and the one torque-plant cascade (inner velocity loop through the nominal
inverse dynamics of eq 19) that both the team simulation and
:func:`flatsim.torque_control.simulate_cascade` drive.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from flatsim.scenarios import Scenario

if TYPE_CHECKING:
    from flatsim.backend import Backend, Col, Cols

#: speed scale of the smooth sign in Coulomb friction, rad/s
COULOMB_SMOOTHING = 0.01


@dataclass(frozen=True)
class Plant:
    """The plant of a scenario: ``kind`` ``"kinematic"`` (eq 9) or ``"torque"`` (eqs 22-24);
    ``nominal`` the controller's parameters ``[m, I, b, d, r]``, ``actual`` the robot's
    (mismatch applied); inner-loop gains ``(k_v, k_omega)``; motor limits and friction.
    Built by :func:`plant_for`."""

    kind: str
    nominal: tuple[float, ...]
    actual: tuple[float, ...]
    inner_gains: tuple[float, float]
    torque_limit: float | None
    wheel_speed_limit: float | None
    viscous: float
    coulomb: float
    noisy: bool = False


def plant_for(sc: Scenario) -> Plant:
    """The plant of a scenario: nominal parameters for the controllers, perturbed for the robot."""
    pert = sc.perturbations
    nominal = tuple(float(v) for v in sc.params.as_array())
    actual = tuple(v * f for v, f in zip(nominal, pert.mismatch, strict=True))
    noisy = any(pert.noise_pose) or pert.noise_speed > 0
    return Plant(sc.plant, nominal, actual, sc.inner_gains, pert.torque_limit, pert.wheel_speed_limit,
                 pert.viscous, pert.coulomb, noisy)


def inner_loop_torques(B: Backend, params: Cols, state: Cols, v_cmd: Col, omega_cmd: Col, u_bar: Col,
                       omega_dot_ff: Col, gains: tuple[float, float]) -> Cols:
    """Wheel-torque commands that realise a kinematic law's commands on the torque plant.

    The inner loop asks for ``v_dot = u_bar + k_v (v_cmd - v)`` and ``omega_dot =
    omega_dot_ff + k_omega (omega_cmd - omega)`` and the nominal inverse dynamics (eq 19,
    generated ``inverse_dynamics``) gives the torques. ``state`` is the measured
    ``[x, y, theta, v, omega]``, ``params`` the nominal ``[m, I, b, d, r]`` columns.
    """
    k_v, k_w = gains
    accel = [u_bar + k_v * (v_cmd - state[3]), omega_dot_ff + k_w * (omega_cmd - state[4])]
    torques: Cols = B.call("inverse_dynamics", list(state), accel, params)
    return torques


def wheel_torques(B: Backend, plant: Plant, state: Cols, command: Cols, exo: Cols) -> Cols:
    """Torques reaching the wheels: saturated, cut at the speed limit, disturbed, minus friction."""
    tau = list(command)
    if plant.torque_limit is not None:
        tau = [B.clip(t, -plant.torque_limit, plant.torque_limit) for t in tau]
    rates: Cols = []  # wheel spin rates, computed when a speed limit or friction needs them
    if plant.wheel_speed_limit is not None or plant.viscous or plant.coulomb:
        n = len(plant.actual)
        rates = B.call("wheel_speeds", state[3:5], [B.full_like(state[0], plant.actual[k]) for k in range(n)])
    if plant.wheel_speed_limit is not None:
        # a motor at its speed limit delivers no torque that would push it faster
        tau = [t * (1 - B.positive(abs(w) - plant.wheel_speed_limit) * B.positive(t * w))
               for t, w in zip(tau, rates, strict=True)]
    tau = [t + d for t, d in zip(tau, exo[:2], strict=True)]
    if plant.viscous or plant.coulomb:
        tau = [t - plant.viscous * w - plant.coulomb * B.tanh(w / COULOMB_SMOOTHING)
               for t, w in zip(tau, rates, strict=True)]
    return tau
