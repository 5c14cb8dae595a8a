"""``python -m flatsim sweep``: :func:`cli` (``flatsim.__main__`` calls ``flatsim.sweep.cli(args)``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flatsim.sweep.parse import load
from flatsim.sweep.progress import clock
from flatsim.sweep.resume import run_sweep
from flatsim.sweep.summary import write_report


def cli(args: argparse.Namespace) -> int:
    """``python -m flatsim sweep SWEEP --out DIR [--workers N | --dask ADDRESS|local] [--max-runs N]``.

    Raises :class:`~flatsim.sweep.spec.SweepError` (exit 2) for a bad file or option and
    :class:`flatsim.schema.ResourceError` (exit 3) for more runs or memory than the limits.
    """
    sweep = load(args.sweep_file, max_runs=getattr(args, "max_runs", None))
    try:
        outcome = run_sweep(sweep, Path(args.out), workers=args.workers, dask=args.dask,
                            chunk_size=args.chunk_size, max_chunks=args.max_chunks, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"\n{sweep.name}: interrupted; finished chunks are kept in {args.out}/chunks: run the same command "
              "to resume", file=sys.stderr)
        return 130
    where = "dask " + args.dask if args.dask else (f"{args.workers} worker processes" if args.workers else
                                                  "in process")
    if not outcome.complete:
        print(f"{sweep.name}: stopped after {outcome.computed} new chunks ({outcome.resumed} were done before) of "
              f"{outcome.chunks}; run the same command again to resume", file=sys.stderr)
        return 0
    print(f"{sweep.name}: {outcome.runs} runs ({outcome.chunks} chunks, {outcome.resumed} resumed, "
          f"{outcome.failed_runs} with a failed controller) {where} in {outcome.seconds:.1f} s; "
          f"wrote {', '.join(f'{args.out}/{o}' for o in outcome.outputs if not o.startswith('figures/'))} "
          f"and {sum(o.startswith('figures/') for o in outcome.outputs)} figures")
    if args.report:
        note = (f"Produced by `python -m flatsim sweep {args.sweep_file} --out {args.out}"
                + (f" --workers {args.workers}" if args.workers else "") + (f" --dask {args.dask}" if args.dask else "")
                + f"` ({outcome.runs} runs; {clock(outcome.seconds)} wall time for this call, {where}"
                + (f", {outcome.resumed} of {outcome.chunks} chunks resumed from an earlier call" if outcome.resumed
                   else "") + ").")
        path = write_report(Path(args.out), Path(args.report), sweep, outcome.rows, [note])
        print(f"wrote {path}")
    return 0
