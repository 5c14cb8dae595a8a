"""Scenario files: TOML -> :class:`~flatsim.scenarios.types.Scenario`, validated field by field.

``load("thesis")`` loads a scenario shipped with the package; ``load("path/to.toml")`` a
user's file. Every problem raises :class:`ScenarioError` with one line naming the field
(:mod:`flatsim.schema`). Defaults are those of the dataclass fields.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

from flatsim import planning
from flatsim.params import RobotParams
from flatsim.planning import models as planning_models
from flatsim.scenarios.formation_table import expand_formation
from flatsim.scenarios.resources import check_resources, divides
from flatsim.scenarios.types import (
    CONTROLLERS,
    DEFAULT_DT,
    DISTURBANCES,
    FLATNESS_GAINS,
    FOLLOW_MODES,
    LEADER_CONTROLLERS,
    PID_GAINS,
    PLANTS,
    Follower,
    Leader,
    Perturbations,
    Scenario,
    ScenarioError,
    TorqueLevel,
)
from flatsim.schema import (
    MAX_MAGNITUDE,
    Table,
    check,
    check_name,
    check_params,
    default_of,
    is_number,
    name_from,
    parse_toml,
    read_toml,
    show,
)

PACKAGE = "flatsim.scenarios"


def available() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return sorted(p.name[:-5] for p in resources.files(PACKAGE).iterdir() if p.name.endswith(".toml"))


def shipped_mapping(name: str) -> dict[str, Any]:
    """The parsed TOML of the shipped scenario ``name`` (a fresh mapping, free to edit)."""
    if name not in available():
        raise ScenarioError(f"scenario: unknown scenario {name!r} (shipped: {', '.join(available())})")
    return parse_toml(resources.files(PACKAGE).joinpath(f"{name}.toml").read_text(encoding="utf-8"), name,
                      ScenarioError)


def load(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name, or a TOML file by path.

    A path must be a regular file of at most 1 MiB of UTF-8 TOML (:func:`flatsim.schema.read_toml`).

    Raises
    ------
    ScenarioError
        Unknown name, unreadable file, invalid TOML, or any invalid field.
    flatsim.schema.ResourceError
        The run would need more memory than the limit (:mod:`flatsim.scenarios.resources`).
    """
    data, source = _read(name_or_path)
    return from_mapping(data, source=source)


def _read(name_or_path: str | Path) -> tuple[dict[str, Any], str]:
    key = str(name_or_path)
    if key in available():
        return shipped_mapping(key), key
    path = Path(key)
    if path.suffix != ".toml" and not path.exists():
        raise ScenarioError(f"scenario: unknown scenario {show(key)} (shipped: {', '.join(available())}; "
                            "or a .toml path)")
    return read_toml(path, ScenarioError), str(path)


def _gains(t: Table, key: str, names: tuple[str, ...], required: bool) -> dict[str, float]:
    """A gains table (every name required) of ``t[key]``; ``{}`` when absent and not needed."""
    if key not in t:
        t.get(key, "any")
        if required:
            raise t.fail(key, f"required gains are missing ({', '.join(names)})")
        return {}
    g = t.table(key)
    out = {n: g.get(n, "number", required=True) for n in names}
    g.done()
    return out


def _leader(top: Table) -> Leader:
    t = top.table("leader", required=True)
    planner = t.choice("planner", planning.PLANNERS, "planner", default_of(Leader, "planner"))
    controller = t.choice("controller", LEADER_CONTROLLERS, "controller", default_of(Leader, "controller"))
    leader = Leader(
        start=t.get("start", "pose", required=True),
        goal=t.get("goal", "pose", required=True),
        planner=planner,
        controller=controller,
        flatness=_gains(t, "flatness", FLATNESS_GAINS, controller == "flatness"),
        plan_start=t.get("plan_start", "point", default_of(Leader, "plan_start")),
    )
    t.done()
    return leader


