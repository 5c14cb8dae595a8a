"""Sweeps: one scenario run many times with parameters varied, on one or many machines.

A sweep file (TOML) names a base scenario, the controllers to compare, overrides applied
to every run, and *studies*: each varies one or more dotted keys of the scenario mapping
(the parsed scenario TOML, e.g. ``control.epsilon``, ``followers[*].pid.kp_x``,
``perturbations.disturbance.amplitude``) over a grid, or over seeded random draws::

    name = "smoke"
    scenario = "thesis"                  # shipped scenario, or a path relative to this file
    controllers = ["pid", "flatness"]    # simulated side by side in every run
    seed = 1                             # root of every draw and of every run's seed
    chunk_size = 2                       # runs per chunk (the unit of work and of resume)

    [base]                               # dotted keys set for every run
    duration = 1.5

    [[studies]]
    name = "epsilon"
    set = { "control.pid_filter" = 80.0 }          # fixed for this study
    [[studies.vary]]
    key = "control.epsilon"
    values = [0.01, 0.02]                          # grid; or range = [lo, hi] with draws = N

One run is one :func:`flatsim.simulate.run` of the scenario so built, with every compared
controller as a copy of the team inside that one vectorised simulation. Runs are grouped
into chunks; a chunk runs in process, on local worker processes (``workers``) or as one
task on a ``dask.distributed`` cluster, and is written to ``OUT/chunks/`` when done, so a
sweep that was interrupted resumes without redoing finished chunks. Results are the same
for the same seeds whatever the backend: every value and seed is fixed when the sweep is
expanded, before anything runs.

A run that raises, or whose state goes non-finite or beyond ``diverged_above``, is
recorded (``status`` ``failed`` or ``diverged`` with its ``reason``) and the sweep goes on.

Outputs in ``OUT``: ``results.csv`` and ``results.parquet`` (one row per run, controller
and robot: parameters and metrics), ``figures/STUDY.png`` (metric against the varied
parameter per controller, with spread), ``SUMMARY.md`` and ``sweep.json`` (timings).

Metric columns (:data:`METRICS`; m, s, N m): per robot ``position_error_*`` (against the
reference its controller tracked), ``shape_error_*`` (followers: distance from where its
``(l, phi)`` puts it about its leader's true pose, see :func:`shape_error`),
``distance_error_*`` and ``bearing_error_*`` (eq 27), ``torque_peak`` and
``saturated_time`` (torque plant); per team and controller, repeated on each robot's row,
``formation_error_*`` (the followers' largest ``position_error``),
``formation_shape_error_*`` (their largest ``shape_error``) and ``min_distance``.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import io
import itertools
import json
import math
import re
import shutil
import sys
import time
import tomllib
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from flatsim.io import write_atomic, write_json, write_text

#: version of the chunk files; a change makes earlier chunks stale
FORMAT = 1
OPS = ("set", "scale")
DISTRIBUTIONS = ("uniform", "loguniform")
BACKENDS = ("casadi", "numpy")
#: metric columns of the table, in order
METRICS = (
    "position_error_max", "position_error_rms", "position_error_final",
    "distance_error_absmax", "distance_error_final", "bearing_error_absmax", "bearing_error_final",
    "shape_error_max", "shape_error_final",
    "formation_error_max", "formation_error_rms", "formation_error_final",
    "formation_shape_error_max", "formation_shape_error_final", "min_distance",
    "torque_peak", "saturated_time",
)
#: identifying columns before the parameters, and between parameters and metrics
ID_COLUMNS = ("sweep", "study", "run", "repeat", "seed")
ROW_COLUMNS = ("controller", "robot", "status", "reason")


class SweepError(ValueError):
    """A sweep file is malformed, or cannot be run; the message names the field."""


# --------------------------------------------------------------------------- the sweep file


@dataclass(frozen=True)
class Vary:
    """One varied parameter of a study.

    ``op = "set"`` sets every key to ``value`` (times ``unit`` when given, for vector keys);
    ``op = "scale"`` multiplies the base value of each key by ``value ** exponent``.
    Grid values come from ``values``; random draws from ``values`` (a choice) or from
    ``low .. high`` (``uniform`` or ``loguniform``).
    """

    name: str
    keys: tuple[str, ...]
    op: str = "set"
    exponents: tuple[float, ...] = (1.0,)
    unit: tuple[float, ...] | None = None
    values: tuple[Any, ...] | None = None
    low: float | None = None
    high: float | None = None
    distribution: str = "uniform"
    nominal: float = 0.0
    label: str = ""


@dataclass(frozen=True)
class Criterion:
    """``metric`` (worst follower) must stay at or below ``threshold``."""

    metric: str
    threshold: float
    label: str = ""


@dataclass(frozen=True)
class Study:
    """Points to run: the grid of its ``vary`` values, or ``draws`` random draws, each
    ``repeats`` times with its own seed (written to ``seed_keys``)."""

    name: str
    vary: tuple[Vary, ...]
    set: dict = field(default_factory=dict)
    draws: int | None = None
    repeats: int = 1
    seed_keys: tuple[str, ...] = ()
    about: str = ""
    criteria: tuple[Criterion, ...] = ()
    metrics: tuple[str, ...] = ()


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file (see the module docstring)."""

    name: str
    source: str
    scenario: str
    scenario_mapping: dict
    studies: tuple[Study, ...]
    controllers: tuple[str, ...] | None = None
    base: dict = field(default_factory=dict)
    seed: int = 0
    chunk_size: int = 4
    backend: str = "casadi"
    diverged_above: float = 10.0
    title: str = ""
    intro: str = ""
    metric: str = "formation_error_max"
    criteria: tuple[Criterion, ...] = ()


class _Table:
    """Typed access to one TOML table; unknown keys are errors naming the field."""

    def __init__(self, data: Any, where: str):
        if not isinstance(data, dict):
            raise SweepError(f"{where}: expected a table, got {_show(data)}")
        self.data, self.where, self.used = data, where, set()

    def get(self, key: str, kind: str, default: Any = None, required: bool = False) -> Any:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise SweepError(f"{self.where}.{key}: required field is missing")
            return default
        return check(self.data[key], kind, f"{self.where}.{key}")

    def done(self) -> None:
        for key in self.data:
            if key not in self.used:
                raise SweepError(f"{self.where}.{key}: unknown key (expected one of {sorted(self.used)})")


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check(value: Any, kind: str, where: str) -> Any:
    """``value`` checked as ``kind``; raises :class:`SweepError` naming ``where``.

    Kinds: ``str``, ``number``, ``positive``, ``int`` (whole, >= 0), ``count`` (whole, >= 1),
    ``table``, ``strlist`` (non-empty), ``numlist`` (non-empty), ``scalars`` (non-empty
    list of numbers or strings), ``any``.
    """
    if kind == "any":
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise SweepError(f"{where}: expected a string, got {_show(value)}")
        return value
    if kind == "table":
        if not isinstance(value, dict):
            raise SweepError(f"{where}: expected a table, got {_show(value)}")
        return value
    if kind in ("number", "positive", "int", "count"):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SweepError(f"{where}: expected a finite number, got {_show(value)}")
        if kind == "positive" and value <= 0:
            raise SweepError(f"{where}: must be > 0, got {_show(value)}")
        if kind in ("int", "count"):
            if value != int(value) or value < (1 if kind == "count" else 0):
                least = 1 if kind == "count" else 0
                raise SweepError(f"{where}: expected a whole number >= {least}, got {_show(value)}")
            return int(value)
        return float(value)
    if kind in ("strlist", "numlist", "scalars"):
        if not isinstance(value, list) or not value:
            raise SweepError(f"{where}: expected a non-empty list, got {_show(value)}")
        item = {"strlist": "str", "numlist": "number"}.get(kind)
        if item:
            return tuple(check(v, item, f"{where}[{i}]") for i, v in enumerate(value))
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, (int, float, str)) or (
                    isinstance(v, float) and not math.isfinite(v)):
                raise SweepError(f"{where}[{i}]: expected a number or a string, got {_show(v)}")
        return tuple(float(v) if isinstance(v, int) else v for v in value)
    raise AssertionError(kind)


