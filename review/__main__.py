"""``python -m review [--out DIR] [--check]``: write or check the complete errata.

Reads ``generated/errata.json`` (``make derive``), measures with ``flatsim`` what needs a
simulation or an integration, and writes ``docs/ERRATA.md`` and ``docs/errata.json``
(each atomically). ``--check`` writes nothing and exits 1 naming every stale file.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from review.build import OUT, compare, render, write


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m review", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT, help="output folder")
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    files = render()
    if args.check:
        problems = compare(files, args.out)
        for p in problems:
            print(f"review: {p}", file=sys.stderr)
        return 1 if problems else 0
    write(files, args.out)
    print(f"review: wrote {len(files)} files to {args.out} in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