def _followers(top: Table, leader: Leader, controllers: tuple[str, ...]) -> tuple[Follower, ...]:
    raw = top.get("followers", "any", default=[])
    if "formation" in top:
        if raw:
            raise top.fail("formation", "give either [formation] or [[followers]], not both")
        raw = expand_formation(top.table("formation"), leader.start)
    top.get("formation", "any")
    if not isinstance(raw, list):
        raise top.fail("followers", "expected an array of tables ([[followers]])")
    needs_flat = "flatness" in controllers
    needs_pid = any(c.startswith("pid") for c in controllers)
    parent, follow = default_of(Follower, "parent"), default_of(Follower, "follow")  # once, not per follower
    known_models = planning_models.model_names()
    followers = []
    for i, item in enumerate(raw):
        t = Table(item, f"{top.where}.followers[{i}]", ScenarioError)
        robot_model = t.choice("model", known_models, "robot model", default_of(Follower, "model"))
        name = check_name(t.get("name", "any", default=f"follower{i + 1}"), f"{t.where}.name", ScenarioError)
        followers.append(Follower(
            name=name,
            l=t.get("l", "positive", required=True),
            phi=t.get("phi", "number", required=True),
            start=t.get("start", "pose", required=True),
            parent=check_name(t.get("parent", "any", default=parent), f"{t.where}.parent", ScenarioError),
            flatness=_gains(t, "flatness", FLATNESS_GAINS, needs_flat and robot_model == "diffdrive"),
            pid=_gains(t, "pid", PID_GAINS, needs_pid),
            follow=t.choice("follow", FOLLOW_MODES, "follow mode", follow),
            model=robot_model,
            poles=_poles(t, robot_model),
            params=model_params(t.get("params", "any", default={}), robot_model,
                                f"{top.where}.followers.{name}.params"),
        ))
        t.done()
    _check_names(followers)
    return tuple(followers)


def _poles(t: Table, robot_model: str) -> tuple[float, ...]:
    """``poles`` of a mixed-team follower: negative numbers, one per order of its relative degree."""
    raw = t.get("poles", "any", default=[])
    if not isinstance(raw, list) or not all(isinstance(p, int | float) and not isinstance(p, bool)
                                            and math.isfinite(p) and p < 0 for p in raw):
        raise t.fail("poles", f"expected a list of negative numbers, got {raw!r}")
    if raw and robot_model != "diffdrive":
        r = planning_models.resolve(robot_model).relative_degree
        if len(raw) != r:
            raise t.fail("poles", f"model {robot_model!r} has relative degree {r}: give {r} poles, got {len(raw)}")
    return tuple(float(p) for p in raw)


def model_params(raw: Any, robot_model: str, where: str) -> dict[str, float]:
    """A robot model's parameters (``params = { L = 0.3 }``): keys of ``param_names``, positive numbers.

    ``where`` names the table in messages (``scenario.followers.car1.params``); the
    differential drive has none here (its Table 3 parameters are the scenario's ``[params]``).
    """
    if raw == {}:
        return {}
    names = planning_models.resolve(robot_model).param_names
    what = f"model {robot_model!r}" + ("; Table 3's are the scenario's [params]" if robot_model == "diffdrive" else "")
    return check_params(raw, names, where, what, ScenarioError)


def _check_names(followers: list[Follower]) -> None:
    """Unique robot names, each parent the leader or an earlier follower (a set: O(n))."""
    names = {"leader"}
    for i, f in enumerate(followers):
        if f.name in names:
            raise ScenarioError(f"scenario.followers[{i}].name: duplicate robot name {f.name!r}")
        if f.parent not in names:
            raise ScenarioError(
                f"scenario.followers[{i}].parent: {f.parent!r} is not the leader or an earlier follower"
            )
        names.add(f.name)


