"""Expansion: a :class:`~flatsim.sweep.spec.Sweep` -> numbered, seeded runs (complete scenario
mappings, each validated as a scenario) -> fingerprinted chunks.

Every value and seed is fixed here, before anything runs, so results do not depend on
where or in which order the chunks run. A chunk's fingerprint covers its runs, the
backend, the divergence bound and the code (:func:`code_version`: ``flatsim.__version__``
and a hash of the package's Python sources), so a resume after a code change recomputes
every chunk instead of mixing rows of old and new code.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any, cast

import numpy as np

from flatsim.scenarios import ScenarioError, from_mapping
from flatsim.sweep.keys import apply, apply_vary, set_key
from flatsim.sweep.spec import FORMAT, Study, Sweep, SweepError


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
    return list(_grid(study))


def _grid(study: Study) -> Iterator[dict]:
    names = [v.name for v in study.vary]
    values = [cast(tuple[Any, ...], v.values) for v in study.vary]  # a grid study has values (the parser checks)
    return (dict(zip(names, combo, strict=True)) for combo in itertools.product(*values))


def count_runs(study: Study) -> int:
    """The number of runs of ``study`` (grid size or draws, times repeats), without expanding it."""
    points = study.draws if study.draws is not None else math.prod(len(v.values or ()) for v in study.vary)
    return points * study.repeats


@functools.cache
def code_version() -> str:
    """``flatsim.__version__`` + a hash of every ``.py`` file of the ``flatsim`` package and of
    the generated code (part of each chunk's fingerprint)."""
    import flatsim

    version = getattr(flatsim, "__version__", "unknown")  # unknown: a folder named flatsim/ shadows the package
    digest = hashlib.sha256()
    roots = [Path(str(resources.files("flatsim.sweep"))).parent]
    try:
        roots.append(Path(str(resources.files("flatsim._generated"))))
    except (ModuleNotFoundError, TypeError):
        pass
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            digest.update(f"{path.relative_to(root)}\0".encode() + path.read_bytes() + b"\0")
    return f"{version}+{digest.hexdigest()[:16]}"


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
                assert v.low is not None and v.high is not None  # a range, validated by the parser
                point[v.name] = float(np.exp(rng.uniform(math.log(v.low), math.log(v.high))))
            else:
                assert v.low is not None and v.high is not None
                point[v.name] = float(rng.uniform(v.low, v.high))
        points.append(point)
    return points


def study_runs(sweep: Sweep, index: int, study: Study, first: int) -> Iterator[Run]:
    """The runs of study ``index``, numbered from ``first``: base scenario, ``[base]``, the study's
    ``set``, its point, its seed keys, in that order (not yet validated as scenarios)."""
    points = _grid(study) if study.draws is None else iter(random_points(study, sweep.seed, index))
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
    try:
        return from_mapping(copy.deepcopy(run.mapping), source=f"{run.study}:{run.run}")
    except ScenarioError as exc:
        point = ", ".join(f"{k}={v}" for k, v in run.point.items())
        raise SweepError(f"{where} (run {run.run}: {point}): {exc}") from None


def expand(sweep: Sweep) -> list[Run]:
    """Every run of the sweep, numbered, each validated as a scenario."""
    runs: list[Run] = []
    for i, study in enumerate(sweep.studies):
        for run in study_runs(sweep, i, study, len(runs)):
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
    out: list[Chunk] = []
    for i in range(0, len(runs), size):
        specs = tuple(asdict(r) for r in runs[i : i + size])
        text = json.dumps({"format": FORMAT, "backend": sweep.backend, "diverged_above": sweep.diverged_above,
                           "sweep": sweep.name, "code": code_version(), "runs": specs}, sort_keys=True)
        out.append(Chunk(len(out), specs, hashlib.sha256(text.encode()).hexdigest()))
    return out
