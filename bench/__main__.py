"""``python -m bench --out DIR [--quick] [--sections ...] [--sizes ...] [--rows ...]`` (run from the repository
root; ``make bench``)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import bench
from bench.config import Config
from bench.report import write_outputs
from bench.run import SECTIONS, run_all
from bench.throughput import ROWS


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and write ``results.json``, ``BENCH.md`` and ``sim_cost.png``.

    Exit status 0, or 2 (argparse, one line) for an unknown section or row or a malformed size.
    """
    parser = argparse.ArgumentParser(prog="python -m bench", description=(bench.__doc__ or "").splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("bench"), help="output folder (default bench/)")
    parser.add_argument("--quick", action="store_true", help="tiny sizes, no tooling timings (seconds)")
    parser.add_argument("--sections", default=",".join(SECTIONS), help=f"comma-separated subset of {SECTIONS}")
    parser.add_argument("--sizes", default="", help="comma-separated team sizes (robots, leader included) of the "
                        "simulation and throughput rows, e.g. 3,1000 (default: all of the configuration)")
    parser.add_argument("--rows", default="", help=f"comma-separated integration-alone rows, some of {ROWS} "
                        "(default: all)")
    args = parser.parse_args(argv)
    cfg = Config.quick() if args.quick else Config()
    if args.sizes.strip():
        try:
            sizes = tuple(int(v) for v in args.sizes.split(",") if v.strip())
        except ValueError:
            parser.error(f"--sizes: expected comma-separated integers, got {args.sizes!r}")
        if not sizes or min(sizes) < 2:
            parser.error(f"--sizes: team sizes must be at least 2 robots, got {args.sizes!r}")
        cfg = cfg.with_sizes(sizes)
    if args.rows.strip():
        rows = tuple(r.strip() for r in args.rows.split(",") if r.strip())
        unknown_rows = set(rows) - set(ROWS)
        if unknown_rows:
            parser.error(f"--rows: unknown rows {', '.join(sorted(unknown_rows))} (expected some of {ROWS})")
        cfg = dataclasses.replace(cfg, throughput_rows=rows)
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
