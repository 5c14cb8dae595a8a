"""Assemble every generated file, write them atomically, and compare with a folder.

Imports SymPy and ``derive`` only (never :mod:`flatsim`): ``generated/`` is a function of
``derive/**/*.py`` and the pinned SymPy, both recorded in ``MANIFEST.json``.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import tempfile
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

from derive.catalog import specs
from derive.document import equations_markdown, numbered, numbers_by_function
from derive.emit import HEADER, casadi_module, manifest, numpy_module
from derive.flatness import flat_to_state
from derive.models import lagrange
from derive.models import specs as model_specs
from derive.models.codegen import casadi_text, display_count, numpy_text
from derive.models.codegen import catalog as model_catalog
from derive.models.codegen import markdown as model_markdown
from derive.models.pipeline import SpecError
from derive.models.pipeline import derive as derive_model

ROOT = Path(__file__).resolve().parent.parent
MANIFEST = "MANIFEST.json"
#: versions that shape ``generated/``: SymPy prints it; the CasADi module is emitted for this CasADi
PINNED = {"sympy": "1.14.0", "casadi": "3.8.2"}

INIT = (
    HEADER.format(source="derive/build.py")
    + '"""Code emitted by ``make derive``: ``numpy_model`` and ``casadi_model`` (the model), and\n'
    + '``printed_model`` (eqs 23-24 as printed, for the review stage only). Never edit."""\n'
)


def platform_files(name: str, first: int) -> tuple[dict[str, str], str]:
    """One platform spec of :mod:`derive.models`, derived and proved (else
    :class:`~derive.models.pipeline.SpecError`): ``<name>_numpy.py``, ``<name>_casadi.py`` and its
    ``EQUATIONS.md`` section numbered from ``(G first)``."""
    spec = next(s for s in model_specs() if s.name == name)
    derived = derive_model(spec)
    maps = model_catalog(derived)
    section, model_numbers = model_markdown(derived, maps, first)
    files = {f"{name}_numpy.py": numpy_text(derived, maps, model_numbers),
             f"{name}_casadi.py": casadi_text(derived, maps, model_numbers)}
    return files, section


#: platforms derived (then emitted) in the platform worker when ``render`` runs in parallel: the
#: slowest, which that worker proves while this process derives ``flat_to_state``; the others
#: fit in this process's slack while the errata worker runs (see :func:`render`)
OFFLOADED: tuple[str, ...] = ("trailer",)


def derive_platforms() -> None:
    """Derive and prove the platform specs of :data:`OFFLOADED` (the derivation is cached), so
    that :func:`platform_files` in the same process then only emits. Nothing is returned: a
    spec that fails raises again in :func:`platform_files`, where the caller sees it."""
    for spec in model_specs():
        if spec.name in OFFLOADED:
            try:
                derive_model(spec)
                if spec.has_torque_model:
                    lagrange.torque_model(spec)
            except SpecError:
                return


def model_files(pool: ProcessPoolExecutor | None = None) -> dict[str, str]:
    """The model: NumPy and CasADi modules and ``EQUATIONS.md``, from one catalog; then every
    platform of :mod:`derive.models` (:func:`platform_files`, those in :data:`OFFLOADED` in
    ``pool`` if given), its section appended to ``EQUATIONS.md`` in name order."""
    firsts, first = {}, len(numbered()) + 1
    for spec in model_specs():  # each platform displays one formula per output of its maps
        firsts[spec.name] = first
        first += display_count(spec)
    futures: dict[str, Future[tuple[dict[str, str], str]]] = {
        name: pool.submit(platform_files, name, n) for name, n in firsts.items()
        if pool is not None and name in OFFLOADED}
    catalog = specs()
    numbers = numbers_by_function()
    files = {
        "numpy_model.py": numpy_module(catalog, numbers),
        "casadi_model.py": casadi_module(catalog, numbers),
    }
    equations = equations_markdown(catalog)
    for name in firsts:
        platform, section = futures[name].result() if name in futures else platform_files(name, firsts[name])
        files.update(platform)
        equations += "\n" + section
    files["EQUATIONS.md"] = equations
    return files


