"""Sweep files: TOML -> :class:`~flatsim.sweep.spec.Sweep`, validated by :mod:`flatsim.schema`.

Shipped sweeps are found by name in ``flatsim/sweeps/`` (``importlib.resources``); the
base scenario is a shipped scenario or a path relative to the sweep file. Every problem
raises :class:`~flatsim.sweep.spec.SweepError` with one line naming the field. Defaults
are those of the dataclass fields.

Before anything is expanded the number of runs is counted (grid sizes, draws, repeats) and
checked against a limit (:func:`run_limit`: the caller's ``max_runs`` (``--max-runs``), else
the file's, else ``FLATSIM_MAX_RUNS``, else :data:`DEFAULT_MAX_RUNS`), so that ``draws = 1e7``
fails at once with one line instead of expanding for minutes.
"""

from __future__ import annotations

import os
from importlib import resources
from importlib.abc import Traversable
from pathlib import Path
from typing import Any

from flatsim import scenarios
from flatsim.schema import (
    ResourceError,
    Table,
    check,
    check_name,
    choose,
    default_of,
    name_from,
    parse_toml,
    read_toml,
    show,
)
from flatsim.simulate import BACKENDS
from flatsim.sweep.expansion import count_runs, study_runs, validate_run
from flatsim.sweep.keys import parse_key
from flatsim.sweep.spec import DISTRIBUTIONS, METRICS, OPS, Criterion, Study, Sweep, SweepError, Vary

#: runs a sweep may have unless its file (``max_runs``), the caller or ``FLATSIM_MAX_RUNS`` allows more
DEFAULT_MAX_RUNS = 10_000
RUNS_ENV = "FLATSIM_MAX_RUNS"
#: the largest magnitude of a ``scale`` exponent (a bound that keeps ``value ** exponent`` finite)
MAX_EXPONENT = 10.0


def run_limit(max_runs: int | None = None) -> int:
    """The run-count limit: ``max_runs`` if given, else ``FLATSIM_MAX_RUNS``, else :data:`DEFAULT_MAX_RUNS`."""
    if max_runs is not None:
        return int(max_runs)
    text = os.environ.get(RUNS_ENV)
    if text is None:
        return DEFAULT_MAX_RUNS
    try:
        return int(check(int(text), "count", RUNS_ENV, SweepError))
    except ValueError:
        raise SweepError(f"{RUNS_ENV}: expected a whole number >= 1, got {show(text)}") from None


def _metric(t: Table, key: str, default: str | None = None) -> str:
    """A metric column name (required when there is no default)."""
    value = t.get(key, "str", default, required=default is None)
    return choose(value, METRICS, f"{t.where}.{key}", "metric", SweepError)


def _criteria(data: Any, where: str) -> tuple[Criterion, ...]:
    if data is None:
        return ()
    if not isinstance(data, list):
        raise SweepError(f"{where}: expected a list of tables {{metric, threshold}}, got {show(data)}")
    out = []
    for i, item in enumerate(data):
        t = Table(item, f"{where}[{i}]", SweepError)
        metric = _metric(t, "metric")
        out.append(Criterion(metric, t.get("threshold", "number", required=True),
                             t.get("label", "str", default_of(Criterion, "label"))))
        t.done()
    return tuple(out)