def _count_followers(top: Table) -> int:
    """How many followers the scenario will have, read before any is built (for the resource check)."""
    if "formation" in top:
        f = Table(top.data["formation"], f"{top.where}.formation", ScenarioError)
        return int(f.get("n_followers", "count", required=True))
    raw = top.data.get("followers", [])
    return len(raw) if isinstance(raw, list) else 0


def from_mapping(data: dict[str, Any], source: str = "<mapping>") -> Scenario:
    """Validate a scenario mapping (the parsed TOML) into a :class:`Scenario`."""
    top = Table(data, "scenario", ScenarioError)
    name = check_name(top.get("name", "any", default=name_from(source)), "scenario.name", ScenarioError)
    duration = top.get("duration", "positive", required=True)
    dt = top.get("dt", "positive", default=DEFAULT_DT)
    if dt > duration:
        raise top.fail("dt", f"must not exceed duration ({duration}), got {dt}")
    if not divides(duration, dt):
        raise top.fail("dt", f"must divide duration ({duration}) into whole steps, got {dt} "
                             f"({duration / dt:.6g} steps)")
    record_dt = top.get("record_dt", "positive", default=default_of(Scenario, "record_dt"))
    if record_dt is not None:
        if record_dt > duration:
            raise top.fail("record_dt", f"must not exceed duration ({duration}), got {record_dt}")
        if record_dt < dt or not divides(record_dt, dt):
            raise top.fail("record_dt", f"must be a whole multiple of dt ({dt}), got {record_dt}")
    max_memory_gb = top.get("max_memory_gb", "positive", default=default_of(Scenario, "max_memory_gb"))
    safety_radius = top.get("safety_radius", "positive", default=default_of(Scenario, "safety_radius"))
    controllers = top.get("controllers", "strlist", default=CONTROLLERS)
    for i, c in enumerate(controllers):
        if c not in CONTROLLERS:
            raise ScenarioError(f"scenario.controllers[{i}]: unknown controller {c!r} (expected one of {CONTROLLERS})")
    if len(set(controllers)) != len(controllers):
        raise top.fail("controllers", "each controller may appear once")
    pf = top.table("params")
    for key, value in pf.data.items():
        check(value, "number", f"scenario.params.{key}", ScenarioError)
    try:
        params = RobotParams.from_mapping(pf.data, where="scenario.params")
    except ValueError as exc:
        raise ScenarioError(str(exc).replace("RobotParams.", "scenario.params.")) from None
    leader = _leader(top)

    cf = top.table("control")
    epsilon = cf.get("epsilon", "positive", default=default_of(Scenario, "epsilon"))
    pid_filter = cf.get("pid_filter", "positive", default=default_of(Scenario, "pid_filter"))
    k_v, k_omega = default_of(Scenario, "inner_gains")
    inner_gains = (cf.get("inner_k_v", "positive", default=k_v), cf.get("inner_k_omega", "positive", default=k_omega))
    cf.done()
    plant = top.choice("plant", PLANTS, "plant", default_of(Scenario, "plant"))
    perturbations = _perturbations(top.table("perturbations"))
    if perturbations.torque_level and plant != "torque":
        raise top.fail("perturbations", 'torque-level perturbations need plant = "torque"')

    torque_level = torque_level_from(top.get("torque_level", "any"), error=ScenarioError)
    if torque_level is not None:
        if torque_level.dt > duration:
            raise ScenarioError(f"scenario.torque_level.dt: must not exceed duration ({duration}), "
                                f"got {torque_level.dt}")
        if not divides(duration, torque_level.dt):
            raise ScenarioError(f"scenario.torque_level.dt: must divide duration ({duration}) into whole steps, "
                                f"got {torque_level.dt}")
    record_every = 1 if record_dt is None else max(1, round(record_dt / dt))
    check_resources(duration, dt, record_every, _count_followers(top), len(controllers), "open_loop" in controllers,
                    perturbations.leader_delay > 0, None if torque_level is None else torque_level.dt,
                    max_memory_gb)
    followers = _followers(top, leader, controllers)
    top.done()
    return Scenario(name, duration, dt, tuple(controllers), params, leader, followers,
                    epsilon, pid_filter, source, record_dt, safety_radius, plant, perturbations, inner_gains,
                    torque_level, max_memory_gb)


