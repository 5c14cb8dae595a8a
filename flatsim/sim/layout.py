"""Named layouts of the per-robot columns of a team simulation, declared once.

The team builder (:mod:`flatsim.sim.team`), the closed loop (:mod:`flatsim.sim.closed_loop`)
and the CasADi graph (:mod:`flatsim.sim.casadi_graph`) all read these names; a gain, a
broadcast field or a state is found by name, never by a bare index.

Every layout is a tuple of column names plus named slices (or indices) into it:

- :data:`STATE`: a robot's closed-loop state (plant and controller states).
- :data:`P`: a robot's parameter row (controller-kind masks, gains, formation geometry).
- :data:`BC`: what a robot broadcasts to its followers (flat jet, heading jet, speed).
- :data:`AUX`: what is recorded besides the state (applied inputs, reference, torques).
- :data:`EXO`: the exogenous columns at each RK4 stage (disturbances, measurement noise).
"""

from __future__ import annotations

from typing import Final

from flatsim.control import FLAT_GAINS, PID_GAINS

#: controller kinds of a robot (the parameter masks select the law)
KIND_OPEN_LOOP, KIND_FLATNESS, KIND_PID = 0, 1, 2
#: law names by kind
LAW_NAMES = {KIND_OPEN_LOOP: "open_loop", KIND_FLATNESS: "flatness", KIND_PID: "pid"}


def _names(*fields: tuple[str, tuple[str, ...]]) -> tuple[tuple[str, ...], dict[str, slice]]:
    """Column names of consecutive named fields, and each field's slice."""
    names: list[str] = []
    slices: dict[str, slice] = {}
    for field_name, columns in fields:
        slices[field_name] = slice(len(names), len(names) + len(columns))
        names.extend(columns)
    return tuple(names), slices


#: closed-loop state of each robot (``v, omega`` are the robot's on the torque plant; on the
#: kinematic plant the applied speed is algebraic and ``v_c``, the flatness compensator of
#: eq 37, is the speed)
STATE = ("x", "y", "theta", "v", "omega", "v_c", "int_x", "int_y", "filt_x", "filt_y")


class StateLayout:
    """Named parts of :data:`STATE`."""

    pose: Final[slice] = slice(0, 3)  # x, y, theta
    body: Final[slice] = slice(0, 5)  # x, y, theta, v, omega: the torque plant's state
    v: Final[int] = 3
    omega: Final[int] = 4
    v_c: Final[int] = 5  # flatness compensator (eq 37)
    integral: Final[slice] = slice(6, 8)  # PID integrator states (eq 68)
    filt: Final[slice] = slice(8, 10)  # PID derivative-filter states


S = StateLayout()

_P_NAMES, _P = _names(
    ("masks", ("m_open_loop", "m_flatness", "m_pid")),
    ("flat_gains", FLAT_GAINS),
    ("pid_gains", PID_GAINS),
    ("printed", ("printed",)),
    ("l_phi", ("l", "phi")),
    ("follow_reference", ("follow_reference",)),
)


class ParamLayout:
    """Named parts of a robot's parameter row (:meth:`flatsim.sim.team.Team.param_matrix`).

    ``masks`` one 0/1 column per controller kind (open loop, flatness, PID) that blends
    the laws; ``flat_gains`` in :data:`flatsim.control.FLAT_GAINS` order; ``pid_gains`` in
    :data:`flatsim.control.PID_GAINS` order; ``printed`` 1 for eq 68 as printed; ``l_phi``
    the formation geometry ``(l, phi)`` of eq 27; ``follow_reference`` 1 for a follower whose
    reference is built on its parent's broadcast *reference* (``follow = "reference"``), 0 on
    its parent's pose (``follow = "pose"``, the dissertation's scheme).
    """

    names: Final[tuple[str, ...]] = _P_NAMES
    masks: Final[slice] = _P["masks"]
    flat_gains: Final[slice] = _P["flat_gains"]
    pid_gains: Final[slice] = _P["pid_gains"]
    printed: Final[int] = _P["printed"].start
    l_phi: Final[slice] = _P["l_phi"]
    follow_reference: Final[int] = _P["follow_reference"].start

    @property
    def size(self) -> int:
        return len(self.names)


