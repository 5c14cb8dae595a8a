"""Running: one run -> its table rows (metrics per controller and robot), a chunk of runs, and
the three executors (in process, local worker processes, ``dask.distributed``).

A run that raises, or whose state goes non-finite or beyond ``diverged_above``, is
recorded (``status`` ``failed`` or ``diverged`` with its ``reason``); the sweep goes on.
"""

from __future__ import annotations

import asyncio
import copy
import math
import os
import threading
import time
import warnings
from collections.abc import Generator, Iterable
from typing import Any

import numpy as np

from flatsim import scenarios, simulate
from flatsim.metrics import formation_errors
from flatsim.sweep.expansion import Chunk
from flatsim.sweep.spec import METRICS, ROW_COLUMNS, Sweep, SweepError

#: what an executor yields: each finished chunk with its payload (``run_chunk``'s result)
Executor = Generator[tuple[Chunk, dict], None, None]


def _finite(value: Any) -> Any:
    """JSON-safe: non-finite floats become None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _torque_columns(metrics: dict) -> dict:
    """Peak commanded wheel torque and time at the torque limit (torque plant; else None)."""
    tq = metrics.get("torque")
    if not tq:
        return {"torque_peak": None, "saturated_time": None}
    return {"torque_peak": tq["max_abs"], "saturated_time": tq["saturated_time"]}


def _status(result, controller: str, diverged_above: float) -> tuple[str, str | None]:
    for robot, st in result.states[controller].items():
        bad = ~np.isfinite(st).all(axis=-1)
        if bad.any():
            return "diverged", f"non-finite state of {robot} from t = {result.time[int(np.argmax(bad))]:.4g} s"
    for robot, m in result.metrics["controllers"][controller].items():
        err = m["position_error"]["max"]
        if err > diverged_above:
            return "diverged", f"position error of {robot} reached {err:.4g} m (> diverged_above = {diverged_above} m)"
    return "ok", None


def shape_error(result, controller: str, robot: str) -> np.ndarray:
    """Distance ``(n_t,)`` of a follower from where its ``(l, phi)`` puts it about its
    leader's *true* pose (eq 27 on the simulated states, as Table 6 measures).

    Unlike ``position_error`` (against the reference the follower's controller built from
    what it received), this sees a delayed or noisy leader state: with ``(l_m, phi_m)``
    measured and ``(l, phi)`` wanted, both polar coordinates about the leader,
    ``|p - p*| = sqrt(l_m^2 + l^2 - 2 l l_m cos(phi_m - phi))``.
    """
    f = {f.name: f for f in result.scenario.followers}[robot]
    states = result.states[controller]
    dl, dphi = formation_errors(states[f.parent][:, :3], states[robot][:, :2], (f.l, f.phi))
    lm = f.l - dl  # dl = l - l_m (eq 49 sign: reference - measured)
    return np.sqrt(np.maximum(lm**2 + f.l**2 - 2 * f.l * lm * np.cos(dphi), 0.0))


def metric_rows(result, diverged_above: float) -> list[dict]:
    """One row per controller and robot of a simulated run (``ROW_COLUMNS`` + ``METRICS``)."""
    rows = []
    for ctrl in result.scenario.controllers:
        robots = result.metrics["controllers"][ctrl]
        team = result.metrics["team"][ctrl]
        followers = [r for r in robots if r != "leader"]
        finals = [robots[r]["position_error"]["final"] for r in followers]
        shapes = {r: shape_error(result, ctrl, r) for r in followers}
        status, reason = _status(result, ctrl, diverged_above)
        shared = {"formation_error_max": team.get("formation_error_max"),
                  "formation_error_rms": team.get("formation_error_rms"),
                  "formation_error_final": max(finals) if finals else None,
                  "formation_shape_error_max": max(float(np.max(e)) for e in shapes.values()) if shapes else None,
                  "formation_shape_error_final": max(float(e[-1]) for e in shapes.values()) if shapes else None,
                  "min_distance": team.get("min_distance")}
        for robot, m in robots.items():
            pos = m["position_error"]
            row = {"controller": ctrl, "robot": robot, "status": status, "reason": reason,
                   "position_error_max": pos["max"], "position_error_rms": pos["rms"],
                   "position_error_final": pos["final"]}
            shape = shapes.get(robot)
            row["shape_error_max"] = float(np.max(shape)) if shape is not None else None
            row["shape_error_final"] = float(shape[-1]) if shape is not None else None
            for what in ("distance", "bearing"):
                e = m.get(f"{what}_error")
                row[f"{what}_error_absmax"] = max(abs(e["min"]), abs(e["max"])) if e else None
                row[f"{what}_error_final"] = e["final"] if e else None
            row.update(shared)
            row.update(_torque_columns(m))
            rows.append({k: _finite(row[k]) for k in (*ROW_COLUMNS, *METRICS)})
    return rows


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    text = f"{type(exc).__name__}: {text}"
    return text if len(text) <= 300 else text[:297] + "..."


def run_one(spec: dict, backend: str = "casadi", diverged_above: float = 10.0) -> list[dict]:
    """Simulate one run (a :class:`Run` as a dict) into its table rows; never raises for
    a failing simulation: its rows carry ``status = "failed"`` and the reason."""
    sc = scenarios.from_mapping(copy.deepcopy(spec["mapping"]), source=f"{spec['study']}:{spec['run']}")
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            # a sweep records divergence per controller (status "diverged") and measures no step
            # convergence per run (its studies state their step; see docs/ROBUSTNESS.md)
            result = simulate.run(sc, backend=backend, check_step=False, check_diverged=False)
            rows = metric_rows(result, diverged_above)
    except Exception as exc:  # noqa: BLE001 (a failed run is a result, the sweep goes on)
        reason = _one_line(exc)
        robots = ["leader", *(f.name for f in sc.followers)]
        rows = [{**{k: None for k in (*ROW_COLUMNS, *METRICS)}, "controller": c, "robot": r, "status": "failed",
                 "reason": reason} for c in sc.controllers for r in robots]
    ids = {"study": spec["study"], "run": spec["run"], "repeat": spec["repeat"], "seed": spec["seed"]}
    return [{**ids, "point": spec["point"], **row} for row in rows]


def run_chunk(specs: Iterable[dict], backend: str = "casadi", diverged_above: float = 10.0) -> dict:
    """Run every run of a chunk: ``{"rows": [...], "seconds": [per run]}`` (picklable, so it
    is the task sent to worker processes and to Dask)."""
    rows, seconds = [], []
    for spec in specs:
        start = time.perf_counter()
        rows.extend(run_one(spec, backend, diverged_above))
        seconds.append(time.perf_counter() - start)
    return {"rows": rows, "seconds": seconds}


def run_in_process(todo: list[Chunk], sweep: Sweep) -> Executor:
    """Executor: the chunks one after the other in this process, ``(chunk, payload)`` each."""
    for chunk in todo:
        yield chunk, run_chunk(chunk.runs, sweep.backend, sweep.diverged_above)


#: s between a worker's checks that the sweep that started it is alive
PARENT_POLL = 0.5


def exit_with_parent(parent: int, poll: float = PARENT_POLL) -> None:
    """Worker initializer: a daemon thread that ends this process when ``parent`` is gone.

    A SIGKILLed sweep cannot stop its workers; without this they stay, blocked reading the
    task pipe. The parent is gone when this process was re-parented (``os.getppid()``
    changes): on POSIX a dead process's children are adopted by init or a subreaper.
    """
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll)
        os._exit(3)

    threading.Thread(target=watch, name="flatsim-exit-with-parent", daemon=True).start()


def run_on_processes(todo: list[Chunk], sweep: Sweep, workers: int) -> Executor:
    """Executor: the chunks on ``workers`` spawned local processes, as they finish (each
    process ends by itself if the sweep is killed, see :func:`exit_with_parent`)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("spawn")  # no fork of a process that may hold CasADi/BLAS threads
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=exit_with_parent,
                             initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(run_chunk, c.runs, sweep.backend, sweep.diverged_above): c for c in todo}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