def _perturbations(f: Table) -> Perturbations:
    """``[perturbations]`` table -> :class:`Perturbations` (every key optional)."""
    def d(name: str) -> Any:
        return default_of(Perturbations, name)

    kind, amp, freq = d("disturbance_kind"), d("disturbance"), d("frequency")
    if "disturbance" in f:
        dt = f.table("disturbance")
        kind = dt.choice("kind", DISTURBANCES, "kind", kind)
        amp = dt.get("amplitude", "point", required=True)
        freq = dt.get("frequency", "nonneg", default=freq)
        if kind == "sinusoid" and freq <= 0:
            raise dt.fail("frequency", "a sinusoid needs frequency > 0")
        if kind == "random" and min(amp) < 0:
            raise dt.fail("amplitude", "standard deviations must be >= 0")
        dt.done()
    f.get("disturbance", "any")
    fr = f.table("friction")
    viscous, coulomb = fr.get("viscous", "nonneg", default=d("viscous")), fr.get("coulomb", "nonneg", d("coulomb"))
    fr.done()
    mm = f.table("mismatch")
    mismatch = tuple(mm.get(k, "positive", default=v) for k, v in zip(("m", "I", "b", "d", "r"), d("mismatch"),
                                                                          strict=True))
    mm.done()
    nz = f.table("noise")
    pose = nz.get("pose", "pose", default=d("noise_pose"))
    if min(pose) < 0:
        raise nz.fail("pose", "standard deviations must be >= 0")
    speed = nz.get("speed", "nonneg", default=d("noise_speed"))
    nz.done()
    out = Perturbations(kind, amp, freq, viscous, coulomb, mismatch, pose, speed,
                        f.get("torque_limit", "positive", default=d("torque_limit")),
                        f.get("wheel_speed_limit", "positive", default=d("wheel_speed_limit")),
                        f.get("seed", "int", default=d("seed")),
                        f.get("leader_delay", "nonneg", default=d("leader_delay")))
    f.done()
    return out


def torque_level_from(data: Any, where: str = "scenario.torque_level",
                      error: type[Exception] = ScenarioError) -> TorqueLevel | None:
    """Validate a ``[torque_level]`` mapping into a :class:`TorqueLevel` (``None``: absent).

    Raises ``error`` naming the field, e.g. ``scenario.torque_level.poles``.
    """
    # imported here: torque_control sits above the scenario layer (control, backend, planning)
    from flatsim.torque_control import SATURATION_MODES

    if data is None:
        return None
    t = Table(data, where, error)

    def d(name: str) -> Any:
        return default_of(TorqueLevel, name)

    poles = t.get("poles", "any", default=list(d("poles")))
    if not (isinstance(poles, list) and len(poles) == 3
            and all(is_number(p) and math.isfinite(p) and -MAX_MAGNITUDE <= p < 0 for p in poles)):
        raise t.fail("poles", f"expected 3 negative real poles of magnitude <= {MAX_MAGNITUDE:.3g}, got {show(poles)}")
    out = TorqueLevel(
        poles=tuple(float(p) for p in poles),  # type: ignore[arg-type]  # three, checked above
        epsilon=t.get("epsilon", "nonneg", default=d("epsilon")),
        dt=t.get("dt", "positive", default=d("dt")),
        torque_limit=t.get("torque_limit", "positive", default=d("torque_limit")),
        saturation=t.choice("saturation", SATURATION_MODES, "saturation mode", d("saturation")),
        k_omega=t.get("k_omega", "positive", default=d("k_omega")),
    )
    t.done()
    return out