def _vary(data: Any, where: str, random: bool) -> Vary:
    t = Table(data, where, SweepError)
    key = t.get("key", "any", required=True)
    keys = check(key, "strlist", f"{where}.key", SweepError) if isinstance(key, list) else \
        (check(key, "str", f"{where}.key", SweepError),)
    for i, k in enumerate(keys):
        parse_key(k, f"{where}.key" + (f"[{i}]" if isinstance(key, list) else ""))
    op = t.choice("op", OPS, "op", default_of(Vary, "op"))
    exponent = t.get("exponent", "any", default_of(Vary, "exponents")[0])
    exponents = check(exponent, "numlist", f"{where}.exponent", SweepError) if isinstance(exponent, list) else \
        (check(exponent, "number", f"{where}.exponent", SweepError),) * len(keys)
    if len(exponents) != len(keys):
        raise t.fail("exponent", f"expected one exponent per key ({len(keys)}), got {len(exponents)}")
    if any(abs(e) > MAX_EXPONENT for e in exponents):
        raise t.fail("exponent", f"magnitude must be <= {MAX_EXPONENT}, got {list(exponents)}")
    if op == "set" and "exponent" in t:
        raise t.fail("exponent", 'only with op = "scale"')
    unit = t.get("unit", "numlist", default_of(Vary, "unit"))
    if unit is not None and op != "set":
        raise t.fail("unit", 'only with op = "set"')
    values = t.get("values", "scalars", default_of(Vary, "values"))
    rng = t.get("range", "numlist", None)
    distribution = t.choice("distribution", DISTRIBUTIONS, "distribution", default_of(Vary, "distribution"))
    low = high = None
    if rng is not None:
        if not random:
            raise t.fail("range", "a range needs random draws (set draws = N in the study); "
                         "a grid takes values = [...]")
        if values is not None:
            raise t.fail("", "give either values or range, not both")
        if len(rng) != 2 or not rng[0] < rng[1]:
            raise t.fail("range", f"expected [low, high] with low < high, got {list(rng)}")
        low, high = rng
        if distribution == "loguniform" and low <= 0:
            raise t.fail("range", f"loguniform needs low > 0, got {low}")
    elif values is None:
        raise t.fail("", "give values = [...]" + (" or range = [low, high]" if random else ""))
    if values is not None and (op == "scale" or unit is not None) and any(isinstance(v, str) for v in values):
        raise t.fail("values", f"{op} with {'unit' if unit else 'scale'} needs numbers")
    if op == "scale" and (values is not None and any(v <= 0 for v in values) or low is not None and low <= 0):
        given = list(values) if values is not None else [low, high]
        raise t.fail("values" if values is not None else "range", f"scale factors must be > 0, got {show(given)}")
    name = t.get("name", "str", keys[0])
    nominal = t.get("nominal", "number", 1.0 if op == "scale" else default_of(Vary, "nominal"))
    label = t.get("label", "str", name)
    t.done()
    return Vary(name, keys, op, tuple(exponents), unit, values, low, high, distribution, nominal, label)


def _study(data: Any, where: str, default_criteria: tuple[Criterion, ...]) -> Study:
    t = Table(data, where, SweepError)
    name = check_name(t.get("name", "any", required=True), f"{where}.name", SweepError)
    draws = t.get("draws", "count", default_of(Study, "draws"))
    raw = t.get("vary", "any", required=True)
    if not isinstance(raw, list) or not raw:
        raise t.fail("vary", "expected a non-empty array of tables ([[studies.vary]])")
    vary = tuple(_vary(v, f"{where}.vary[{i}]", draws is not None) for i, v in enumerate(raw))
    names = [v.name for v in vary]
    if len(set(names)) != len(names):
        raise t.fail("vary", f"parameter names must differ, got {names}")
    seed_keys = t.get("seed_keys", "strlist", default_of(Study, "seed_keys"))
    for i, k in enumerate(seed_keys):
        parse_key(k, f"{where}.seed_keys[{i}]")
    criteria = _criteria(t.get("criteria", "any"), f"{where}.criteria") or default_criteria
    metrics = t.get("metrics", "strlist", default_of(Study, "metrics"))
    for i, metric in enumerate(metrics):
        if metric not in METRICS:
            raise SweepError(f"{where}.metrics[{i}]: unknown metric {metric!r} (expected one of {METRICS})")
    study = Study(name, vary, t.get("set", "table", default_of(Study, "set")), draws,
                  t.get("repeats", "count", default_of(Study, "repeats")), tuple(seed_keys),
                  t.get("about", "str", default_of(Study, "about")), criteria, tuple(metrics))
    t.done()
    return study


def shipped_folder() -> Traversable:
    """``flatsim/sweeps/``, found from :mod:`flatsim.sweep` (a regular package).

    Not from ``resources.files("flatsim")``: with an editable install, a folder named
    ``flatsim/`` in the working directory shadows the package as a namespace package, whose
    ``MultiplexedPath`` neither holds the sweeps nor takes ``joinpath(a, b)``.
    """
    return resources.files("flatsim.sweep").joinpath("..").joinpath("sweeps")


def available() -> list[str]:
    """Names of the sweeps shipped with the package."""
    folder = shipped_folder()
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")) if folder.is_dir() else []


