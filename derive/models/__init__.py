"""Model specs, one file per platform (``diffdrive``, ``car``, ``trailer``), and the generic derivation.

:mod:`derive.models.spec` defines what a spec states, :mod:`derive.models.pipeline` derives
and proves it, :mod:`derive.models.codegen` emits it. Adding a platform: write
``derive/models/<name>.py`` with a ``SPEC``, add its name to :data:`NAMES`, run
``python -m derive`` (docs/MODELS.md).
"""

from __future__ import annotations

import importlib

from derive.models.spec import ModelSpec

#: every platform, sorted (the order of the generated files and of ``flatsim.models.names()``)
NAMES: tuple[str, ...] = ("car", "diffdrive", "trailer")


def specs() -> list[ModelSpec]:
    """The spec of every platform in :data:`NAMES` order."""
    return [importlib.import_module(f"derive.models.{name}").SPEC for name in NAMES]
