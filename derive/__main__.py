"""``python -m derive [--out DIR] [--check]``: rebuild or check ``generated/``.

Without options, writes the generated files into ``generated/`` (each atomically).
``--check`` writes nothing and exits 1 naming every file that differs from what the
derivation produces now (a hand edit, or a derivation change not regenerated).
"""

from __future__ import annotations

import os

if __name__ == "__main__":
    # SymPy sizes its cache when it is imported (below): 1000 results by default, fewer than the
    # derivation revisits; a run lives seconds, so unbounded (same output, ~6 % less CPU, +4 MB)
    os.environ.setdefault("SYMPY_CACHE_SIZE", "none")

import argparse
import sys
import time
from pathlib import Path

from derive.build import PINNED, ROOT, compare, render, write

__all__ = ["PINNED", "main"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m derive", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "generated", help="output folder")
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args(argv)
    import sympy

    if sympy.__version__ != PINNED["sympy"]:
        print(
            f"derive: warning: sympy {sympy.__version__} is not the pinned {PINNED['sympy']}; "
            "output may differ",
            file=sys.stderr,
        )
    start = time.perf_counter()
    # one line before the long silent step (SymPy derivation, CSE and the errata: about 10 s)
    print(f"derive: deriving the model and the errata with SymPy {sympy.__version__} ...", file=sys.stderr, flush=True)
    files = render()
    if args.check:
        problems = compare(files, args.out)
        for p in problems:
            print(f"derive: {p}", file=sys.stderr)
        if not problems:
            print(f"derive: {args.out} is up to date ({len(files)} files, {time.perf_counter() - start:.1f} s)",
                  file=sys.stderr)
        return 1 if problems else 0
    write(files, args.out)
    print(f"derive: wrote {len(files)} files to {args.out} in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