def _criteria(data: Any, where: str) -> tuple[Criterion, ...]:
    if data is None:
        return ()
    if not isinstance(data, list):
        raise SweepError(f"{where}: expected a list of tables {{metric, threshold}}, got {_show(data)}")
    out = []
    for i, item in enumerate(data):
        t = _Table(item, f"{where}[{i}]")
        metric = t.get("metric", "str", required=True)
        if metric not in METRICS:
            raise SweepError(f"{where}[{i}].metric: unknown metric {metric!r} (expected one of {METRICS})")
        out.append(Criterion(metric, t.get("threshold", "number", required=True), t.get("label", "str", "")))
        t.done()
    return tuple(out)


def _vary(data: Any, where: str, random: bool) -> Vary:
    t = _Table(data, where)
    key = t.get("key", "any", required=True)
    keys = (check(key, "str", f"{where}.key"),) if not isinstance(key, list) else check(key, "strlist", f"{where}.key")
    for i, k in enumerate(keys):
        parse_key(k, f"{where}.key" + (f"[{i}]" if isinstance(key, list) else ""))
    op = t.get("op", "str", "set")
    if op not in OPS:
        raise SweepError(f"{where}.op: unknown op {op!r} (expected one of {OPS})")
    exponent = t.get("exponent", "any", 1.0)
    exponents = check(exponent, "numlist", f"{where}.exponent") if isinstance(exponent, list) else \
        (check(exponent, "number", f"{where}.exponent"),) * len(keys)
    if len(exponents) != len(keys):
        raise SweepError(f"{where}.exponent: expected one exponent per key ({len(keys)}), got {len(exponents)}")
    if op == "set" and "exponent" in t.data:
        raise SweepError(f'{where}.exponent: only with op = "scale"')
    unit = t.get("unit", "numlist", None)
    if unit is not None and op != "set":
        raise SweepError(f'{where}.unit: only with op = "set"')
    values = t.get("values", "scalars", None)
    rng = t.get("range", "numlist", None)
    distribution = t.get("distribution", "str", "uniform")
    if distribution not in DISTRIBUTIONS:
        raise SweepError(f"{where}.distribution: unknown distribution {distribution!r} "
                         f"(expected one of {DISTRIBUTIONS})")
    low = high = None
    if rng is not None:
        if not random:
            raise SweepError(f"{where}.range: a range needs random draws (set draws = N in the study); "
                             "a grid takes values = [...]")
        if values is not None:
            raise SweepError(f"{where}: give either values or range, not both")
        if len(rng) != 2 or not rng[0] < rng[1]:
            raise SweepError(f"{where}.range: expected [low, high] with low < high, got {list(rng)}")
        low, high = rng
        if distribution == "loguniform" and low <= 0:
            raise SweepError(f"{where}.range: loguniform needs low > 0, got {low}")
    elif values is None:
        raise SweepError(f"{where}: give values = [...]" + (" or range = [low, high]" if random else ""))
    if values is not None and (op == "scale" or unit is not None) and any(isinstance(v, str) for v in values):
        raise SweepError(f"{where}.values: {op} with {'unit' if unit else 'scale'} needs numbers")
    name = t.get("name", "str", keys[0])
    nominal = t.get("nominal", "number", 1.0 if op == "scale" else 0.0)
    label = t.get("label", "str", name)
    t.done()
    return Vary(name, keys, op, tuple(exponents), unit, values, low, high, distribution, nominal, label)


def _study(data: Any, where: str, default_criteria: tuple[Criterion, ...]) -> Study:
    t = _Table(data, where)
    name = t.get("name", "str", required=True)
    if not re.fullmatch(r"[A-Za-z0-9_-]+", name):
        raise SweepError(f"{where}.name: use letters, digits, '-' and '_' only, got {name!r}")
    draws = t.get("draws", "count", None)
    raw = t.get("vary", "any", required=True)
    if not isinstance(raw, list) or not raw:
        raise SweepError(f"{where}.vary: expected a non-empty array of tables ([[studies.vary]])")
    vary = tuple(_vary(v, f"{where}.vary[{i}]", draws is not None) for i, v in enumerate(raw))
    names = [v.name for v in vary]
    if len(set(names)) != len(names):
        raise SweepError(f"{where}.vary: parameter names must differ, got {names}")
    seed_keys = t.get("seed_keys", "strlist", ())
    for i, k in enumerate(seed_keys):
        parse_key(k, f"{where}.seed_keys[{i}]")
    criteria = _criteria(t.get("criteria", "any"), f"{where}.criteria") or default_criteria
    metrics = t.get("metrics", "strlist", ())
    for i, metric in enumerate(metrics):
        if metric not in METRICS:
            raise SweepError(f"{where}.metrics[{i}]: unknown metric {metric!r} (expected one of {METRICS})")
    study = Study(name, vary, t.get("set", "table", {}), draws, t.get("repeats", "count", 1), tuple(seed_keys),
                  t.get("about", "str", ""), criteria, tuple(metrics))
    t.done()
    return study


def load(name_or_path: str | Path) -> Sweep:
    """Load a shipped sweep by name (``flatsim/sweeps/NAME.toml``), or a sweep file by path.

    Raises
    ------
    SweepError
        Unknown name, unreadable file, invalid TOML, or any invalid field (one line).
    """
    key = str(name_or_path)
    shipped = resources.files("flatsim").joinpath("sweeps", f"{key}.toml")
    if "/" not in key and not key.endswith(".toml") and shipped.is_file():
        text, source, folder = shipped.read_text(), key, None
    else:
        path = Path(key)
        if not path.is_file():
            raise SweepError(f"sweep: no sweep file {key!r} (shipped: {', '.join(available())}; or a .toml path)")
        text, source, folder = path.read_text(), str(path), path.parent
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{source}: invalid TOML: {exc}") from None
    return from_mapping(data, source=source, folder=folder)


def available() -> list[str]:
    """Names of the sweeps shipped with the package."""
    folder = resources.files("flatsim").joinpath("sweeps")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")) if folder.is_dir() else []


def _scenario_mapping(name: str, folder: Path | None) -> tuple[dict, str]:
    from flatsim import scenarios

    if name in scenarios.available():
        text = resources.files("flatsim.scenarios").joinpath(f"{name}.toml").read_text()
        where = name
    else:
        path = Path(name) if folder is None or Path(name).is_absolute() else folder / name
        if not path.is_file():
            raise SweepError(f"sweep.scenario: no scenario {name!r} (shipped: {', '.join(scenarios.available())}; "
                             "or a .toml path relative to the sweep file)")
        text, where = path.read_text(), str(path)
    try:
        return tomllib.loads(text), where
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"sweep.scenario: {where}: invalid TOML: {exc}") from None


def from_mapping(data: dict, source: str = "<mapping>", folder: Path | None = None) -> Sweep:
    """Validate a sweep mapping (the parsed TOML) into a :class:`Sweep`.

    The first run of every study is also validated as a scenario here, so that a wrong
    key fails now; :func:`expand` validates every run.
    """
    top = _Table(data, "sweep")
    name = top.get("name", "str", Path(source).stem)
    scenario = top.get("scenario", "str", required=True)
    mapping, _ = _scenario_mapping(scenario, folder)
    controllers = top.get("controllers", "strlist", None)
    report = _Table(top.get("report", "table", {}), "sweep.report")
    metric = report.get("metric", "str", "formation_error_max")
    if metric not in METRICS:
        raise SweepError(f"sweep.report.metric: unknown metric {metric!r} (expected one of {METRICS})")
    criteria = _criteria(report.get("criteria", "any"), "sweep.report.criteria")
    title, intro = report.get("title", "str", ""), report.get("intro", "str", "")
    report.done()
    raw = top.get("studies", "any", required=True)
    if not isinstance(raw, list) or not raw:
        raise SweepError("sweep.studies: expected a non-empty array of tables ([[studies]])")
    studies = tuple(_study(s, f"sweep.studies[{i}]", criteria) for i, s in enumerate(raw))
    names = [s.name for s in studies]
    if len(set(names)) != len(names):
        raise SweepError(f"sweep.studies: study names must differ, got {names}")
    backend = top.get("backend", "str", "casadi")
    if backend not in BACKENDS:
        raise SweepError(f"sweep.backend: unknown backend {backend!r} (expected one of {BACKENDS})")
    sweep = Sweep(
        name=name, source=source, scenario=scenario, scenario_mapping=mapping, studies=studies,
        controllers=controllers, base=top.get("base", "table", {}), seed=top.get("seed", "int", 0),
        chunk_size=top.get("chunk_size", "count", 4), backend=backend,
        diverged_above=top.get("diverged_above", "positive", 10.0), title=title or f"Sweep {name}",
        intro=intro, metric=metric, criteria=criteria,
    )
    top.done()
    for i, study in enumerate(studies):
        run = next(_study_runs(sweep, i, study, 0))
        validate_run(run, f"sweep.studies[{i}]")
    return sweep