#: s, default time to reach and identify a ``dask.distributed`` scheduler
DASK_TIMEOUT = 30.0


async def _identify(address: str, timeout: float) -> Any:
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def check_scheduler(address: str, timeout: float = DASK_TIMEOUT) -> None:
    """:class:`SweepError` (one line) unless a ``dask.distributed`` scheduler answers at ``address``
    within ``timeout`` s.

    Opens one connection and asks for the scheduler's identity under one wall-clock limit
    (``asyncio.wait_for``), so a malformed address, an unknown scheme, TLS without a
    configuration, a closed port, an HTTP server or a silent TCP peer each fail in time
    with the cause named. Skipped when called from a running event loop.
    """
    try:
        asyncio.get_running_loop()
        return
    except RuntimeError:
        pass
    try:
        reply = asyncio.run(asyncio.wait_for(_identify(address, timeout), timeout))
    except TimeoutError:
        raise SweepError(f"--dask: no dask scheduler answered at {address} within {timeout:g} s") from None
    except Exception as exc:  # noqa: BLE001 (any failure to reach it is the one-line message)
        raise SweepError(f"--dask: cannot reach a scheduler at {address}: {_one_line(exc)}") from None
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        raise SweepError(f"--dask: {address} answered, but not as a dask scheduler ({_one_line(Exception(reply))})")


def run_on_dask(todo: list[Chunk], sweep: Sweep, address: str, workers: int,
                processes: bool, timeout: float = DASK_TIMEOUT) -> Executor:
    """Executor: one task per chunk on a ``dask.distributed`` scheduler at ``address``, or on a
    LocalCluster started and stopped here (``address = "local"``; ``processes`` or threads).
    A scheduler that does not answer within ``timeout`` s is one line (:func:`check_scheduler`)."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SweepError("--dask: dask.distributed is not installed (pip install 'dask[distributed]', "
                         "or pip install -e '.[dask]' from a clone)") from None
    cluster = None
    if address == "local":
        where = {"host": "127.0.0.1"} if processes else {}  # threads talk in-process, no sockets
        cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=processes,
                               dashboard_address=None, **where)
        client = Client(cluster)
    else:
        check_scheduler(address, timeout)
        try:
            client = Client(address, timeout=timeout)
        except Exception as exc:  # noqa: BLE001 (it answered a moment ago; whatever it is now, one line)
            raise SweepError(f"--dask: cannot reach the scheduler at {address}: {_one_line(exc)}") from None
    try:
        futures = {client.submit(run_chunk, c.runs, sweep.backend, sweep.diverged_above, pure=False,
                                 key=f"flatsim-{sweep.name}-chunk{c.index}-{c.fingerprint[:12]}"): c for c in todo}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
