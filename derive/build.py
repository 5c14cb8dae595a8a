"""Assemble every generated file, write them atomically, and compare with a folder."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from derive.catalog import specs
from derive.document import equations_markdown
from derive.emit import HEADER, casadi_module, manifest, numpy_module

ROOT = Path(__file__).resolve().parent.parent
MANIFEST = "MANIFEST.json"

INIT = (
    HEADER.format(source="derive/build.py")
    + '"""Code emitted by ``make derive``: ``numpy_model`` and ``casadi_model``. Never edit."""\n'
)


def render() -> dict[str, str]:
    """All generated files as ``{relative name: text}``, manifest last."""
    catalog = specs()
    files = {
        "__init__.py": INIT,
        "numpy_model.py": numpy_module(catalog),
        "casadi_model.py": casadi_module(catalog),
        "EQUATIONS.md": equations_markdown(catalog),
    }
    from derive.errata import errata_files

    files.update(errata_files())
    sources = sorted((ROOT / "derive").glob("*.py"))
    files[MANIFEST] = manifest(files, sources, ROOT)
    return files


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