# --------------------------------------------------------------------------- dotted keys

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*|\*)((?:\[(?:\d+|\*)\])*)")


def parse_key(key: str, where: str = "key") -> tuple[str | int, ...]:
    """``"followers[*].pid.kp_x"`` -> ``("followers", "*", "pid", "kp_x")``.

    Segments are names or ``*`` (every key of a table) separated by dots, each followed by
    any number of ``[i]`` (list index) or ``[*]`` (every element).
    """
    path: list[str | int] = []
    for part in key.split("."):
        m = _SEGMENT.fullmatch(part)
        if not m:
            raise SweepError(f"{where}: malformed key {key!r} (expected e.g. 'control.epsilon' or "
                             "'followers[0].pid.kp_x')")
        path.append(m.group(1))
        path.extend("*" if i == "*" else int(i) for i in re.findall(r"\[(\d+|\*)\]", m.group(2)))
    return tuple(path)


def _targets(mapping: Any, path: tuple, create: bool, key: str) -> list[tuple[Any, Any]]:
    """Every ``(container, key)`` that ``path`` names in ``mapping``; creates missing tables
    on the way when ``create`` (the last segment may be missing)."""
    here = [mapping]
    for depth, seg in enumerate(path):
        last = depth == len(path) - 1
        out = []
        for node in here:
            if seg == "*":
                if isinstance(node, dict):
                    out.extend((node, k) for k in node)
                elif isinstance(node, list):
                    out.extend((node, i) for i in range(len(node)))
                else:
                    raise SweepError(f"{key}: '*' needs a table or a list, found {_show(node)}")
            elif isinstance(seg, int):
                if not isinstance(node, list):
                    raise SweepError(f"{key}: [{seg}] needs a list, found {_show(node)}")
                if seg >= len(node):
                    raise SweepError(f"{key}: index [{seg}] out of range (the list has {len(node)} items)")
                out.append((node, seg))
            else:
                if not isinstance(node, dict):
                    raise SweepError(f"{key}: {seg!r} needs a table, found {_show(node)}")
                if seg not in node:
                    if not create:
                        raise SweepError(f"{key}: no key {seg!r} in the scenario (it has {sorted(node)})")
                    if not last:
                        node[seg] = {}
                out.append((node, seg))
        if not out:
            raise SweepError(f"{key}: matches nothing in the scenario")
        here = [c[k] for c, k in out] if not last else here
        if last:
            return out
    raise AssertionError(path)


def set_key(mapping: dict, key: str, value: Any) -> None:
    """Set ``key`` (dotted, wildcards allowed) to ``value``; a table value merges into an
    existing table, key by key (its keys may be dotted too)."""
    for container, k in _targets(mapping, parse_key(key, key), create=True, key=key):
        current = container[k] if (isinstance(container, list) or k in container) else None
        if isinstance(value, dict) and isinstance(current, dict):
            for sub, v in value.items():
                set_key(current, sub, v)
        else:
            container[k] = copy.deepcopy(value)


def scale_key(mapping: dict, key: str, factor: float) -> None:
    """Multiply the number (or every number of the list) at ``key`` by ``factor``."""
    for container, k in _targets(mapping, parse_key(key, key), create=False, key=key):
        value = container[k]
        if isinstance(value, list) and all(_is_number(v) for v in value):
            container[k] = [v * factor for v in value]
        elif _is_number(value):
            container[k] = value * factor
        else:
            raise SweepError(f"{key}: scale needs a number or a list of numbers, found {_show(value)}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def apply(mapping: dict, overrides: dict, where: str) -> None:
    """Apply an override table (dotted keys or nested tables) to ``mapping``, in place."""
    for key, value in overrides.items():
        try:
            set_key(mapping, key, value)
        except SweepError as exc:
            raise SweepError(f"{where}.{exc}") from None


def apply_vary(mapping: dict, vary: Vary, value: Any, where: str) -> None:
    """Apply one varied parameter at ``value`` to ``mapping``, in place."""
    try:
        for key, exponent in zip(vary.keys, vary.exponents, strict=True):
            if vary.op == "scale":
                scale_key(mapping, key, float(value) ** exponent)
            elif vary.unit is not None:
                set_key(mapping, key, [float(value) * u for u in vary.unit])
            else:
                set_key(mapping, key, value)
    except SweepError as exc:
        raise SweepError(f"{where}.key: {exc}") from None


# --------------------------------------------------------------------------- expansion


@dataclass
class Run:
    """One simulation of a sweep: its point, seed and complete scenario mapping."""

    run: int
    study: str
    point: dict
    repeat: int
    seed: int
    mapping: dict


def run_seed(root: int, study: int, point: int, repeat: int) -> int:
    """The seed of one run: independent streams per (root, study, point, repeat)."""
    return int(np.random.SeedSequence([root, study, point, repeat]).generate_state(1)[0])


def grid_points(study: Study) -> list[dict]:
    """Cartesian product of the study's values, first parameter outermost."""
    names = [v.name for v in study.vary]
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(v.values for v in study.vary))]


def random_points(study: Study, root: int, index: int) -> list[dict]:
    """``study.draws`` seeded draws: a choice from ``values``, else uniform/log-uniform."""
    rng = np.random.default_rng([root, index, 0x5EED])
    points = []
    for _ in range(study.draws or 0):
        point = {}
        for v in study.vary:
            if v.values is not None:
                point[v.name] = v.values[int(rng.integers(len(v.values)))]
            elif v.distribution == "loguniform":
                point[v.name] = float(np.exp(rng.uniform(math.log(v.low), math.log(v.high))))
            else:
                point[v.name] = float(rng.uniform(v.low, v.high))
        points.append(point)
    return points


def _study_runs(sweep: Sweep, index: int, study: Study, first: int) -> Iterator[Run]:
    points = grid_points(study) if study.draws is None else random_points(study, sweep.seed, index)
    where = f"sweep.studies[{index}]"
    for p, point in enumerate(points):
        for rep in range(study.repeats):
            seed = run_seed(sweep.seed, index, p, rep)
            mapping = copy.deepcopy(sweep.scenario_mapping)
            if sweep.controllers is not None:
                mapping["controllers"] = list(sweep.controllers)
            apply(mapping, sweep.base, "sweep.base")
            apply(mapping, study.set, f"{where}.set")
            for i, v in enumerate(study.vary):
                apply_vary(mapping, v, point[v.name], f"{where}.vary[{i}]")
            for i, key in enumerate(study.seed_keys):
                try:
                    set_key(mapping, key, seed)
                except SweepError as exc:
                    raise SweepError(f"{where}.seed_keys[{i}]: {exc}") from None
            yield Run(first, study.name, point, rep, seed, mapping)
            first += 1


def validate_run(run: Run, where: str):
    """The run's scenario, or :class:`SweepError` naming the study, the point and the field."""
    from flatsim.scenarios import ScenarioError, from_mapping

    try:
        return from_mapping(copy.deepcopy(run.mapping), source=f"{run.study}:{run.run}")
    except ScenarioError as exc:
        point = ", ".join(f"{k}={v}" for k, v in run.point.items())
        raise SweepError(f"{where} (run {run.run}: {point}): {exc}") from None


