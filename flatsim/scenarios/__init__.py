"""Scenarios: TOML files validated into a :class:`Scenario`.

``load("thesis")`` loads a scenario shipped with the package; ``load("path/to.toml")``
a user's file. Every problem raises :class:`ScenarioError` with one line naming the
field, e.g. ``scenario.followers[0].phi: expected a number, got 'x'``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from flatsim.params import RobotParams

CONTROLLERS = ("open_loop", "pid_as_printed", "pid", "flatness")
LEADER_CONTROLLERS = ("flatness", "open_loop")
PLANNERS = ("quintic", "rest_to_rest")  # see flatsim.corrected.plan_for
FLATNESS_GAINS = ("rho0_x", "rho1_x", "rho0_y", "rho1_y")
PID_GAINS = ("kp_x", "ki_x", "kd_x", "kp_y", "ki_y", "kd_y")


class ScenarioError(ValueError):
    """A scenario file or mapping is malformed; the message names the field."""


@dataclass(frozen=True)
class Follower:
    """One follower: formation geometry ``(l, phi)`` (eq 27), start pose, gains."""

    name: str
    l: float  # noqa: E741 (the dissertation's symbol)
    phi: float
    start: tuple[float, float, float]
    parent: str = "leader"
    flatness: dict[str, float] = field(default_factory=dict)
    pid: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Leader:
    """The leader: Table 4 boundary poses, planner, controller and gains.

    ``start`` is the robot's initial pose; the plan starts at ``plan_start`` (``x, y``),
    which defaults to the start position (set it to study an initial tracking error).
    """

    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    planner: str = "quintic"
    controller: str = "flatness"
    flatness: dict[str, float] = field(default_factory=dict)
    plan_start: tuple[float, float] | None = None


PLANTS = ("kinematic", "torque")
DISTURBANCES = ("constant", "sinusoid", "random")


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
class Scenario:
    """A validated scenario."""

    name: str
    duration: float
    dt: float
    controllers: tuple[str, ...]
    params: RobotParams
    leader: Leader
    followers: tuple[Follower, ...]
    epsilon: float = 0.01
    pid_filter: float = 100.0
    source: str = ""
    record_dt: float | None = None
    safety_radius: float = 0.2
    plant: str = "kinematic"
    perturbations: Perturbations = field(default_factory=Perturbations)
    inner_gains: tuple[float, float] = (20.0, 20.0)
    #: optional ``[torque_level]``: the leader also on the torque plant (flatsim.corrected)
    torque_level: Any = None

    @property
    def record_every(self) -> int:
        """Integration steps between recorded samples (``record_dt / dt``, at least 1)."""
        if self.record_dt is None:
            return 1
        return max(1, int(round(self.record_dt / self.dt)))


def available() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return sorted(p.name[:-5] for p in resources.files(__name__).iterdir() if p.name.endswith(".toml"))


def load(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name, or a TOML file by path.

    Raises
    ------
    ScenarioError
        Unknown name, unreadable file, invalid TOML, or any invalid field.
    """
    text, source = _read(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: invalid TOML: {exc}") from None
    return from_mapping(data, source=source)


def _read(name_or_path: str | Path) -> tuple[str, str]:
    key = str(name_or_path)
    if key in available():
        return resources.files(__name__).joinpath(f"{key}.toml").read_text(), key
    path = Path(key)
    if path.suffix != ".toml" and not path.exists():
        raise ScenarioError(f"scenario: unknown scenario {key!r} (shipped: {', '.join(available())}; or a .toml path)")
    try:
        return path.read_text(), str(path)
    except OSError as exc:
        raise ScenarioError(f"scenario: cannot read {path}: {exc.strerror}") from None


class _Fields:
    """Typed access to one table, recording which keys were used."""

    def __init__(self, data: Any, where: str):
        if not isinstance(data, dict):
            raise ScenarioError(f"{where}: expected a table, got {type(data).__name__}")
        self.data, self.where, self.used = data, where, set()

    def get(self, key: str, kind: str, default: Any = None, required: bool = False) -> Any:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise ScenarioError(f"{self.where}.{key}: required field is missing")
            return default
        return _check(self.data[key], kind, f"{self.where}.{key}")

    def done(self) -> None:
        for key in self.data:
            if key not in self.used:
                raise ScenarioError(f"{self.where}.{key}: unknown key")


def _check(value: Any, kind: str, where: str) -> Any:
    if kind == "any":
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: expected a string, got {value!r}")
        return value
    if kind in ("number", "positive", "nonneg"):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ScenarioError(f"{where}: expected a finite number, got {value!r}")
        if kind == "positive" and value <= 0:
            raise ScenarioError(f"{where}: must be > 0, got {value!r}")
        if kind == "nonneg" and value < 0:
            raise ScenarioError(f"{where}: must be >= 0, got {value!r}")
        return float(value)
    if kind == "pose":
        if not isinstance(value, list) or len(value) != 3:
            raise ScenarioError(f"{where}: expected [x, y, theta], got {value!r}")
        return tuple(_check(v, "number", f"{where}[{i}]") for i, v in enumerate(value))
    if kind == "point":
        if not isinstance(value, list) or len(value) != 2:
            raise ScenarioError(f"{where}: expected [x, y], got {value!r}")
        return tuple(_check(v, "number", f"{where}[{i}]") for i, v in enumerate(value))
    if kind == "strlist":
        if not isinstance(value, list) or not value:
            raise ScenarioError(f"{where}: expected a non-empty list of strings, got {value!r}")
        return tuple(_check(v, "str", f"{where}[{i}]") for i, v in enumerate(value))
    raise AssertionError(kind)


def _gains(data: Any, names: tuple[str, ...], where: str, required: bool) -> dict[str, float]:
    if data is None:
        if required:
            raise ScenarioError(f"{where}: required gains are missing ({', '.join(names)})")
        return {}
    f = _Fields(data, where)
    out = {n: f.get(n, "number", required=True) for n in names}
    f.done()
    return out


def from_mapping(data: dict, source: str = "<mapping>") -> Scenario:
    """Validate a scenario mapping (the parsed TOML) into a :class:`Scenario`."""
    top = _Fields(data, "scenario")
    name = top.get("name", "str", default=Path(source).stem)
    duration = top.get("duration", "positive", required=True)
    dt = top.get("dt", "positive", default=0.001)
    if dt > duration:
        raise ScenarioError(f"scenario.dt: must not exceed duration ({duration}), got {dt}")
    record_dt = top.get("record_dt", "positive", default=None)
    safety_radius = top.get("safety_radius", "positive", default=0.2)
    controllers = top.get("controllers", "strlist", default=CONTROLLERS)
    for i, c in enumerate(controllers):
        if c not in CONTROLLERS:
            raise ScenarioError(f"scenario.controllers[{i}]: unknown controller {c!r} (expected one of {CONTROLLERS})")
    if len(set(controllers)) != len(controllers):
        raise ScenarioError("scenario.controllers: each controller may appear once")
    pf = _Fields(top.get("params", "any", default={}), "scenario.params")
    try:
        params = RobotParams.from_mapping(pf.data, where="scenario.params")
    except ValueError as exc:
        raise ScenarioError(str(exc).replace("RobotParams.", "scenario.params.")) from None

    lf = _Fields(top.get("leader", "any", required=True), "scenario.leader")
    planner = lf.get("planner", "str", default="quintic")
    if planner not in PLANNERS:
        raise ScenarioError(f"scenario.leader.planner: unknown planner {planner!r} (expected one of {PLANNERS})")
    lctrl = lf.get("controller", "str", default="flatness")
    if lctrl not in LEADER_CONTROLLERS:
        raise ScenarioError(
            f"scenario.leader.controller: unknown controller {lctrl!r} (expected one of {LEADER_CONTROLLERS})"
        )
    leader = Leader(
        start=lf.get("start", "pose", required=True),
        goal=lf.get("goal", "pose", required=True),
        planner=planner,
        controller=lctrl,
        flatness=_gains(lf.get("flatness", "any"), FLATNESS_GAINS, "scenario.leader.flatness", lctrl == "flatness"),
        plan_start=lf.get("plan_start", "point"),
    )
    lf.done()

    cf = _Fields(top.get("control", "any", default={}), "scenario.control")
    epsilon = cf.get("epsilon", "positive", default=0.01)
    pid_filter = cf.get("pid_filter", "positive", default=100.0)
    inner_gains = (cf.get("inner_k_v", "positive", default=20.0), cf.get("inner_k_omega", "positive", default=20.0))
    cf.done()
    plant = top.get("plant", "str", default="kinematic")
    if plant not in PLANTS:
        raise ScenarioError(f"scenario.plant: unknown plant {plant!r} (expected one of {PLANTS})")
    perturbations = _perturbations(top.get("perturbations", "any", default={}))
    if perturbations.torque_level and plant != "torque":
        raise ScenarioError('scenario.perturbations: torque-level perturbations need plant = "torque"')

    raw = top.get("followers", "any", default=[])
    if "formation" in data:
        if raw:
            raise ScenarioError("scenario.formation: give either [formation] or [[followers]], not both")
        raw = _expand_formation(top.get("formation", "any"), leader.start)
    if not isinstance(raw, list):
        raise ScenarioError("scenario.followers: expected an array of tables ([[followers]])")
    needs_flat = "flatness" in controllers
    needs_pid = any(c.startswith("pid") for c in controllers)
    followers = []
    for i, item in enumerate(raw):
        w = f"scenario.followers[{i}]"
        ff = _Fields(item, w)
        followers.append(
            Follower(
                name=ff.get("name", "str", default=f"follower{i + 1}"),
                l=ff.get("l", "positive", required=True),
                phi=ff.get("phi", "number", required=True),
                start=ff.get("start", "pose", required=True),
                parent=ff.get("parent", "str", default="leader"),
                flatness=_gains(ff.get("flatness", "any"), FLATNESS_GAINS, f"{w}.flatness", needs_flat),
                pid=_gains(ff.get("pid", "any"), PID_GAINS, f"{w}.pid", needs_pid),
            )
        )
        ff.done()
    _check_names(followers)
    from flatsim.corrected import parse_torque_level

    torque_level = parse_torque_level(top.get("torque_level", "any"), error=ScenarioError)
    top.done()
    return Scenario(name, duration, dt, tuple(controllers), params, leader, tuple(followers),
                    epsilon, pid_filter, source, record_dt, safety_radius, plant, perturbations, inner_gains,
                    torque_level)


def _perturbations(data: Any) -> Perturbations:
    """``[perturbations]`` table -> :class:`Perturbations` (every key optional)."""
    w = "scenario.perturbations"
    f = _Fields(data, w)
    dist = f.get("disturbance", "any", default=None)
    kind, amp, freq = "constant", (0.0, 0.0), 0.0
    if dist is not None:
        d = _Fields(dist, f"{w}.disturbance")
        kind = d.get("kind", "str", default="constant")
        if kind not in DISTURBANCES:
            raise ScenarioError(f"{w}.disturbance.kind: unknown kind {kind!r} (expected one of {DISTURBANCES})")
        amp = d.get("amplitude", "point", required=True)
        freq = d.get("frequency", "nonneg", default=0.0)
        if kind == "sinusoid" and freq <= 0:
            raise ScenarioError(f"{w}.disturbance.frequency: a sinusoid needs frequency > 0")
        if kind == "random" and min(amp) < 0:
            raise ScenarioError(f"{w}.disturbance.amplitude: standard deviations must be >= 0")
        d.done()
    fr = _Fields(f.get("friction", "any", default={}), f"{w}.friction")
    viscous, coulomb = fr.get("viscous", "nonneg", default=0.0), fr.get("coulomb", "nonneg", default=0.0)
    fr.done()
    mm = _Fields(f.get("mismatch", "any", default={}), f"{w}.mismatch")
    mismatch = tuple(mm.get(k, "positive", default=1.0) for k in ("m", "I", "b", "d", "r"))
    mm.done()
    nz = _Fields(f.get("noise", "any", default={}), f"{w}.noise")
    pose = nz.get("pose", "pose", default=(0.0, 0.0, 0.0))
    if min(pose) < 0:
        raise ScenarioError(f"{w}.noise.pose: standard deviations must be >= 0")
    speed = nz.get("speed", "nonneg", default=0.0)
    nz.done()
    seed = f.get("seed", "nonneg", default=0.0)
    if seed != int(seed):
        raise ScenarioError(f"{w}.seed: must be a whole number, got {seed}")
    out = Perturbations(kind, amp, freq, viscous, coulomb, mismatch, pose, speed,
                        f.get("torque_limit", "positive", default=None),
                        f.get("wheel_speed_limit", "positive", default=None), int(seed),
                        f.get("leader_delay", "nonneg", default=0.0))
    f.done()
    return out


def _check_names(followers: list[Follower]) -> None:
    names = ["leader"]
    for i, f in enumerate(followers):
        if f.name in names:
            raise ScenarioError(f"scenario.followers[{i}].name: duplicate robot name {f.name!r}")
        if f.parent not in names:
            raise ScenarioError(
                f"scenario.followers[{i}].parent: {f.parent!r} is not the leader or an earlier follower"
            )
        names.append(f.name)


#: follower gains used by :func:`formation` unless overridden (follower 1 of section 5.2.2)
DEFAULT_FLATNESS = {"rho0_x": 3.0, "rho1_x": 2.0, "rho0_y": 8.0, "rho1_y": 5.0}
DEFAULT_PID = {"kp_x": 5.028, "ki_x": 0.197, "kd_x": -0.217, "kp_y": 10.0, "ki_y": 0.2, "kd_y": 1.0}


def _expand_formation(data: Any, leader_start: tuple[float, float, float]) -> list[dict]:
    """``[formation]`` table -> follower tables (names follower1..N, starts in formation)."""
    from flatsim import formations as fm

    f = _Fields(data, "scenario.formation")
    n = f.get("n_followers", "number", required=True)
    if n != int(n) or n < 1:
        raise ScenarioError(f"scenario.formation.n_followers: must be a whole number >= 1, got {n}")
    n = int(n)
    shape = f.get("shape", "any", default="wedge")
    spacing = f.get("spacing", "positive", default=0.5)
    topology = f.get("topology", "any", default="leader")
    l_phi = f.get("l_phi", "any", default=None)
    flat = f.get("flatness", "any", default=DEFAULT_FLATNESS)
    pid = f.get("pid", "any", default=DEFAULT_PID)
    f.done()
    try:
        par = fm.parents(topology, n) if isinstance(topology, str) else [int(p) for p in topology]
        if len(par) != n:
            raise ValueError(f"topology: expected {n} parents, got {len(par)}")
        fm.check_parents(par)
        if l_phi is not None:
            lp = np.asarray(l_phi, dtype=float)
            if lp.shape != (n, 2):
                raise ValueError(f"l_phi: expected {n} pairs [l, phi], got shape {lp.shape}")
            offsets = fm.l_phi_to_offsets(lp, par)
        else:
            offsets = (fm.shape_offsets(shape, n, spacing) if isinstance(shape, str)
                       else np.asarray(shape, dtype=float))
            if offsets.shape != (n, 2):
                raise ValueError(f"shape: expected {n} body-frame offsets [forward, left], got shape {offsets.shape}")
            lp = fm.offsets_to_l_phi(offsets, par)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"scenario.formation.{exc}") from None
    starts = fm.world_poses(offsets, leader_start)
    names = ["leader", *[f"follower{i}" for i in range(1, n + 1)]]
    return [
        {"name": names[i], "l": float(lp[i - 1, 0]), "phi": float(lp[i - 1, 1]),
         "start": [float(v) for v in starts[i - 1]], "parent": names[par[i - 1]], "flatness": flat, "pid": pid}
        for i in range(1, n + 1)
    ]


