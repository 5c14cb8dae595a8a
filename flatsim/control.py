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
    """Inputs of the extended kinematic model and their rates (for the broadcast):
    ``u_bar, omega`` (eq 38 inverted), their rates, and ``omega_ddot`` (the heading jerk)."""

    u_bar: Col
    omega: Col
    u_bar_dot: Col
    omega_dot: Col
    omega_ddot: Col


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
    with the realised ``F''``; the heading jerk ``omega_ddot`` from :func:`heading_jerk`
    with ``delta'' = F_ref'''' + rho1 e''' + rho0 e''``, where the reference snap
    ``F_ref''''`` is a fifth row of ``ref`` if given, else taken as 0 (a formation
    reference is known to its jerk only; the omitted term is ``v/(v^2 + eps^2) n . F_ref''''``).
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
    a_h = u_bar_dot - v * omega * omega
    a_n = 2 * u_bar * omega + v * omega_dot
    F_dddot = (a_h * c - a_n * s, a_h * s + a_n * c)
    snap = ref[4] if len(ref) > 4 else [B.zeros_like(x), B.zeros_like(x)]
    delta_ddot = [snap[i] + r1[i] * (ref[3][i] - F_dddot[i]) + r0[i] * e_ddot[i] for i in range(2)]
    omega_ddot = heading_jerk(B, th, v, u_bar, omega, u_bar_dot, omega_dot, delta, delta_dot, delta_ddot, eps)
    return FlatnessOutput(u_bar, omega, u_bar_dot, omega_dot, omega_ddot)


def heading_jerk(B: Backend, th: Col, v: Col, u_bar: Col, omega: Col, u_bar_dot: Col, omega_dot: Col,
                 delta: Cols, delta_dot: Cols, delta_ddot: Cols, eps: Col) -> Col:
    """``theta''' = omega''`` of a robot driven by the regularised inverse of eq 38.

    With heading ``h = (cos theta, sin theta)``, normal ``n``, ``q = n . delta`` and
    ``g(v) = v / (v^2 + eps^2)``, the inverse (generated ``kin_decouple``) gives ``omega =
    g q`` with ``v' = u_bar``. Differentiating twice with ``h' = omega n``, ``n' = -omega h``::

        q'  = n . delta' - omega (h . delta)
        q'' = n . delta'' - 2 omega (h . delta') - omega' (h . delta) - omega^2 q
        omega'' = g'' u_bar^2 q + g' u_bar' q + 2 g' u_bar q' + g q''

    with ``g' = (eps^2 - v^2) / (v^2 + eps^2)^2`` and ``g'' = 2 v (v^2 - 3 eps^2) /
    (v^2 + eps^2)^3``: the time derivative of ``kin_decouple_rate``'s ``omega_dot``.
    """
    c, s = B.cos(th), B.sin(th)
    h_delta = c * delta[0] + s * delta[1]
    h_delta_dot = c * delta_dot[0] + s * delta_dot[1]
    q = -s * delta[0] + c * delta[1]
    q_dot = -s * delta_dot[0] + c * delta_dot[1] - omega * h_delta
    q_ddot = -s * delta_ddot[0] + c * delta_ddot[1] - 2 * omega * h_delta_dot - omega_dot * h_delta - omega * omega * q
    w = v * v + eps * eps
    g = v / w
    g1 = (eps * eps - v * v) / (w * w)
    g2 = 2 * v * (v * v - 3 * eps * eps) / (w * w * w)
    return g2 * u_bar * u_bar * q + g1 * u_bar_dot * q + 2 * g1 * u_bar * q_dot + g * q_ddot


@dataclass
class PidOutput:
    """Unicycle commands and the rates of the PID's integrator and filter states."""

    v: Col
    omega: Col
    integral_dot: Cols
    filter_dot: Cols


def pid_law(
    B: Backend, pose: Cols, ref: Rows, leader_speed: Col, integral: Cols, filt: Cols,
    gains: Mapping[str, Col], n_filter: Col, printed: Col, eps: Col,
) -> PidOutput:
    """PID formation controller (eq 68) on the body-frame errors of eq 59.

    ``e_x, e_y`` are the reference-minus-follower position errors rotated into the
    follower's frame (eq 59). The derivative terms use a first-order filter
    ``D = N (e - z)``, ``z' = D`` (Simulink's PID block form), started at ``z = e`` so
    that there is no derivative kick at ``t = 0``.

    ``printed`` (column of 0/1) selects eq 68 as printed,
    ``v = v_j (kp_x e_x + ki_x int e_x + kd_x e_x')``, ``omega = kp_y e_y + ...``, or the
    corrected form the review derives (docs/ERRATA.md, eq 68): the unicycle inputs that
    keep a follower on its reference (eq 39 applied to the reference) plus the PID,
    ``v = |F_ref'| + PID_x``, ``omega = omega_ref + PID_y`` with ``omega_ref = (F_ref' x
    F_ref'') / (|F_ref'|^2 + eps^2)``, the reference's own heading rate, regularised at rest
    by the ``eps`` of eq 38 (an implementation choice: eq 39 is 0/0 there). The printed
    speed channel commands zero speed at zero error, so it cannot track a moving reference
    without a standing error. ``gains`` are columns by :data:`PID_GAINS` name.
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
    (vx, vy), (ax, ay) = ref[1], ref[2]
    speed2 = vx * vx + vy * vy
    v_ref = B.sqrt(speed2)
    omega_ref = (vx * ay - vy * ax) / (speed2 + eps * eps)
    v = printed * leader_speed * pid_x + (1 - printed) * (v_ref + pid_x)
    omega = printed * pid_y + (1 - printed) * (omega_ref + pid_y)
    return PidOutput(v, omega, [e_x, e_y], [D_x, D_y])


def body_errors(B: Backend, pose: Cols, ref_position: Cols) -> Cols:
    """``[e_x, e_y]``: reference minus robot position in the robot frame (eq 59)."""
    x, y, th = pose
    c, s = B.cos(th), B.sin(th)
    dx, dy = ref_position[0] - x, ref_position[1] - y
    return [c * dx + s * dy, -s * dx + c * dy]


def broadcast(B: Backend, pose: Cols, v: Col, u_bar: Col, omega: Col, u_bar_dot: Col, omega_dot: Col,
              omega_ddot: Col | None = None) -> tuple[Rows, Cols]:
    """A robot's flat jet ``F..F'''`` and heading jet ``[theta, theta', theta'', theta''']``.

    From the unicycle with speed ``v`` (rate ``u_bar``, second rate ``u_bar_dot``) and yaw
    rate ``omega`` (rates ``omega_dot``, ``omega_ddot``): ``F' = v h``, ``F'' = u_bar h + v
    omega n``, ``F''' = (u_bar_dot - v omega^2) h + (2 u_bar omega + v omega_dot) n`` with
    heading ``h`` and normal ``n``; ``theta''' = omega_ddot`` (:func:`heading_jerk` for the
    flatness law). ``theta'''`` enters the *child's* reference jerk (row 3 of eqs 28-30),
    hence the child's broadcast ``omega_dot`` and the grandchild's reference acceleration
    (a feed-forward term); a caller that does not know it (``None``) sends 0.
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
    heading = [th, omega, omega_dot, B.zeros_like(th) if omega_ddot is None else omega_ddot]
    return rows, heading
