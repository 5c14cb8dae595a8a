"""Running a whole sweep into a folder, resumably: finished chunks are stored in
``OUT/chunks/`` with their fingerprint and not run again.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

from flatsim.io import write_json
from flatsim.sweep.execute import DASK_TIMEOUT, Executor, run_in_process, run_on_dask, run_on_processes
from flatsim.sweep.expansion import Chunk, chunks, expand
from flatsim.sweep.progress import Progress
from flatsim.sweep.spec import FORMAT, Sweep, SweepError
from flatsim.sweep.table import table_rows, write_outputs


def chunk_path(out: Path, chunk: Chunk) -> Path:
    """Where the result of ``chunk`` is stored in the output folder ``out``."""
    return out / "chunks" / f"chunk-{chunk.index:05d}.json"


def finished(out: Path, chunk: Chunk) -> dict | None:
    """The stored result of ``chunk`` in ``out``, or None (missing, unreadable or stale)."""
    path = chunk_path(out, chunk)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if data.get("format") != FORMAT or data.get("fingerprint") != chunk.fingerprint:
        return None
    return data


@dataclass
class Outcome:
    """What :func:`run_sweep` did."""

    runs: int
    chunks: int
    resumed: int
    computed: int
    complete: bool
    seconds: float
    run_seconds: float = 0.0
    rows: list = field(default_factory=list)
    failed_runs: int = 0
    outputs: list = field(default_factory=list)


def run_sweep(sweep: Sweep, out: Path, workers: int = 0, dask: str | None = None, chunk_size: int | None = None,
              max_chunks: int | None = None, progress: bool = True, stream=None,
              dask_processes: bool = True, dask_timeout: float = DASK_TIMEOUT) -> Outcome:
    """Run (or resume) ``sweep`` into ``out`` and write its table, figures and summary.

    Parameters
    ----------
    sweep : Sweep
        From :func:`load` or :func:`from_mapping`.
    out : Path
        Output folder; chunks already finished there (same content) are not run again.
    workers : int
        0: in process; N > 0: N local worker processes (or, with ``dask="local"``, the
        number of Dask workers).
    dask : str or None
        Address of a running ``dask.distributed`` scheduler, or ``"local"`` for a
        LocalCluster started (and stopped) here.
    chunk_size : int or None
        Runs per chunk (default: the sweep file's ``chunk_size``).
    max_chunks : int or None
        Stop after this many newly computed chunks (the rest on a later call).
    dask_processes : bool
        With ``dask="local"``: worker processes (True) or threads of this process.
    progress : bool
        Print the plan (runs, chunks, how many were done before) to ``stream`` (default
        stderr) before starting, and a progress bar while running when ``stream`` is a terminal.
    dask_timeout : float
        s to reach and identify the scheduler at ``dask`` (one-line error past it).

    Returns
    -------
    Outcome
        ``complete`` is False when ``max_chunks`` stopped it early; the table, figures and
        summary are written only when complete.
    """
    if workers < 0:
        raise SweepError(f"--workers: must be >= 0, got {workers}")
    if dask not in (None, "local") and workers:
        raise SweepError("--workers: with --dask ADDRESS the cluster decides; use --workers only with --dask local")
    if max_chunks is not None and max_chunks < 1:
        raise SweepError(f"--max-chunks: must be >= 1, got {max_chunks}")
    if chunk_size is not None and chunk_size < 1:
        raise SweepError(f"--chunk-size: must be >= 1, got {chunk_size}")
    start = time.perf_counter()
    out = Path(out)
    runs = expand(sweep)
    plan = chunks(sweep, runs, chunk_size)
    stored: dict[int, dict | None] = {c.index: finished(out, c) for c in plan}
    todo = [c for c in plan if stored[c.index] is None]
    resumed = len(plan) - len(todo)
    if max_chunks is not None:
        todo = todo[:max_chunks]
    done_runs = sum(len(c.runs) for c in plan if stored[c.index] is not None)
    if progress:
        where = "dask " + dask if dask else (f"{workers} worker processes" if workers else "in process")
        print(f"{sweep.name}: {len(runs)} runs in {len(plan)} chunks, {resumed} chunks ({done_runs} runs) done before; "
              f"running {len(todo)} chunks {where}", file=stream if stream is not None else sys.stderr, flush=True)
    bar = Progress(len(runs), done_runs, stream, progress)
    results: Executor
    if dask is not None:
        results = run_on_dask(todo, sweep, dask, workers, dask_processes, dask_timeout)
    elif workers:
        results = run_on_processes(todo, sweep, workers)
    else:
        results = run_in_process(todo, sweep)
    computed, run_seconds = 0, 0.0
    try:
        for chunk, payload in results:
            data = {"format": FORMAT, "fingerprint": chunk.fingerprint, **payload}
            write_json(chunk_path(out, chunk), data)
            stored[chunk.index] = data
            computed += 1
            run_seconds += sum(payload["seconds"])
            bar.advance(len(chunk.runs))
    finally:
        results.close()  # stops the workers (cancels what has not started) on an interrupt
        bar.close()
    complete = all(stored[c.index] is not None for c in plan)
    outcome = Outcome(len(runs), len(plan), resumed, computed, complete, 0.0, run_seconds)
    if complete:
        rows = table_rows(sweep, [row for c in plan for row in cast(dict, stored[c.index])["rows"]])
        outcome.rows = rows
        outcome.failed_runs = len({r["run"] for r in rows if r["status"] == "failed"})
        outcome.outputs = write_outputs(sweep, rows, out)
    outcome.seconds = time.perf_counter() - start
    meta = {"sweep": sweep.name, "source": sweep.source, "runs": len(runs), "chunks": len(plan),
            "chunk_size": chunk_size or sweep.chunk_size, "resumed_chunks": resumed, "computed_chunks": computed,
            "complete": complete, "executor": "dask " + dask if dask else (f"{workers} processes" if workers
                                                                          else "in process"),
            "wall_seconds": round(outcome.seconds, 3), "run_seconds_this_call": round(run_seconds, 3),
            "run_seconds_total": round(sum(sum(cast(dict, stored[c.index])["seconds"]) for c in plan
                                           if stored[c.index] is not None), 3)}
    write_json(out / "sweep.json", meta)
    return outcome