def formation(
    n_followers: int,
    shape: str | list = "wedge",
    spacing: float = 0.5,
    topology: str | list = "leader",
    controller: str | list = "flatness",
    **overrides: Any,
) -> Scenario:
    """A scenario of ``n_followers`` in a formation behind the thesis leader.

    Parameters
    ----------
    n_followers : int
        Number of followers, named ``follower1`` ... ``followerN``.
    shape : {"line", "column", "wedge", "circle", "grid"} or array (n, 2)
        Named shape, or explicit body-frame offsets ``[forward, left]`` from the leader.
    spacing : float
        Distance between neighbours, m.
    topology : {"leader", "chain", "tree"} or list of int
        Which robot each follower references (0 = leader, k = follower k).
    controller : str or list of str
        Follower controller(s) to simulate.
    **overrides
        Top-level scenario fields (``duration``, ``dt``, ``record_dt``, ``name``, ``params``,
        ``leader``, ``control``, ``safety_radius``, ``plant``, ``perturbations``) or formation
        fields (``l_phi``, ``flatness``, ``pid``).

    Robots start at rest in formation around the leader's Table 4 start.
    """
    formation_keys = {"l_phi", "flatness", "pid"}
    top_keys = {"duration", "dt", "record_dt", "name", "params", "leader", "control", "safety_radius", "plant",
                "perturbations"}
    for key in overrides:
        if key not in formation_keys | top_keys:
            allowed = sorted(formation_keys | top_keys)
            raise ScenarioError(f"formation: unknown override {key!r} (expected one of {allowed})")
    base = tomllib.loads(resources.files(__name__).joinpath("thesis.toml").read_text())
    base.pop("followers")
    base["name"] = f"formation-{shape if isinstance(shape, str) else 'custom'}-{n_followers}"
    base["controllers"] = [controller] if isinstance(controller, str) else list(controller)
    base["formation"] = {"n_followers": n_followers, "shape": shape, "spacing": spacing, "topology": topology}
    for key, value in overrides.items():
        if key in formation_keys:
            base["formation"][key] = value
        else:
            base[key] = value
    return from_mapping(base, source="formation()")
