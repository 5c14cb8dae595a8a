"""CasADi functions compiled to C once and cached on disk.

The generated C of a function is hashed; the shared library is built with the system C
compiler into ``$FLATSIM_CACHE`` (default ``~/.cache/flatsim``) under that hash and
loaded with ``casadi.external``. Without a compiler (or with ``FLATSIM_NO_COMPILE=1``)
the functions run in CasADi's virtual machine, with identical results up to rounding.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import casadi as ca

CFLAGS = ("-O3", "-fPIC", "-shared")


def cache_dir() -> Path:
    return Path(os.environ.get("FLATSIM_CACHE", Path.home() / ".cache" / "flatsim"))


def compiler() -> str | None:
    """The C compiler to use, or None (none found, or ``FLATSIM_NO_COMPILE`` set)."""
    if os.environ.get("FLATSIM_NO_COMPILE"):
        return None
    for name in (os.environ.get("CC", ""), "gcc", "cc", "clang"):
        if name and shutil.which(name):
            return name
    return None


def compile_functions(functions: list[ca.Function], name: str) -> list[ca.Function]:
    """Compile ``functions`` (casadi.Function) into one cached library; return loaded twins.

    Raises ``RuntimeError`` if no compiler is available or compilation fails.
    """
    import casadi as ca

    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler available (set CC, or install gcc)")
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in functions:
            gen.add(f)
        gen.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
    digest = hashlib.sha256((source + " ".join(CFLAGS) + cc).encode()).hexdigest()[:16]
    lib = cache_dir() / f"{name}_{digest}.so"
    if not lib.exists():
        lib.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            src = Path(tmp, f"{name}.c")
            src.write_text(source)
            out = Path(tmp, lib.name)
            proc = subprocess.run([cc, *CFLAGS, str(src), "-o", str(out), "-lm"], capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"C compilation failed: {proc.stderr.strip().splitlines()[-1:]}")
            os.replace(out, lib)
    return [ca.external(f.name(), str(lib)) for f in functions]


def maybe_compile(functions: list[ca.Function], compiled: bool | None) -> list[ca.Function]:
    """``functions`` compiled to C when possible (``compiled=None``), required (``True``),
    or left to CasADi's virtual machine (``False``)."""
    if compiled is False or (compiled is None and compiler() is None):
        return list(functions)
    return compile_functions(functions, "flatsim_closed_loop")
