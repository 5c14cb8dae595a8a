"""Atomic writes: a result file is either the old one or the complete new one.

The one writer of the runtime: every result, report, figure and table of :mod:`flatsim`
goes through :func:`write_atomic` (``derive/`` keeps its own, as it may not import flatsim).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def write_atomic(path: Path, writer: Callable[[Path], None]) -> None:
    """Call ``writer(tmp)`` on a temporary file beside ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        writer(Path(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    """Write ``text`` atomically."""
    write_atomic(path, lambda p: p.write_text(text))


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON atomically (NaN is not allowed)."""
    write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")