def expand(sweep: Sweep) -> list[Run]:
    """Every run of the sweep, numbered, each validated as a scenario."""
    runs: list[Run] = []
    for i, study in enumerate(sweep.studies):
        for run in _study_runs(sweep, i, study, len(runs)):
            validate_run(run, f"sweep.studies[{i}]")
            runs.append(run)
    return runs


@dataclass(frozen=True)
class Chunk:
    """Runs executed together; ``fingerprint`` identifies its content for resume."""

    index: int
    runs: tuple[dict, ...]
    fingerprint: str


def chunks(sweep: Sweep, runs: list[Run], chunk_size: int | None = None) -> list[Chunk]:
    """Consecutive runs in chunks of ``chunk_size`` (default: the sweep's)."""
    size = chunk_size or sweep.chunk_size
    out = []
    for i in range(0, len(runs), size):
        specs = tuple(asdict(r) for r in runs[i : i + size])
        text = json.dumps({"format": FORMAT, "backend": sweep.backend, "diverged_above": sweep.diverged_above,
                           "sweep": sweep.name, "runs": specs}, sort_keys=True)
        out.append(Chunk(len(out), specs, hashlib.sha256(text.encode()).hexdigest()))
    return out


# --------------------------------------------------------------------------- running


def _finite(value: Any) -> Any:
    """JSON-safe: non-finite floats become None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _torque_columns(metrics: dict) -> dict:
    """Peak commanded wheel torque and time at the torque limit (torque plant; else None)."""
    tq = metrics.get("torque")
    if not tq:
        return {"torque_peak": None, "saturated_time": None}
    return {"torque_peak": tq["max_abs"], "saturated_time": tq["saturated_time"]}


def _status(result, controller: str, diverged_above: float) -> tuple[str, str | None]:
    for robot, st in result.states[controller].items():
        bad = ~np.isfinite(st).all(axis=-1)
        if bad.any():
            return "diverged", f"non-finite state of {robot} from t = {result.time[int(np.argmax(bad))]:.4g} s"
    for robot, m in result.metrics["controllers"][controller].items():
        err = m["position_error"]["max"]
        if err > diverged_above:
            return "diverged", f"position error of {robot} reached {err:.4g} m (> diverged_above = {diverged_above} m)"
    return "ok", None


def shape_error(result, controller: str, robot: str) -> np.ndarray:
    """Distance ``(n_t,)`` of a follower from where its ``(l, phi)`` puts it about its
    leader's *true* pose (eq 27 on the simulated states, as Table 6 measures).

    Unlike ``position_error`` (against the reference the follower's controller built from
    what it received), this sees a delayed or noisy leader state: with ``(l_m, phi_m)``
    measured and ``(l, phi)`` wanted, both polar coordinates about the leader,
    ``|p - p*| = sqrt(l_m^2 + l^2 - 2 l l_m cos(phi_m - phi))``.
    """
    from flatsim.metrics import formation_errors

    f = {f.name: f for f in result.scenario.followers}[robot]
    states = result.states[controller]
    dl, dphi = formation_errors(states[f.parent][:, :3], states[robot][:, :2], (f.l, f.phi))
    lm = f.l + dl
    return np.sqrt(np.maximum(lm**2 + f.l**2 - 2 * f.l * lm * np.cos(dphi), 0.0))


def metric_rows(result, diverged_above: float) -> list[dict]:
    """One row per controller and robot of a simulated run (``ROW_COLUMNS`` + ``METRICS``)."""
    rows = []
    for ctrl in result.scenario.controllers:
        robots = result.metrics["controllers"][ctrl]
        team = result.metrics["team"][ctrl]
        followers = [r for r in robots if r != "leader"]
        finals = [robots[r]["position_error"]["final"] for r in followers]
        shapes = {r: shape_error(result, ctrl, r) for r in followers}
        status, reason = _status(result, ctrl, diverged_above)
        shared = {"formation_error_max": team.get("formation_error_max"),
                  "formation_error_rms": team.get("formation_error_rms"),
                  "formation_error_final": max(finals) if finals else None,
                  "formation_shape_error_max": max(float(np.max(e)) for e in shapes.values()) if shapes else None,
                  "formation_shape_error_final": max(float(e[-1]) for e in shapes.values()) if shapes else None,
                  "min_distance": team.get("min_distance")}
        for robot, m in robots.items():
            pos = m["position_error"]
            row = {"controller": ctrl, "robot": robot, "status": status, "reason": reason,
                   "position_error_max": pos["max"], "position_error_rms": pos["rms"],
                   "position_error_final": pos["final"]}
            shape = shapes.get(robot)
            row["shape_error_max"] = float(np.max(shape)) if shape is not None else None
            row["shape_error_final"] = float(shape[-1]) if shape is not None else None
            for what in ("distance", "bearing"):
                e = m.get(f"{what}_error")
                row[f"{what}_error_absmax"] = max(abs(e["min"]), abs(e["max"])) if e else None
                row[f"{what}_error_final"] = e["final"] if e else None
            row.update(shared)
            row.update(_torque_columns(m))
            rows.append({k: _finite(row[k]) for k in (*ROW_COLUMNS, *METRICS)})
    return rows


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    text = f"{type(exc).__name__}: {text}"
    return text if len(text) <= 300 else text[:297] + "..."


def run_one(spec: dict, backend: str = "casadi", diverged_above: float = 10.0) -> list[dict]:
    """Simulate one run (a :class:`Run` as a dict) into its table rows; never raises for
    a failing simulation: its rows carry ``status = "failed"`` and the reason."""
    from flatsim import scenarios, simulate

    sc = scenarios.from_mapping(copy.deepcopy(spec["mapping"]), source=f"{spec['study']}:{spec['run']}")
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            rows = metric_rows(simulate.run(sc, backend=backend), diverged_above)
    except Exception as exc:  # noqa: BLE001 (a failed run is a result, the sweep goes on)
        reason = _one_line(exc)
        robots = ["leader", *(f.name for f in sc.followers)]
        rows = [{**{k: None for k in (*ROW_COLUMNS, *METRICS)}, "controller": c, "robot": r, "status": "failed",
                 "reason": reason} for c in sc.controllers for r in robots]
    ids = {"study": spec["study"], "run": spec["run"], "repeat": spec["repeat"], "seed": spec["seed"]}
    return [{**ids, "point": spec["point"], **row} for row in rows]


def run_chunk(specs: Iterable[dict], backend: str = "casadi", diverged_above: float = 10.0) -> dict:
    """Run every run of a chunk: ``{"rows": [...], "seconds": [per run]}`` (picklable, so it
    is the task sent to worker processes and to Dask)."""
    rows, seconds = [], []
    for spec in specs:
        start = time.perf_counter()
        rows.extend(run_one(spec, backend, diverged_above))
        seconds.append(time.perf_counter() - start)
    return {"rows": rows, "seconds": seconds}


def _in_process(todo: list[Chunk], sweep: Sweep) -> Iterator[tuple[Chunk, dict]]:
    for chunk in todo:
        yield chunk, run_chunk(chunk.runs, sweep.backend, sweep.diverged_above)


def _processes(todo: list[Chunk], sweep: Sweep, workers: int) -> Iterator[tuple[Chunk, dict]]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("spawn")  # no fork of a process that may hold CasADi/BLAS threads
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(run_chunk, c.runs, sweep.backend, sweep.diverged_above): c for c in todo}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _dask(todo: list[Chunk], sweep: Sweep, address: str, workers: int,
          processes: bool) -> Iterator[tuple[Chunk, dict]]:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SweepError("--dask: dask.distributed is not installed (pip install 'flatsim[dask]')") from None
    cluster = None
    if address == "local":
        where = {"host": "127.0.0.1"} if processes else {}  # threads talk in-process, no sockets
        cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=processes,
                               dashboard_address=None, **where)
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout=30)
        except OSError as exc:
            raise SweepError(f"--dask: cannot reach the scheduler at {address}: {_one_line(exc)}") from None
    try:
        futures = {client.submit(run_chunk, c.runs, sweep.backend, sweep.diverged_above, pure=False,
                                 key=f"flatsim-{sweep.name}-chunk{c.index}-{c.fingerprint[:12]}"): c for c in todo}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


class Progress:
    """A minimal progress bar on ``stream``: runs done, elapsed and estimated time left.

    Redraws in place on a terminal; elsewhere (logs, CI) prints a line at every tenth.
    """

    def __init__(self, total: int, done: int, stream=None, enabled: bool = True, width: int = 28):
        self.total, self.done, self.width = total, done, width
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and total > 0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.start, self.first = time.perf_counter(), done
        self._shown = -1
        self.draw()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.start
        new = self.done - self.first
        left = (self.total - self.done) * elapsed / new if new else None
        filled = int(self.width * self.done / self.total) if self.total else self.width
        bar = "#" * filled + "-" * (self.width - filled)
        eta = f"~{_clock(left)} left" if left is not None else "time left: --"
        return f"[{bar}] {self.done}/{self.total} runs  {_clock(elapsed)} elapsed  {eta}"

    def draw(self) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + self.line())
        else:
            tenth = int(10 * self.done / self.total)
            if tenth == self._shown:
                return
            self._shown = tenth
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def advance(self, runs: int) -> None:
        self.done += runs
        self.draw()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _chunk_path(out: Path, chunk: Chunk) -> Path:
    return out / "chunks" / f"chunk-{chunk.index:05d}.json"


def finished(out: Path, chunk: Chunk) -> dict | None:
    """The stored result of ``chunk`` in ``out``, or None (missing, unreadable or stale)."""
    path = _chunk_path(out, chunk)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if data.get("format") != FORMAT or data.get("fingerprint") != chunk.fingerprint:
        return None
    return data


@dataclass
class Outcome:
    """What :func:`run_sweep` did."""

    runs: int
    chunks: int
    resumed: int
    computed: int
    complete: bool
    seconds: float
    run_seconds: float = 0.0
    rows: list = field(default_factory=list)
    failed_runs: int = 0
    outputs: list = field(default_factory=list)


def run_sweep(sweep: Sweep, out: Path, workers: int = 0, dask: str | None = None, chunk_size: int | None = None,
              max_chunks: int | None = None, progress: bool = True, stream=None,
              dask_processes: bool = True) -> Outcome:
    """Run (or resume) ``sweep`` into ``out`` and write its table, figures and summary.

    Parameters
    ----------
    sweep : Sweep
        From :func:`load` or :func:`from_mapping`.
    out : Path
        Output folder; chunks already finished there (same content) are not run again.
    workers : int
        0: in process; N > 0: N local worker processes (or, with ``dask="local"``, the
        number of Dask workers).
    dask : str or None
        Address of a running ``dask.distributed`` scheduler, or ``"local"`` for a
        LocalCluster started (and stopped) here.
    chunk_size : int or None
        Runs per chunk (default: the sweep file's ``chunk_size``).
    max_chunks : int or None
        Stop after this many newly computed chunks (the rest on a later call).
    dask_processes : bool
        With ``dask="local"``: worker processes (True) or threads of this process.

    Returns
    -------
    Outcome
        ``complete`` is False when ``max_chunks`` stopped it early; the table, figures and
        summary are written only when complete.
    """
    if workers < 0:
        raise SweepError(f"--workers: must be >= 0, got {workers}")
    if dask not in (None, "local") and workers:
        raise SweepError("--workers: with --dask ADDRESS the cluster decides; use --workers only with --dask local")
    if max_chunks is not None and max_chunks < 1:
        raise SweepError(f"--max-chunks: must be >= 1, got {max_chunks}")
    if chunk_size is not None and chunk_size < 1:
        raise SweepError(f"--chunk-size: must be >= 1, got {chunk_size}")
    start = time.perf_counter()
    out = Path(out)
    runs = expand(sweep)
    plan = chunks(sweep, runs, chunk_size)
    stored = {c.index: finished(out, c) for c in plan}
    todo = [c for c in plan if stored[c.index] is None]
    resumed = len(plan) - len(todo)
    if max_chunks is not None:
        todo = todo[:max_chunks]
    bar = Progress(len(runs), sum(len(c.runs) for c in plan if stored[c.index] is not None), stream, progress)
    if dask is not None:
        results = _dask(todo, sweep, dask, workers, dask_processes)
    elif workers:
        results = _processes(todo, sweep, workers)
    else:
        results = _in_process(todo, sweep)
    computed, run_seconds = 0, 0.0
    try:
        for chunk, payload in results:
            data = {"format": FORMAT, "fingerprint": chunk.fingerprint, **payload}
            write_json(_chunk_path(out, chunk), data)
            stored[chunk.index] = data
            computed += 1
            run_seconds += sum(payload["seconds"])
            bar.advance(len(chunk.runs))
    finally:
        results.close()  # stops the workers (cancels what has not started) on an interrupt
        bar.close()
    complete = all(stored[c.index] is not None for c in plan)
    outcome = Outcome(len(runs), len(plan), resumed, computed, complete, 0.0, run_seconds)
    if complete:
        rows = table_rows(sweep, [row for c in plan for row in stored[c.index]["rows"]])
        outcome.rows = rows
        outcome.failed_runs = len({r["run"] for r in rows if r["status"] == "failed"})
        outcome.outputs = write_outputs(sweep, rows, out)
    outcome.seconds = time.perf_counter() - start
    meta = {"sweep": sweep.name, "source": sweep.source, "runs": len(runs), "chunks": len(plan),
            "chunk_size": chunk_size or sweep.chunk_size, "resumed_chunks": resumed, "computed_chunks": computed,
            "complete": complete, "executor": "dask " + dask if dask else (f"{workers} processes" if workers
                                                                          else "in process"),
            "wall_seconds": round(outcome.seconds, 3), "run_seconds_this_call": round(run_seconds, 3),
            "run_seconds_total": round(sum(sum(stored[c.index]["seconds"]) for c in plan
                                           if stored[c.index] is not None), 3)}
    write_json(out / "sweep.json", meta)
    return outcome


# --------------------------------------------------------------------------- the table


def parameter_names(sweep: Sweep) -> list[str]:
    """Parameter columns: every study's varied names, in order of first appearance."""
    names: list[str] = []
    for study in sweep.studies:
        names.extend(v.name for v in study.vary if v.name not in names)
    return names


def columns(sweep: Sweep) -> list[str]:
    """Column order of the tidy table."""
    return [*ID_COLUMNS, *parameter_names(sweep), *ROW_COLUMNS, *METRICS]


def table_rows(sweep: Sweep, raw: list[dict]) -> list[dict]:
    """Stored chunk rows -> tidy rows in :func:`columns` order (parameters spread out)."""
    cols = columns(sweep)
    out = []
    for r in raw:
        row = {"sweep": sweep.name, **{k: v for k, v in r.items() if k != "point"}}
        row.update({name: r["point"].get(name) for name in parameter_names(sweep)})
        out.append({c: row.get(c) for c in cols})
    return out


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def to_csv(rows: list[dict], cols: list[str]) -> str:
    """CSV text: floats in full precision (``repr``), missing values empty."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for row in rows:
        w.writerow([_cell(row[c]) for c in cols])
    return buf.getvalue()


def read_csv(path: Path) -> list[dict]:
    """The table back from ``results.csv`` (numbers as float, empty as None)."""
    def value(text: str) -> Any:
        if text == "":
            return None
        try:
            return float(text)
        except ValueError:
            return text

    with open(path, newline="") as fh:
        return [{k: value(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def write_parquet(rows: list[dict], cols: list[str], path: Path) -> bool:
    """Write the table as Parquet with pyarrow; False (nothing written) without pyarrow."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    arrays = {}
    for c in cols:
        values = [row[c] for row in rows]
        present = [v for v in values if v is not None]
        if c in ("run", "repeat", "seed"):
            arrays[c] = pa.array(values, type=pa.int64())
        elif present and all(_is_number(v) for v in present):
            arrays[c] = pa.array([None if v is None else float(v) for v in values], type=pa.float64())
        else:
            arrays[c] = pa.array([None if v is None else str(v) for v in values], type=pa.string())
    table = pa.table(arrays)
    write_atomic(path, lambda p: pq.write_table(table, p))
    return True


def write_outputs(sweep: Sweep, rows: list[dict], out: Path) -> list[str]:
    """``results.csv``, ``results.parquet``, ``figures/*.png``, ``SUMMARY.md``; returns the names."""
    cols = columns(sweep)
    written = ["results.csv"]
    write_text(out / "results.csv", to_csv(rows, cols))
    if write_parquet(rows, cols, out / "results.parquet"):
        written.append("results.parquet")
    else:
        print("note: results.parquet not written: pyarrow is not installed (pip install 'flatsim[parquet]')",
              file=sys.stderr)
    figures = {}
    for study in sweep.studies:
        name = f"figures/{study.name}.png"
        if study_figure(sweep, study, rows, out / name):
            figures[study.name] = name
            written.append(name)
    write_text(out / "SUMMARY.md", render_summary(sweep, rows, figures))
    written.append("SUMMARY.md")
    return written


# --------------------------------------------------------------------------- analysis


def compared(sweep: Sweep, rows: list[dict]) -> list[str]:
    """Controllers in the table, in their first-seen order."""
    return list(dict.fromkeys(r["controller"] for r in rows))


def worst(rows: list[dict], metric: str) -> dict[tuple[int, str], float | None]:
    """``{(run, controller): worst follower value of metric}``; None when the run failed or
    diverged (counts as exceeding any threshold)."""
    out: dict[tuple[int, str], float | None] = {}
    for r in rows:
        if r["robot"] == "leader":
            continue
        key = (int(r["run"]), r["controller"])
        v = r[metric] if r["status"] == "ok" else None
        if v is None or (key in out and out[key] is None):
            out[key] = None
        else:
            out[key] = max(v, out.get(key, -math.inf))
    return out


#: per-robot metric whose spread over the followers shows the spread of a team metric
PER_ROBOT = {"formation_error_max": "position_error_max", "formation_error_rms": "position_error_rms",
             "formation_error_final": "position_error_final", "formation_shape_error_max": "shape_error_max",
             "formation_shape_error_final": "shape_error_final"}


def spread(rows: list[dict], metric: str) -> dict[tuple[int, str], tuple[float, float]]:
    """``{(run, controller): (min, max)}`` of ``metric`` over the followers of ok runs (a
    team metric: of its per-robot counterpart, :data:`PER_ROBOT`, so the band spans robots)."""
    metric = PER_ROBOT.get(metric, metric)
    out: dict[tuple[int, str], tuple[float, float]] = {}
    for r in rows:
        if r["robot"] == "leader" or r["status"] != "ok" or r[metric] is None:
            continue
        key = (int(r["run"]), r["controller"])
        lo, hi = out.get(key, (math.inf, -math.inf))
        out[key] = (min(lo, r[metric]), max(hi, r[metric]))
    return out


def study_rows(rows: list[dict], study: Study) -> list[dict]:
    return [r for r in rows if r["study"] == study.name]


def by_value(rows: list[dict], study: Study, vary: Vary, metric: str,
             controller: str) -> list[tuple[float, list[float | None]]]:
    """``[(x, [worst value of each run at x])]`` sorted by x (numeric parameters)."""
    runs = {int(r["run"]): r[vary.name] for r in rows if r["controller"] == controller}
    values = worst([r for r in rows if r["controller"] == controller], metric)
    groups: dict[float, list[float | None]] = {}
    for run, x in sorted(runs.items()):
        groups.setdefault(float(x), []).append(values.get((run, controller)))
    return sorted(groups.items())


@dataclass(frozen=True)
class Tolerance:
    """The contiguous range of tested values around the nominal one where every run kept
    the criterion; ``first_exceeded`` the nearest tested values beyond it (None: none
    tested); ``crossing`` the interpolated value where the median worst metric reaches
    the threshold (upper side), when bracketed."""

    low: float | None
    high: float | None
    below: float | None
    above: float | None
    crossing: float | None
    nominal_value: float | None
    tested: tuple[float, float]


def tolerance(groups: list[tuple[float, list[float | None]]], threshold: float, nominal: float) -> Tolerance:
    """Tolerated range of a numeric parameter (see :class:`Tolerance`)."""
    xs = [x for x, _ in groups]
    ok = [all(v is not None and v <= threshold for v in vals) for _, vals in groups]
    med = [float(np.median(vals)) if all(v is not None for v in vals) else math.inf for _, vals in groups]
    i0 = int(np.argmin([abs(x - nominal) for x in xs]))
    tested = (xs[0], xs[-1])
    if not ok[i0]:
        return Tolerance(None, None, None, None, None, med[i0], tested)
    lo = hi = i0
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(xs) - 1 and ok[hi + 1]:
        hi += 1
    crossing = None
    if hi < len(xs) - 1 and math.isfinite(med[hi + 1]) and med[hi + 1] > med[hi]:
        crossing = xs[hi] + (threshold - med[hi]) * (xs[hi + 1] - xs[hi]) / (med[hi + 1] - med[hi])
        crossing = min(max(crossing, xs[hi]), xs[hi + 1])
        if crossing == xs[hi]:  # e.g. a threshold of 0: nothing to interpolate
            crossing = None
    return Tolerance(xs[lo], xs[hi], xs[lo - 1] if lo > 0 else None, xs[hi + 1] if hi < len(xs) - 1 else None,
                     crossing, med[i0], tested)


def _num(x: float | None) -> str:
    if x is None:
        return "-"
    if x == 0:
        return "0"
    return f"{x:.3g}"


def describe(t: Tolerance, vary: Vary, metric_value_unit: str = "") -> str:
    """One table cell: the tolerated range, where it was first exceeded, the crossing."""
    if t.low is None:
        return f"exceeded at nominal ({_num(t.nominal_value)}{metric_value_unit})"
    one_sided_low = t.below is None and t.low == t.tested[0] and t.low <= vary.nominal
    if one_sided_low or t.low == t.high:
        text = f"up to {_num(t.high)}"
    else:
        text = f"{_num(t.low)} to {_num(t.high)}"
    beyond = []
    if t.below is not None and not one_sided_low:
        beyond.append(f"{_num(t.below)}")
    if t.above is not None:
        beyond.append(f"{_num(t.above)}")
    if beyond:
        text += f" (exceeded at {' and '.join(beyond)}"
        text += f"; crosses near {_num(t.crossing)})" if t.crossing is not None else ")"
    else:
        text += " (never exceeded in the tested range)"
    return text


def within(rows: list[dict], metric: str, threshold: float, controller: str) -> tuple[int, int]:
    """``(runs within threshold, runs)`` of a controller."""
    values = worst([r for r in rows if r["controller"] == controller], metric)
    return sum(v is not None and v <= threshold for v in values.values()), len(values)


def shown(sweep: Sweep, study: Study) -> list[str]:
    """Metrics a study plots and tabulates: its criteria's, else the sweep's, then its own."""
    return list(dict.fromkeys([*(c.metric for c in study.criteria), *([] if study.criteria else [sweep.metric]),
                               *study.metrics]))


def _numeric(study: Study) -> Vary | None:
    """The study's x axis: its first numeric parameter (None if there is none)."""
    for v in study.vary:
        if v.values is None or all(_is_number(x) for x in v.values):
            return v
    return None


# --------------------------------------------------------------------------- figures


def study_figure(sweep: Sweep, study: Study, rows: list[dict], path: Path) -> bool:
    """Metric against the study's parameter, one line per controller (median over repeats
    of the worst follower) with a band spanning every follower and repeat; the criteria
    thresholds dashed. False (nothing drawn) without a numeric parameter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    from flatsim.plots import STYLE

    vary = _numeric(study)
    rows = study_rows(rows, study)
    if vary is None or not rows:
        return False
    metrics = shown(sweep, study)
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics), 3.8), squeeze=False)
    for ax, metric in zip(axes[0], metrics, strict=True):
        band = spread(rows, metric)
        for k, ctrl in enumerate(compared(sweep, rows)):
            style = STYLE.get(ctrl, {"color": f"C{k}", "label": ctrl})
            groups = by_value(rows, study, vary, metric, ctrl)
            runs_at: dict[float, list[int]] = {}
            for r in rows:
                if r["controller"] == ctrl:
                    runs_at.setdefault(float(r[vary.name]), [])
                    if int(r["run"]) not in runs_at[float(r[vary.name])]:
                        runs_at[float(r[vary.name])].append(int(r["run"]))
            xs = [x for x, _ in groups]
            med = [np.median([v for v in vals if v is not None]) if any(v is not None for v in vals) else np.nan
                   for _, vals in groups]
            lo = [min((band[(i, ctrl)][0] for i in runs_at[x] if (i, ctrl) in band), default=np.nan) for x in xs]
            hi = [max((band[(i, ctrl)][1] for i in runs_at[x] if (i, ctrl) in band), default=np.nan) for x in xs]
            if study.draws is not None and len(xs) > 12:
                ax.plot(xs, med, "o", ms=3, color=style["color"], label=style["label"], alpha=0.8)
            else:
                ax.plot(xs, med, "o-", ms=3, color=style["color"], label=style["label"])
                ax.fill_between(xs, lo, hi, color=style["color"], alpha=0.18, linewidth=0)
            failed = [x for x, vals in groups if any(v is None for v in vals)]
            if failed:
                ax.plot(failed, [np.nanmax(hi + med + [0.0]) or 1.0] * len(failed), "x", color=style["color"],
                        ms=7, label=f"{style['label']}: failed/diverged")
        for c in study.criteria:
            if c.metric == metric:
                ax.axhline(c.threshold, color="k", ls="--", lw=0.8, label=c.label or f"threshold {c.threshold:g}")
        values = [v for v in (*[b[0] for b in band.values()], *[b[1] for b in band.values()]) if v and v > 0]
        if "error" in metric and values and max(values) / min(values) > 100:
            ax.set_yscale("log")
        xs_all = sorted({float(r[vary.name]) for r in rows})
        if min(xs_all) > 0 and max(xs_all) / min(xs_all) >= 20:
            ax.set_xscale("log")
            ax.set_xticks(xs_all, [_num(x) for x in xs_all], fontsize=7)
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel(vary.label)
        ax.set_ylabel(metric_label(metric))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{sweep.name}: {study.name}", fontsize=10)
    fig.tight_layout()
    from flatsim.io import write_atomic as _write

    _write(path, lambda p: fig.savefig(p, dpi=90, format="png"))
    plt.close(fig)
    return True


# --------------------------------------------------------------------------- Markdown


#: axis and table labels of the metrics, with units
METRIC_LABELS = {
    "formation_shape_error_max": "max formation error (m)", "formation_shape_error_final": "final formation error (m)",
    "formation_error_max": "max error against own reference (m)",
    "formation_error_final": "final error against own reference (m)", "saturated_time": "time at the torque limit (s)",
    "torque_peak": "peak commanded wheel torque (N m)",
}


def metric_label(metric: str) -> str:
    """Readable name of a metric column (with its unit)."""
    return METRIC_LABELS.get(metric, metric.replace("_", " "))


def _label(ctrl: str) -> str:
    from flatsim.plots import STYLE

    return STYLE.get(ctrl, {}).get("label", ctrl)


def _criterion_text(c: Criterion) -> str:
    return c.label or f"{c.metric.replace('_', ' ')} <= {c.threshold:g}"


def answers(sweep: Sweep, rows: list[dict]) -> list[dict]:
    """Per study and criterion, per controller: the tolerated range (grid studies with one
    numeric parameter) or the share of runs within the threshold (others)."""
    out = []
    ctrls = compared(sweep, rows)
    for study in sweep.studies:
        srows = study_rows(rows, study)
        vary = _numeric(study)
        for c in study.criteria:
            entry = {"study": study.name, "criterion": c, "vary": vary, "cells": {}, "tolerances": {}}
            for ctrl in ctrls:
                if study.draws is None and len(study.vary) == 1 and vary is not None:
                    t = tolerance(by_value(srows, study, vary, c.metric, ctrl), c.threshold, vary.nominal)
                    entry["tolerances"][ctrl] = t
                    entry["cells"][ctrl] = describe(t, vary)
                else:
                    k, n = within(srows, c.metric, c.threshold, ctrl)
                    entry["cells"][ctrl] = f"{k}/{n} runs within ({100 * k / n:.0f} %)" if n else "-"
            out.append(entry)
    return out


def _first_exceeded(t: Tolerance, nominal: float) -> tuple[float, float] | None:
    """``(distance from nominal, value)`` of the nearest exceeded value (the interpolated
    crossing on the upper side); None when nothing tested was exceeded."""
    sides = []
    if t.above is not None:
        x = t.crossing if t.crossing is not None else t.above
        sides.append((abs(x - nominal), x))
    if t.below is not None:
        sides.append((abs(nominal - t.below), t.below))
    return min(sides) if sides else None


def _order_sentence(entry: dict) -> str:
    """Which controller exceeds the criterion first as the perturbation moves away from
    nominal; empty when none is exceeded within the tested range (beyond nominal)."""
    tol: dict[str, Tolerance] = entry["tolerances"]
    nominal = entry["vary"].nominal if entry["vary"] else 0.0
    at_nominal = [k for k, t in tol.items() if t.low is None]
    firsts = {k: _first_exceeded(t, nominal) for k, t in tol.items() if t.low is not None}
    exceeded = sorted((f, k) for k, f in firsts.items() if f is not None)
    if not exceeded:
        return ""
    steps: list[tuple[tuple[float, float], list[str]]] = []
    for f, k in exceeded:
        if steps and _num(steps[-1][0][1]) == _num(f[1]):
            steps[-1][1].append(k)
        else:
            steps.append((f, [k]))
    parts = []
    for f, ks in steps:
        how = "near" if any(f[1] == tol[k].crossing for k in ks) else "at"
        parts.append(" and ".join(_label(k) for k in ks) + (" together" if len(ks) > 1 else "")
                     + f" ({how} {_num(f[1])})")
    text = "exceeded first by " + ", then ".join(parts)
    never = [_label(k) for k, f in firsts.items() if f is None]
    if never:
        text += f"; {' and '.join(never)} within it over the whole tested range"
    if at_nominal:
        text += f"; {' and '.join(_label(k) for k in at_nominal)} beyond it already at the nominal {_num(nominal)}"
    return text + "."


def _margin(t: Tolerance, nominal: float) -> float:
    """How far from nominal a criterion holds: -1 exceeded at nominal, inf never exceeded."""
    if t.low is None:
        return -1.0
    first = _first_exceeded(t, nominal)
    return math.inf if first is None else first[0]


def head_to_head(group: list[dict], ctrls: list[str]) -> list[str]:
    """Per pair of controllers, in how many studies of ``group`` each is exceeded first."""
    lines = []
    studies = [e for e in group if e["tolerances"]]
    for i, a in enumerate(ctrls):
        for b in ctrls[i + 1 :]:
            counts = {"a": 0, "b": 0, "same": 0, "neither": 0}
            for e in studies:
                nominal = e["vary"].nominal
                ma, mb = _margin(e["tolerances"][a], nominal), _margin(e["tolerances"][b], nominal)
                if ma == mb:
                    counts["neither" if ma == math.inf else "same"] += 1
                else:
                    counts["a" if ma < mb else "b"] += 1
            lines.append(f"- {_label(a)} against {_label(b)}, over {len(studies)} studies: {_label(a)} exceeds it "
                         f"first in {counts['a']}, {_label(b)} first in {counts['b']}, both at the same tested value "
                         f"in {counts['same']}, neither in {counts['neither']}.")
    return lines


def _markdown_table(header: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines)


def study_table(sweep: Sweep, study: Study, rows: list[dict], metric: str) -> str:
    """Worst-follower ``metric`` at each tested value (median over repeats), per controller."""
    vary = _numeric(study)
    srows = study_rows(rows, study)
    ctrls = compared(sweep, rows)
    if vary is None or study.draws is not None:
        body = []
        for ctrl in ctrls:
            vals = [v for v in worst([r for r in srows if r["controller"] == ctrl], metric).values()]
            ok = [v for v in vals if v is not None]
            q = np.percentile(ok, [0, 50, 90, 100]) if ok else [math.nan] * 4
            body.append([_label(ctrl), str(len(vals)), str(len(vals) - len(ok)), *[_num(float(x)) for x in q]])
        return _markdown_table(["controller", "runs", "failed/diverged", "min", "median", "90 %", "max"], body)
    groups = {ctrl: dict(by_value(srows, study, vary, metric, ctrl)) for ctrl in ctrls}
    xs = sorted({x for g in groups.values() for x in g})
    body = []
    for x in xs:
        cells = [_num(x)]
        for ctrl in ctrls:
            vals = groups[ctrl].get(x, [])
            bad = sum(v is None for v in vals)
            ok = [v for v in vals if v is not None]
            cell = _num(float(np.median(ok))) if ok else "-"
            if len(ok) > 1:
                cell += f" ({_num(min(ok))}-{_num(max(ok))})"
            if bad:
                cell += f" [{bad} failed]"
            cells.append(cell)
        body.append(cells)
    return _markdown_table([vary.label, *[_label(c) for c in ctrls]], body)


def render_summary(sweep: Sweep, rows: list[dict], figures: dict[str, str], notes: Iterable[str] = ()) -> str:
    """The Markdown summary: answers first, then one section per study."""
    ctrls = compared(sweep, rows)
    n_runs = len({r["run"] for r in rows})
    failed = {(r["run"], r["controller"]) for r in rows if r["status"] != "ok"}
    lines = [f"# {sweep.title}", ""]
    if sweep.intro:
        lines += [sweep.intro.strip(), ""]
    lines += [f"Sweep `{sweep.name}` (`{sweep.source}`) on scenario `{sweep.scenario}`: {n_runs} runs in "
              f"{len(sweep.studies)} studies, controllers {', '.join(_label(c) for c in ctrls)} simulated side by "
              f"side in every run; {len(rows)} table rows (run x controller x robot); "
              f"{len(failed)} controller runs failed or diverged. Values are the worst follower of each run.", ""]
    lines += [*[n for n in notes], ""] if notes else []
    entries = answers(sweep, rows)
    if entries:
        lines += ["## Answers", ""]
        groups: dict[str, list[dict]] = {}
        for e in entries:
            groups.setdefault(_criterion_text(e["criterion"]), []).append(e)
        for label, group in groups.items():
            lines += [f"### {label}", "",
                      "Tolerated range of each perturbation (the tested values where every run kept the criterion):",
                      ""]
            body = [[f"[{e['study']}](#{e['study'].lower()})" + (f": {e['vary'].label}" if e["vary"] else ""),
                     *[e["cells"][c] for c in ctrls]] for e in group]
            lines += [_markdown_table(["study", *[_label(c) for c in ctrls]], body), ""]
            sentences = [(e["study"], _order_sentence(e)) for e in group]
            lines += [f"- **{name}**: {text}" for name, text in sentences if text]
            lines.append("")
            if len(ctrls) > 1 and any(e["tolerances"] for e in group):
                lines += ["Head to head (which controller leaves the criterion first as the perturbation grows):",
                          "", *head_to_head(group, ctrls), ""]
    for study in sweep.studies:
        lines += [f"## {study.name}", ""]
        if study.about:
            lines += [study.about.strip(), ""]
        desc = "; ".join(f"`{', '.join(v.keys)}` {'x' if v.op == 'scale' else '='} "
                         + (", ".join(_num(x) if _is_number(x) else str(x) for x in v.values) if v.values is not None
                            else f"{v.distribution} in [{_num(v.low)}, {_num(v.high)}]") for v in study.vary)
        extra = f", {study.draws} draws" if study.draws else ""
        extra += f", {study.repeats} seeds per point" if study.repeats > 1 else ""
        lines += [f"Varied: {desc}{extra}." + (f" Fixed: `{_flat(study.set)}`." if study.set else ""), ""]
        if study.name in figures:
            lines += [f"![{study.name}]({figures[study.name]})", ""]
        metrics = shown(sweep, study)
        for metric in metrics:
            lines += [f"{metric_label(metric)}, worst follower (median and range over seeds):", "",
                      study_table(sweep, study, rows, metric), ""]
        reasons = sorted({f"{r['controller']}: {r['reason']}" for r in study_rows(rows, study)
                          if r["status"] != "ok" and r["robot"] == "leader"})
        if reasons:
            lines += ["Failed or diverged:", "", *[f"- {x}" for x in reasons[:10]], ""]
    return "\n".join(lines).rstrip() + "\n"


def _flat(table: dict, prefix: str = "") -> str:
    parts = []
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            parts.append(_flat(v, key + "."))
        else:
            parts.append(f"{key} = {json.dumps(v)}")
    return ", ".join(parts)


def write_report(out: Path, report: Path, sweep: Sweep, rows: list[dict], notes: Iterable[str] = ()) -> Path:
    """The summary as ``report`` with its figures copied to ``report``'s folder under
    ``<stem in lower case>/`` (e.g. ``docs/ROBUSTNESS.md`` and ``docs/robustness/*.png``)."""
    report = Path(report)
    folder = report.parent / report.stem.lower()
    figures = {}
    for study in sweep.studies:
        src = Path(out) / "figures" / f"{study.name}.png"
        if src.exists():
            folder.mkdir(parents=True, exist_ok=True)
            write_atomic(folder / src.name, lambda p, s=src: shutil.copyfile(s, p))
            figures[study.name] = f"{folder.name}/{src.name}"
    write_text(report, render_summary(sweep, rows, figures, notes))
    return report


# --------------------------------------------------------------------------- CLI


def cli(args) -> int:
    """``python -m flatsim sweep SWEEP --out DIR [--workers N | --dask ADDRESS|local]``."""
    sweep = load(args.sweep_file)
    try:
        outcome = run_sweep(sweep, Path(args.out), workers=args.workers, dask=args.dask,
                            chunk_size=args.chunk_size, max_chunks=args.max_chunks, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"\n{sweep.name}: interrupted; finished chunks are kept in {args.out}/chunks: run the same command "
              "to resume", file=sys.stderr)
        return 130
    where = "dask " + args.dask if args.dask else (f"{args.workers} worker processes" if args.workers else
                                                  "in process")
    if not outcome.complete:
        print(f"{sweep.name}: stopped after {outcome.computed} new chunks ({outcome.resumed} were done before) of "
              f"{outcome.chunks}; run the same command again to resume", file=sys.stderr)
        return 0
    print(f"{sweep.name}: {outcome.runs} runs ({outcome.chunks} chunks, {outcome.resumed} resumed, "
          f"{outcome.failed_runs} with a failed controller) {where} in {outcome.seconds:.1f} s; "
          f"wrote {', '.join(f'{args.out}/{o}' for o in outcome.outputs if not o.startswith('figures/'))} "
          f"and {sum(o.startswith('figures/') for o in outcome.outputs)} figures")
    if args.report:
        note = (f"Produced by `python -m flatsim sweep {args.sweep_file} --out {args.out}"
                + (f" --workers {args.workers}" if args.workers else "") + (f" --dask {args.dask}" if args.dask else "")
                + f"` ({outcome.runs} runs; {_clock(outcome.seconds)} wall time for this call, {where}"
                + (f", {outcome.resumed} of {outcome.chunks} chunks resumed from an earlier call" if outcome.resumed
                   else "") + ").")
        path = write_report(Path(args.out), Path(args.report), sweep, outcome.rows, [note])
        print(f"wrote {path}")
    return 0

