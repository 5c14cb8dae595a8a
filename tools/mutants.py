"""Mutation testing of the core modules with mutmut (issue 18), sharded one module per run.

Each shard copies the tracked files of the repository into a scratch folder, adds a
``[tool.mutmut]`` table to the copy's ``pyproject.toml`` (the repository's own file is not
touched), mutates only that module, runs only that module's fast test subset (never
``tests/test_regeneration.py``: a golden file is not an independent fact) and reads
``mutmut results``. The per-module counts are printed as a Markdown table and written to
``--json``.

    .venv/bin/python tools/mutants.py --out /tmp/flatsim-mutants            # every shard
    .venv/bin/python tools/mutants.py --only flatsim/metrics.py --children 1

``--children 1`` (the default) leaves the second core of a shared 2-core machine free. The
package a module belongs to (``flatsim`` or ``derive``) is mutmut's ``source_paths`` for
its shard; the other top-level folders the tests import are copied unchanged.

Exit status 0 when every shard ran, 2 for an unknown module, 3 when mutmut failed.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: module -> the fast tests that state its facts (the regeneration check is never among them)
SHARDS: dict[str, list[str]] = {
    "flatsim/metrics.py": ["tests/test_metrics.py", "tests/test_promises.py", "tests/test_proximity.py"],
    "flatsim/integrate.py": ["tests/test_integrate.py", "tests/test_promises.py"],
    "flatsim/angles.py": ["tests/test_promises.py"],
    "flatsim/sim/exogenous.py": ["tests/test_exogenous.py", "tests/test_promises.py"],
    "flatsim/formations.py": ["tests/test_facts_formations.py"],
    "flatsim/io.py": ["tests/test_facts_io.py"],
    "flatsim/sweep/expansion.py": ["tests/test_facts_sweep_expansion.py"],
    "flatsim/planning/polynomial.py": ["tests/test_facts_polynomial.py"],
    "flatsim/planning/limits.py": ["tests/test_facts_limits.py"],
    "flatsim/planning/heading_aware.py": ["tests/test_facts_heading_aware.py"],
    "derive/lagrangian.py": ["tests/test_facts_derive.py"],
    "derive/projection.py": ["tests/test_facts_derive.py"],
    "derive/flatness.py": ["tests/test_facts_derive.py"],
    "flatsim/model.py": ["tests/test_facts_model.py"],
    "flatsim/control.py": ["tests/test_facts_control.py"],
    "flatsim/sim/plant.py": ["tests/test_facts_plant_references.py"],
    "flatsim/sim/references.py": ["tests/test_facts_plant_references.py"],
    "flatsim/sim/team.py": ["tests/test_facts_team.py"],
    "flatsim/sim/closed_loop.py": ["tests/test_facts_closed_loop.py"],
}

_STATUS = re.compile(r"^\s*(\S+):\s+(killed|survived|timeout|suspicious|no tests|skipped|segfault|not checked)\s*$")


def _copy_repo(dest: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True).stdout
    for name in files.decode().split("\0"):
        if not name:
            continue
        src, dst = ROOT / name, dest / name
        if src.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)


#: top-level folders the tests import; the one holding the shard's module is mutated, the others copied
PACKAGES = ("flatsim", "derive", "generated", "review")


def _config(module: str, tests: list[str]) -> str:
    """The ``[tool.mutmut]`` table of one shard: its package is the source path, the rest is copied."""
    package = module.split("/", 1)[0]
    if package not in PACKAGES:
        raise ValueError(f"module: {module!r} is not under {', '.join(PACKAGES)}")
    quoted = ", ".join(json.dumps(t) for t in [*tests, "-x", "-q", "-p", "no:cacheprovider"])
    copied = ", ".join(json.dumps(p) for p in PACKAGES if p != package)
    return (f"\n[tool.mutmut]\nsource_paths = [{json.dumps(package)}]\n"
            f"only_mutate = [{json.dumps(module)}]\n"
            f"pytest_add_cli_args_test_selection = [{quoted}]\n"
            f"also_copy = [{copied}]\n")


def run_shard(module: str, tests: list[str], out: Path, children: int, diffs: bool = False) -> dict[str, object]:
    """Mutate ``module`` in a scratch copy under ``out`` and count mutants by status."""
    work = out / module.replace("/", "_").removesuffix(".py")
    if work.exists():
        shutil.rmtree(work)
    _copy_repo(work)
    with (work / "pyproject.toml").open("a", encoding="utf-8") as fh:
        fh.write(_config(module, tests))
    mutmut = [sys.executable, "-m", "mutmut"]
    run = subprocess.run([*mutmut, "run", "--max-children", str(children)], cwd=work, capture_output=True, text=True)
    res = subprocess.run([*mutmut, "results", "--all", "true"], cwd=work, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"mutmut failed on {module}: {(run.stderr or res.stderr).strip().splitlines()[-1:]}")
    status: dict[str, str] = {}
    for line in res.stdout.splitlines():
        m = _STATUS.match(line)
        if m:
            status[m.group(1)] = m.group(2)
    counts: dict[str, int] = {}
    for s in status.values():
        counts[s] = counts.get(s, 0) + 1
    survivors = sorted(k for k, s in status.items() if s != "killed")
    shown = {k: subprocess.run([*mutmut, "show", k], cwd=work, capture_output=True, text=True).stdout
             if diffs else status[k] for k in survivors}  # `mutmut show NAME` in the shard's folder gives the diff
    return {"module": module, "tests": tests, "counts": counts, "total": len(status), "survivors": shown}


def main(argv: list[str] | None = None) -> int:
    """Run the shards; print a Markdown table of kills per module."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/flatsim-mutants"), help="scratch folder for the copies")
    ap.add_argument("--only", action="append", default=[], help="a module of SHARDS (repeatable)")
    ap.add_argument("--children", type=int, default=1, help="parallel mutmut workers (1 leaves a core free)")
    ap.add_argument("--json", type=Path, default=None, help="write the counts and the survivors here")
    ap.add_argument("--diffs", action="store_true", help="store each survivor's diff (one `mutmut show` each)")
    args = ap.parse_args(argv)
    unknown = [m for m in args.only if m not in SHARDS]
    if unknown:
        print(f"--only: unknown module {unknown[0]!r} (known: {', '.join(SHARDS)})", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    reports = []
    try:
        for module in args.only or list(SHARDS):
            reports.append(run_shard(module, SHARDS[module], args.out.resolve(), args.children, args.diffs))
    except RuntimeError as exc:
        print(str(exc), file=sys.stderr)
        return 3
    print("| module | mutants | killed | survived | other |\n|---|---|---|---|---|")
    for r in reports:
        c = r["counts"]
        assert isinstance(c, dict)
        other = r["total"] - c.get("killed", 0) - c.get("survived", 0)  # type: ignore[operator]
        print(f"| `{r['module']}` | {r['total']} | {c.get('killed', 0)} | {c.get('survived', 0)} | {other} |")
    if args.json is not None:
        args.json.write_text(json.dumps(reports, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