def errata_files() -> dict[str, str]:
    """``ERRATA.md``, ``errata.json`` and ``printed_model.py``
    (:func:`derive.errata.collect.errata_files`; imported here, so that the errata's modules
    and NumPy load in the process that renders them)."""
    from derive.errata.collect import errata_files as files

    return files()


def _fork() -> multiprocessing.context.BaseContext | None:
    """``fork`` on Linux, whatever the default start method (Python 3.14 makes it
    ``forkserver``): a forked worker inherits this process's derivation caches. Elsewhere the
    default (the worker re-derives what it needs: slower, same output)."""
    return multiprocessing.get_context("fork") if sys.platform.startswith("linux") else None


def render(workers: int = 2) -> dict[str, str]:
    """All generated files as ``{relative name: text}``, manifest last.

    With ``workers > 1`` (and more than one CPU) three processes share the work, laid out
    around its longest chain, :func:`~derive.flatness.flat_to_state` then the errata (about
    3 s and 6 s of CPU; the errata need ``flat_to_state`` for their claims):

    - a platform worker, forked first (a platform spec needs nothing else derived), proves
      the platforms of :data:`OFFLOADED` while this process derives ``flat_to_state``, and
      emits them once this process has numbered ``EQUATIONS.md``;
    - an errata worker, forked after ``flat_to_state`` (derived once, inherited with the
      derivation's caches where the platform forks), renders the errata;
    - meanwhile this process renders the torque model's modules, ``EQUATIONS.md`` and the
      other platforms (about 4 s of CPU), inside the errata's time.

    Each part is a pure function of ``derive/``, so the output is the same either way.
    """
    if workers > 1 and (os.cpu_count() or 1) > 1:
        with ProcessPoolExecutor(max_workers=1, mp_context=_fork()) as platforms:
            platforms.submit(derive_platforms)
            flat_to_state()  # shared by the errata and the torque model's maps: once, before forking
            with ProcessPoolExecutor(max_workers=1, mp_context=_fork()) as errata_pool:
                errata = errata_pool.submit(errata_files)
                parts = {**model_files(platforms), **errata.result()}
    else:
        parts = {**model_files(), **errata_files()}
    files = {"__init__.py": INIT, **parts}
    files[MANIFEST] = manifest(files, sources(), ROOT, versions())
    return files


def sources() -> list[Path]:
    """Every input that shapes ``generated/``: all of ``derive/**/*.py``."""
    return sorted((ROOT / "derive").rglob("*.py"))


def versions() -> dict[str, str]:
    """The SymPy that printed this output, and the CasADi the CasADi module is emitted for."""
    import sympy

    return {"sympy": sympy.__version__, "casadi (target)": PINNED["casadi"]}


def write(files: dict[str, str], out: Path) -> None:
    """Write each file atomically (temporary file in the same folder, then rename)."""
    out.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        target = out / name
        fd, tmp = tempfile.mkstemp(dir=out, prefix=f".{name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", newline="\n") as fh:
                fh.write(text)
            os.chmod(tmp, 0o644)
            os.replace(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def compare(files: dict[str, str], folder: Path) -> list[str]:
    """Differences between ``files`` and ``folder``, one message per file."""
    problems = []
    for name, text in files.items():
        path = folder / name
        if not path.exists():
            problems.append(f"{path} is missing: run `make derive`")
        elif path.read_text() != text:
            problems.append(f"{path} differs from the derivation (hand edit or stale): run `make derive`")
    expected = set(files)
    for path in sorted(folder.iterdir()) if folder.exists() else []:
        if path.is_file() and path.name not in expected and not path.name.startswith("."):
            problems.append(f"{path} is not produced by the derivation: remove it or run `make derive`")
    return problems
