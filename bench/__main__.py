"""``python -m bench --out DIR [--quick] [--sections ...]`` (run from the repository root; ``make bench``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import bench
from bench.config import Config
from bench.report import write_outputs
from bench.run import SECTIONS, run_all


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and write ``results.json``, ``BENCH.md`` and ``sim_cost.png``.

    Exit status 0, or 2 (argparse) for an unknown section.
    """
    parser = argparse.ArgumentParser(prog="python -m bench", description=(bench.__doc__ or "").splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("bench"), help="output folder (default bench/)")
    parser.add_argument("--quick", action="store_true", help="tiny sizes, no tooling timings (seconds)")
    parser.add_argument("--sections", default=",".join(SECTIONS), help=f"comma-separated subset of {SECTIONS}")
    args = parser.parse_args(argv)
    cfg = Config.quick() if args.quick else Config()
    sections = tuple(s.strip() for s in args.sections.split(",") if s.strip())
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        parser.error(f"--sections: unknown sections {', '.join(sorted(unknown))} (expected some of {SECTIONS})")
    res = run_all(cfg, sections)
    write_outputs(res, args.out)
    print(f"bench: wrote {args.out / 'results.json'} and {args.out / 'BENCH.md'} in {res['total_wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