def load(name_or_path: str | Path, max_runs: int | None = None) -> Sweep:
    """Load a shipped sweep by name (``flatsim/sweeps/NAME.toml``), or a sweep file by path.

    ``max_runs`` sets the run-count limit (``--max-runs``; it overrides the file's own
    ``max_runs``, see :func:`run_limit`). A path must be a regular UTF-8 file of at most 1 MiB.

    Raises
    ------
    SweepError
        Unknown name, unreadable file, invalid TOML, or any invalid field (one line).
    flatsim.schema.ResourceError
        More runs than the limit, or a run needing more memory than the limit.
    """
    key = str(name_or_path)
    folder: Path | None
    shipped = shipped_folder().joinpath(f"{key}.toml") if check_name_ok(key) else None
    if shipped is not None and shipped.is_file():
        data, source, folder = parse_toml(shipped.read_text(encoding="utf-8"), key, SweepError), key, None
    else:
        path = Path(key)
        if path.suffix != ".toml" and not path.exists():
            raise SweepError(f"sweep: no sweep file {show(key)} (shipped: {', '.join(available())}; or a .toml path)")
        data, source, folder = read_toml(path, SweepError), str(path), path.parent
    return from_mapping(data, source=source, folder=folder, max_runs=max_runs)


def check_name_ok(key: str) -> bool:
    """Whether ``key`` could be a shipped sweep's name (a safe name, see :func:`flatsim.schema.check_name`)."""
    try:
        check_name(key, "sweep")
    except ValueError:
        return False
    return True


def _scenario_mapping(name: str, folder: Path | None) -> dict[str, Any]:
    """The parsed TOML of the base scenario: shipped, or a path relative to the sweep file."""
    if name in scenarios.available():
        return scenarios.shipped_mapping(name)
    path = Path(name) if folder is None or Path(name).is_absolute() else folder / name
    if not path.exists():
        raise SweepError(f"sweep.scenario: no scenario {show(name)} (shipped: {', '.join(scenarios.available())}; "
                         "or a .toml path relative to the sweep file)")
    try:
        return read_toml(path, SweepError)
    except SweepError as exc:
        raise SweepError(f"sweep.scenario: {exc}") from None


def from_mapping(data: dict[str, Any], source: str = "<mapping>", folder: Path | None = None,
                 max_runs: int | None = None) -> Sweep:
    """Validate a sweep mapping (the parsed TOML) into a :class:`Sweep`.

    The runs are counted against :func:`run_limit` (``max_runs``, else the mapping's own
    ``max_runs`` key) before any is expanded; the first run of every study is then
    validated as a scenario, so that a wrong key fails now;
    :func:`~flatsim.sweep.expansion.expand` validates every run.
    """
    top = Table(data, "sweep", SweepError)
    name = check_name(top.get("name", "any", name_from(source, "sweep")), "sweep.name", SweepError)
    scenario = top.get("scenario", "str", required=True)
    mapping = _scenario_mapping(scenario, folder)
    controllers = top.get("controllers", "strlist", default_of(Sweep, "controllers"))
    report = top.table("report")
    metric = _metric(report, "metric", default_of(Sweep, "metric"))
    criteria = _criteria(report.get("criteria", "any"), "sweep.report.criteria")
    title, intro = report.get("title", "str", ""), report.get("intro", "str", default_of(Sweep, "intro"))
    report.done()
    raw = top.get("studies", "any", required=True)
    if not isinstance(raw, list) or not raw:
        raise top.fail("studies", "expected a non-empty array of tables ([[studies]])")
    studies = tuple(_study(s, f"sweep.studies[{i}]", criteria) for i, s in enumerate(raw))
    names = [s.name for s in studies]
    if len(set(names)) != len(names):
        raise top.fail("studies", f"study names must differ, got {names}")
    in_file = top.get("max_runs", "count")
    limit = run_limit(max_runs if max_runs is not None else in_file)
    total = sum(count_runs(s) for s in studies)
    if total > limit:
        counts = ", ".join(f"{s.name}: {count_runs(s)}" for s in studies)
        raise ResourceError(f"sweep: {total} runs ({counts}) exceed the limit of {limit} (raise it with "
                            "max_runs in the sweep file, --max-runs or FLATSIM_MAX_RUNS)")
    sweep = Sweep(
        name=name, source=source, scenario=scenario, scenario_mapping=mapping, studies=studies,
        controllers=controllers, base=top.get("base", "table", default_of(Sweep, "base")),
        seed=top.get("seed", "int", default_of(Sweep, "seed")),
        chunk_size=top.get("chunk_size", "count", default_of(Sweep, "chunk_size")),
        backend=top.choice("backend", BACKENDS, "backend", default_of(Sweep, "backend")),
        diverged_above=top.get("diverged_above", "positive", default_of(Sweep, "diverged_above")),
        title=title or f"Sweep {name}", intro=intro, metric=metric, criteria=criteria,
    )
    top.done()
    for i, study in enumerate(studies):
        run = next(study_runs(sweep, i, study, 0))
        validate_run(run, f"sweep.studies[{i}]")
    return sweep
