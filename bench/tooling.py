"""Section 4, tooling: wall time of ``make derive`` (into a temporary folder) and ``make test``."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bench.machine import ROOT
from bench.timing import stats


def default_tooling_commands(tmp: Path) -> dict[str, list[str]]:
    """``make derive`` (its command, into ``tmp`` so ``generated/`` is left alone). ``make test``
    (6+ minutes) is not timed by default: ``make bench`` has to fit in about 10 minutes."""
    return {"make derive": [sys.executable, "-m", "derive", "--out", str(tmp)]}


def summary_line(output: str) -> str:
    """The pytest/derive summary line of a command's output, else its last line (300 chars)."""
    lines = [ln.strip() for ln in output.strip().splitlines() if ln.strip() and not ln.startswith("make[")]
    for ln in reversed(lines):
        if re.search(r"\b(passed|failed|error|errors|wrote)\b", ln):
            return ln.strip("= ")[:300]
    return (lines[-1] if lines else "")[:300]


def bench_tooling(commands: dict[str, list[str]]) -> dict[str, Any]:
    """Wall time and exit status of each command, run once from the repository root."""
    out = {}
    for label, cmd in commands.items():
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        out[label] = {"command": " ".join(cmd), "time": stats([wall]), "returncode": proc.returncode,
                      "last_line": summary_line(proc.stdout + proc.stderr)}
    return out
