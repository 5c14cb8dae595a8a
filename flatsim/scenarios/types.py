"""The validated scenario: :class:`Scenario` and its parts, with the names they may take.

Every default a scenario file may omit is declared here, on the dataclass field, and read
from there by the parser (:mod:`flatsim.scenarios.parse`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from flatsim.control import FLAT_GAINS
from flatsim.control import PID_GAINS as PID_GAINS  # re-exported: the gain names of eq 68
from flatsim.params import RobotParams

#: follower controllers that can be compared side by side (section 5.2)
CONTROLLERS = ("open_loop", "pid_as_printed", "pid", "flatness")
#: the leader's controllers (section 4.4, or none)
LEADER_CONTROLLERS = ("flatness", "open_loop")
#: names of the flatness gains of eqs 51-52 and 63-64, in the order the control law reads them
FLATNESS_GAINS = FLAT_GAINS  # gain names of the flatness law (one definition: flatsim.control)
#: names of the PID gains of eq 68, in the order the control law reads them
PLANTS = ("kinematic", "torque")
DISTURBANCES = ("constant", "sinusoid", "random")
#: s, the fixed RK4 step when a scenario gives no ``dt`` (section 4.3's simulations)
DEFAULT_DT = 0.001


class ScenarioError(ValueError):
    """A scenario file or mapping is malformed; the message names the field."""


@dataclass(frozen=True)
class Follower:
    """One follower: formation geometry ``(l, phi)`` (eq 27), start pose, gains.

    ``follow`` says what the follower's reference (eqs 28-30) is built on: ``"pose"``, its
    parent's measured pose and motion (the dissertation's leader-follower scheme), or
    ``"reference"``, its parent's own *reference*, relayed down the chain so that every
    reference rests on the leader's measured pose and the composed offsets (string-stable).
    """

    name: str
    l: float  # noqa: E741 (the dissertation's symbol)
    phi: float
    start: tuple[float, float, float]
    parent: str = "leader"
    flatness: dict[str, float] = field(default_factory=dict)
    pid: dict[str, float] = field(default_factory=dict)
    follow: str = "pose"
    #: the robot model (a name of ``flatsim.models.names()``); any other than ``"diffdrive"``
    #: makes the team a mixed one, simulated by :mod:`flatsim.sim.mixed` (issue 16)
    model: str = "diffdrive"
    #: poles of the flat-output error dynamics of a mixed-team follower (``relative_degree`` of
    #: them, negative; empty: :func:`flatsim.sim.mixed.default_poles`)
    poles: tuple[float, ...] = ()
    #: the robot model's parameters that differ from its defaults (keys of
    #: ``flatsim.models.get(model).param_names``, positive numbers; ``{}``: the model's defaults).
    #: The differential drive's Table 3 parameters are the scenario's ``params``, not these.
    params: dict[str, float] = field(default_factory=dict)


#: what a follower's reference is built on (see :class:`Follower`)
FOLLOW_MODES = ("pose", "reference")


@dataclass(frozen=True)
class Leader:
    """The leader: Table 4 boundary poses, planner, controller and gains.

    ``start`` is the robot's initial pose; the plan starts at ``plan_start`` (``x, y``),
    which defaults to the start position (set it to study an initial tracking error).
    ``planner`` is a name of :data:`flatsim.planning.PLANNERS`.
    """

    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    planner: str = "quintic"
    controller: str = "flatness"
    flatness: dict[str, float] = field(default_factory=dict)
    plan_start: tuple[float, float] | None = None


@dataclass(frozen=True)
class Perturbations:
    """Plant-side perturbations; every field off by default (section 6.4's future work).

    ``disturbance``: additive wheel torques ``[tau_r, tau_l]`` (N m), ``constant``,
    ``sinusoid`` (amplitude times ``sin(2 pi f t)``) or ``random`` (zero-mean normal with
    that standard deviation, redrawn every step, seeded). ``viscous`` (N m s/rad) and
    ``coulomb`` (N m) wheel friction. ``mismatch``: plant parameters as factors of the
    controller's nominal ``[m, I, b, d, r]``. ``noise_pose`` ``[x, y, theta]`` and
    ``noise_speed`` standard deviations of what each controller measures (seeded, redrawn
    every step). ``torque_limit`` (N m) and ``wheel_speed_limit`` (rad/s) of the motors.
    ``leader_delay`` (s): followers of a leader receive its broadcast that much late.
    Torque-level effects need ``plant = "torque"``.
    """

    disturbance_kind: str = "constant"
    disturbance: tuple[float, float] = (0.0, 0.0)
    frequency: float = 0.0
    viscous: float = 0.0
    coulomb: float = 0.0
    mismatch: tuple[float, float, float, float, float] = (1.0, 1.0, 1.0, 1.0, 1.0)
    noise_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise_speed: float = 0.0
    torque_limit: float | None = None
    wheel_speed_limit: float | None = None
    seed: int = 0
    leader_delay: float = 0.0

    @property
    def random(self) -> bool:
        """Whether any per-robot random signal is drawn."""
        return (self.disturbance_kind == "random" and any(self.disturbance)) or any(self.noise_pose) \
            or self.noise_speed > 0

    @property
    def torque_level(self) -> bool:
        """Whether anything acts on torques (needs the torque plant)."""
        return any(self.disturbance) or self.viscous > 0 or self.coulomb > 0 or self.mismatch != (1.0,) * 5 \
            or self.torque_limit is not None or self.wheel_speed_limit is not None or self.noise_speed > 0


@dataclass(frozen=True)
class TorqueLevel:
    """``[torque_level]``: the leader also driven on the torque plant (:mod:`flatsim.torque_control`).

    ``poles``: the error dynamics ``e''' + k2 e'' + k1 e' + k0 e = 0`` of the torque-level
    flatness law (1/s, negative reals). ``epsilon`` (m/s): rest regularisation of its
    decoupling (0 allowed). ``dt`` (s): RK4 step of these runs. ``torque_limit`` (N m per
    wheel): also run saturated, by ``saturation`` (a name of
    :data:`flatsim.torque_control.SATURATION_MODES`). ``k_omega`` (1/s): inner yaw-rate
    loop of the dissertation's kinematic design on the torque plant.
    """

    poles: tuple[float, float, float] = (-2.0, -2.5, -3.0)
    epsilon: float = 0.01
    dt: float = 0.01
    torque_limit: float | None = None
    saturation: str = "clip"
    k_omega: float = 20.0


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the shipped ``thesis.toml`` for every field)."""

    name: str
    duration: float
    dt: float
    controllers: tuple[str, ...]
    params: RobotParams
    leader: Leader
    followers: tuple[Follower, ...]
    #: m/s, regularisation of 1/v in the decoupling inverse (eq 38)
    epsilon: float = 0.01
    #: rad/s, first-order filter N of the PID derivative terms
    pid_filter: float = 100.0
    #: where it was read from (provenance: not compared, a saved and re-read scenario is equal)
    source: str = field(default="", compare=False)
    record_dt: float | None = None
    safety_radius: float = 0.2
    plant: str = "kinematic"
    perturbations: Perturbations = field(default_factory=Perturbations)
    #: 1/s, ``(k_v, k_omega)`` of the inner speed loop on the torque plant
    inner_gains: tuple[float, float] = (20.0, 20.0)
    #: optional ``[torque_level]``: the leader also on the torque plant
    torque_level: TorqueLevel | None = None
    #: GB, the memory limit of this scenario's run (default: ``FLATSIM_MAX_MEMORY_GB``, else half the available)
    max_memory_gb: float | None = None

    def to_toml(self) -> str:
        """This scenario as a scenario file (:func:`flatsim.scenarios.dump`); re-loading it gives an equal one."""
        from flatsim.scenarios.serialize import dump  # the writer sits above the types

        return dump(self)

    @property
    def record_every(self) -> int:
        """Integration steps between recorded samples (``record_dt / dt``, at least 1)."""
        if self.record_dt is None:
            return 1
        return max(1, int(round(self.record_dt / self.dt)))
