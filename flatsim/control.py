"""Control laws of the dissertation, written over columns (one entry per robot).

- :func:`flatness_law`: the flatness-based tracking controller on the extended kinematic
  model (eqs 49-56 for the leader, 62-66 for followers): ``delta = F_ref'' + rho1 e' +
  rho0 e``, inputs from the regularised inverse of eq 38.
- :func:`pid_law`: the PID formation controller of eq 68 on the errors of eq 59, as
  printed (speed channel multiplied by the leader speed ``v_j``) or corrected
  (feedforward of the reference speed and heading rate plus PID).
- :func:`broadcast`: what a robot tells its followers: its flat jet and heading jet.

Every function takes a backend ``B`` (see :mod:`flatsim.backend`) so that the same code
evaluates NumPy columns or builds CasADi expressions.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from flatsim.backend import Backend, Col, Cols, Rows

#: flatness gains of eqs 51-52 (leader) and 63-64 (followers), by name
FLAT_GAINS = ("rho0_x", "rho1_x", "rho0_y", "rho1_y")
#: PID gains of eq 68, by name
PID_GAINS = ("kp_x", "ki_x", "kd_x", "kp_y", "ki_y", "kd_y")


@dataclass
class FlatnessOutput:
    """Inputs of the extended kinematic model and their rates (for the broadcast)."""

    u_bar: Col
    omega: Col
    u_bar_dot: Col
    omega_dot: Col


def flatness_law(B: Backend, pose: Cols, v: Col, ref: Rows, gains: Mapping[str, Col], eps: Col) -> FlatnessOutput:
    """Flatness-based tracking controller (eqs 49-52, 63-64) with the eq 38 inverse.

    Parameters
    ----------
    pose : [x, y, theta] columns; ``v`` the compensator state (eq 37).
    ref : rows ``F_ref, F_ref', F_ref'', F_ref'''`` of the reference.
    gains : columns by :data:`FLAT_GAINS` name (``rho*_x``: eq 51, ``rho*_y``: eq 52).
    eps : regularisation speed of ``1/v`` (see ``kin_decouple``).

    The closed loop obeys ``e'' + rho1 e' + rho0 e = 0`` (eqs 55-56) wherever
    ``|v| >> eps``. The input rates follow from ``delta' = F_ref''' + rho1 e'' + rho0 e'``
    with the realised ``F''``.
    """
    x, y, th = pose
    r0 = (gains["rho0_x"], gains["rho0_y"])
    r1 = (gains["rho1_x"], gains["rho1_y"])
    c, s = B.cos(th), B.sin(th)
    F_dot = (v * c, v * s)
    e = [ref[0][i] - (x, y)[i] for i in range(2)]
    e_dot = [ref[1][i] - F_dot[i] for i in range(2)]
    delta = [ref[2][i] + r1[i] * e_dot[i] + r0[i] * e[i] for i in range(2)]
    u_bar, omega = B.call("kin_decouple", [x, y, th, v], delta, [eps])
    F_ddot = (u_bar * c - v * omega * s, u_bar * s + v * omega * c)
    e_ddot = [ref[2][i] - F_ddot[i] for i in range(2)]
    delta_dot = [ref[3][i] + r1[i] * e_ddot[i] + r0[i] * e_dot[i] for i in range(2)]
    u_bar_dot, omega_dot = B.call("kin_decouple_rate", [x, y, th, v], delta, delta_dot, [eps])
    return FlatnessOutput(u_bar, omega, u_bar_dot, omega_dot)


@dataclass
class PidOutput:
    """Unicycle commands and the rates of the PID's integrator and filter states."""

    v: Col
    omega: Col
    integral_dot: Cols
    filter_dot: Cols


def pid_law(
    B: Backend, pose: Cols, ref: Rows, leader_speed: Col, leader_rate: Col, integral: Cols, filt: Cols,
    gains: Mapping[str, Col], n_filter: Col, printed: Col,
) -> PidOutput:
    """PID formation controller (eq 68) on the body-frame errors of eq 59.

    ``e_x, e_y`` are the reference-minus-follower position errors rotated into the
    follower's frame (eq 59). The derivative terms use a first-order filter
    ``D = N (e - z)``, ``z' = D`` (Simulink's PID block form), started at ``z = e`` so
    that there is no derivative kick at ``t = 0``.

    ``printed`` (column of 0/1) selects eq 68 as printed,
    ``v = v_j (kp_x e_x + ki_x int e_x + kd_x e_x')``, ``omega = kp_y e_y + ...``, or the
    corrected form ``v = heading . F_ref' + PID_x``, ``omega = theta_j' + PID_y``: the
    printed speed channel commands zero speed at zero error, so it cannot track a moving
    reference without a standing error. ``gains`` are columns by :data:`PID_GAINS` name.
    """
    x, y, th = pose
    kp_x, ki_x, kd_x, kp_y, ki_y, kd_y = (gains[k] for k in PID_GAINS)
    c, s = B.cos(th), B.sin(th)
    dx, dy = ref[0][0] - x, ref[0][1] - y
    e_x = c * dx + s * dy
    e_y = -s * dx + c * dy
    D_x = n_filter * (e_x - filt[0])
    D_y = n_filter * (e_y - filt[1])
    pid_x = kp_x * e_x + ki_x * integral[0] + kd_x * D_x
    pid_y = kp_y * e_y + ki_y * integral[1] + kd_y * D_y
    v_ref = c * ref[1][0] + s * ref[1][1]
    v = printed * leader_speed * pid_x + (1 - printed) * (v_ref + pid_x)
    omega = printed * pid_y + (1 - printed) * (leader_rate + pid_y)
    return PidOutput(v, omega, [e_x, e_y], [D_x, D_y])


def body_errors(B: Backend, pose: Cols, ref_position: Cols) -> Cols:
    """``[e_x, e_y]``: reference minus robot position in the robot frame (eq 59)."""
    x, y, th = pose
    c, s = B.cos(th), B.sin(th)
    dx, dy = ref_position[0] - x, ref_position[1] - y
    return [c * dx + s * dy, -s * dx + c * dy]


def broadcast(B: Backend, pose: Cols, v: Col, u_bar: Col, omega: Col, u_bar_dot: Col, omega_dot: Col
              ) -> tuple[Rows, Cols]:
    """A robot's flat jet ``F..F'''`` and heading jet ``[theta, theta', theta'', theta''']``.

    From the unicycle with speed ``v`` (rate ``u_bar``, second rate ``u_bar_dot``) and yaw
    rate ``omega`` (rate ``omega_dot``): ``F' = v h``, ``F'' = u_bar h + v omega n``,
    ``F''' = (u_bar_dot - v omega^2) h + (2 u_bar omega + v omega_dot) n`` with heading
    ``h`` and normal ``n``. ``theta'''`` is not known to the robot and is sent as 0 (it
    only enters a grandchild's reference jerk).
    """
    x, y, th = pose
    c, s = B.cos(th), B.sin(th)
    a_h = u_bar_dot - v * omega * omega
    a_n = 2 * u_bar * omega + v * omega_dot
    rows = [
        [x, y],
        [v * c, v * s],
        [u_bar * c - v * omega * s, u_bar * s + v * omega * c],
        [a_h * c - a_n * s, a_h * s + a_n * c],
    ]
    heading = [th, omega, omega_dot, B.zeros_like(th)]
    return rows, heading
