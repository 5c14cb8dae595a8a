"""What the numbers were measured on: cores, CPU, library versions, the commit, the load."""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

#: the repository root (``bench/`` is a top-level program of it)
ROOT = Path(__file__).resolve().parents[1]
#: the libraries whose versions shape the timings
LIBRARIES = ("numpy", "casadi", "sympy", "scipy", "control", "matplotlib")


def machine_info() -> dict[str, Any]:
    """Cores, CPU model, OS, library versions, the BLAS-related environment and the commit."""
    return {
        "cpu_count": os.cpu_count(),
        "cpu_model": _cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": {n: _version(n) for n in LIBRARIES},
        "env": {k: os.environ.get(k) for k in ("OPENBLAS_CORETYPE", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
        "gcc": _gcc_version(),
        "code": code_version(),
    }


def load_average() -> list[float] | None:
    """1, 5 and 15 minute load averages (other work on the machine shows up here)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def code_version() -> dict[str, Any]:
    """The commit benchmarked and any uncommitted changes to the code it runs (the runtime,
    the generated model and this program), from git in the repository root."""
    def git(*args: str) -> str:
        try:
            proc = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.TimeoutExpired):
            return ""
        return proc.stdout.strip() if proc.returncode == 0 else ""

    return {"commit": git("rev-parse", "HEAD") or None,
            "uncommitted": git("status", "--porcelain", "--", "flatsim", "generated", "bench/*.py").splitlines()}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:  # a missing optional package is reported as None
        return None


def _gcc_version() -> str | None:
    cc = shutil.which("gcc")
    if cc is None:
        return None
    out = subprocess.run([cc, "--version"], capture_output=True, text=True)
    return out.stdout.splitlines()[0] if out.stdout else None