P = ParamLayout()

_BC_NAMES, _BC = _names(
    ("flat", ("x", "y", "x_dot", "y_dot", "x_ddot", "y_ddot", "x_dddot", "y_dddot")),
    ("heading", ("theta", "theta_dot", "theta_ddot", "theta_dddot")),
    ("speed", ("v",)),
    ("ref_flat", ("ref_x", "ref_y", "ref_x_dot", "ref_y_dot", "ref_x_ddot", "ref_y_ddot", "ref_x_dddot",
                  "ref_y_dddot")),
    ("ref_heading", ("frame_theta", "frame_theta_dot", "frame_theta_ddot", "frame_theta_dddot")),
)


class BroadcastLayout:
    """Named parts of a robot's broadcast.

    Its own motion: flat jet ``F..F'''`` as ``(x, y)`` pairs (``flat``), heading jet
    ``theta..theta'''`` (``heading``) and speed (``speed``: the measured speed for the
    flatness law on the torque plant, else the commanded one). Its reference, relayed for
    children with ``follow = "reference"``: the rows ``F_ref..F_ref'''`` (``ref_flat``) and
    the heading jet of the frame they were built in (``ref_heading``). A leader relays its
    own measured jets (so every relayed reference rests on the leader's pose); a follower
    its reference and the frame heading it built it with (its parent's heading jet under
    ``follow = "pose"``, its parent's ``ref_heading`` under ``"reference"``).
    """

    names: Final[tuple[str, ...]] = _BC_NAMES
    flat: Final[slice] = _BC["flat"]
    heading: Final[slice] = _BC["heading"]
    theta_dot: Final[int] = _BC["heading"].start + 1
    speed: Final[int] = _BC["speed"].start
    ref_flat: Final[slice] = _BC["ref_flat"]
    ref_heading: Final[slice] = _BC["ref_heading"]

    @property
    def size(self) -> int:
        return len(self.names)


BC = BroadcastLayout()

#: recorded besides the state: applied speed and yaw rate, the tracked reference position,
#: and on the torque plant the commanded (saturated) wheel torques
AUX = ("v", "omega", "rx", "ry", "tau_r", "tau_l")


class AuxLayout:
    """Named parts of :data:`AUX`."""

    inputs: Final[slice] = slice(0, 2)
    v: Final[int] = 0
    reference: Final[slice] = slice(2, 4)
    torques: Final[slice] = slice(4, 6)


A = AuxLayout()

#: exogenous columns per stage: wheel disturbance torques, measurement noise on x, y, theta, v
EXO = ("d_r", "d_l", "n_x", "n_y", "n_theta", "n_v")


class ExoLayout:
    """Named parts of :data:`EXO`."""

    disturbance: Final[slice] = slice(0, 2)
    noise_pose: Final[slice] = slice(2, 5)
    noise_speed: Final[int] = 5


E = ExoLayout()

#: signals precomputed along the plan, one row per open-loop robot (at least one row): the
#: robot's nominal ``[v, omega, u_bar, omega_dot]`` and reference position ``[x_ref, y_ref]``,
#: then the plan's snap ``F_d^(4)`` (the same in every row; the leaders' law needs it for the
#: heading jerk it broadcasts, :func:`flatsim.control.heading_jerk`)
NOMINAL = ("v", "omega", "u_bar", "omega_dot", "x_ref", "y_ref", "plan_snap_x", "plan_snap_y")


class NominalLayout:
    """Named parts of :data:`NOMINAL`."""

    open_loop: Final[slice] = slice(0, 6)
    plan_snap: Final[slice] = slice(6, 8)


N = NominalLayout()
