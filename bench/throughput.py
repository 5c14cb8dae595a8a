"""Section 3b, throughput: robot-steps per second of the team integration against the machine's bound.

Measured in one run: the scalar flop rate and the time of a sin+cos pair (a C micro-benchmark
built with the system compiler), the fused kernel's operation count (CasADi's instruction list
of the per-robot step), hence the bound ``threads / (flops / flop_rate + pairs * pair_time)``;
then the integration alone per backend (:data:`ROWS`: the fused kernel on every core and on
one, the ``mapaccum`` C path it replaced, flatsim's NumPy backend), wall and CPU time, and whole
runs of the kernel in a child process with its peak memory (``VmHWM``) and thread count, at
the sizes of :class:`bench.config.Config` (``python -m bench --sizes/--rows`` select some); the
cost growth from N to 10 N and the goals of issue 14 (:data:`GOAL_FULL_RUN_1000`,
:data:`GOAL_FRACTION_OF_BOUND`) with the measured fractions.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.config import Config
from bench.machine import load_average
from bench.numpy_fused import integrate_numpy_fused
from bench.simulation import formation_scenario, robots
from bench.timing import Deadline

#: integration-alone rows: the fused kernel on every core and on one, the ``mapaccum`` C path it
#: replaced, and flatsim's NumPy backend (the same laws over the whole team's arrays per stage)
#: and the kernel's own step replayed over NumPy arrays (:mod:`bench.numpy_fused`)
ROWS = ("kernel", "kernel_1_thread", "mapaccum_c", "numpy_backend", "numpy_fused")
#: goals of issue 14: robot-steps/s of the full N = 1000 run on 2 cores, and the fraction of the
#: scalar bound the kernel reaches
GOAL_FULL_RUN_1000 = 10e6
GOAL_FRACTION_OF_BOUND = 0.5

MICRO = r"""
#include <math.h>
#include <stdio.h>
#include <time.h>
static double cpu(void) { struct timespec t; clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(int argc, char** argv) {
  long n = 50000000, m = 5000000, i; int k;
  volatile double seed = 1.0;
  double a[8], s = 0, x = 0.1, t0, t_flop, t_trig;
  for (k = 0; k < 8; ++k) a[k] = seed + 0.1 * k;
  t0 = cpu();  /* 8 independent multiply-add chains: the scalar pipeline's throughput */
  for (i = 0; i < n; ++i) for (k = 0; k < 8; ++k) a[k] = a[k] * 0.999999 + 1e-7;
  t_flop = cpu() - t0;
  t0 = cpu();
  for (i = 0; i < m; ++i) { s += sin(x) + cos(x); x += 1e-3; }
  t_trig = cpu() - t0;
  for (k = 0; k < 8; ++k) s += a[k];
  printf("{\"flop_per_s\": %.6g, \"sincos_pair_s\": %.6g, \"check\": %.3g}\n", 16.0 * n / t_flop, t_trig / m, s);
  return 0;
}
"""


def micro_benchmark() -> dict[str, Any]:
    """Scalar flop rate (one core, ``-O2``, no vectorisation) and glibc's sin+cos pair time."""
    with tempfile.TemporaryDirectory(prefix="flatsim-bench-micro-") as tmp:
        src, exe = Path(tmp, "micro.c"), Path(tmp, "micro")
        src.write_text(MICRO)
        build = subprocess.run(["gcc", "-O2", "-fno-tree-vectorize", "-fno-math-errno", str(src), "-o", str(exe),
                                "-lm"], capture_output=True, text=True)
        if build.returncode != 0:
            return {"error": build.stderr.strip().splitlines()[-1:]}
        runs = [json.loads(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout)
                for _ in range(3)]
    return {"flop_per_s": float(np.median([r["flop_per_s"] for r in runs])),
            "sincos_pair_s": float(np.median([r["sincos_pair_s"] for r in runs])), "repeats": len(runs)}


def kernel_counts(n_followers: int) -> dict[str, Any]:
    """Operation counts of the fused kernel's per-robot step, per group kind of the formation."""
    from flatsim.sim.closed_loop import ClosedLoop
    from flatsim.sim.kernel import kernel_for, operation_count

    loop = ClosedLoop.of(formation_scenario(n_followers, 0.01))
    kernel = kernel_for(loop)
    if kernel is None:
        return {}
    return {f.name(): operation_count(f) for f in kernel.step_functions().values()}


def bound(micro: dict[str, Any], count: dict[str, int], threads: int) -> float | None:
    """Robot-steps per second if every step cost its flops at the scalar rate plus its sin/cos
    pairs at the measured pair time, on ``threads`` cores."""
    if "flop_per_s" not in micro or not count:
        return None
    arith = count["flops"] - count["sin"] - count["cos"]
    per_step = arith / micro["flop_per_s"] + max(count["sin"], count["cos"]) * micro["sincos_pair_s"]
    return threads / per_step


def integration_inputs(sc: Any) -> tuple[Any, ...]:
    """What :func:`flatsim.simulate.run` hands the integrators (the bumpless PID start is not
    needed for flatness followers)."""
    from flatsim.sim.closed_loop import ClosedLoop, initial_state
    from flatsim.sim.references import open_loop_signals, plan_for

    loop = ClosedLoop.of(sc)
    plan = plan_for(sc)
    half = np.linspace(0.0, sc.duration, 2 * loop.n_steps + 1)
    return loop, initial_state(loop.team), plan.eval(half, order=3), open_loop_signals(loop.team, plan, half,
                                                                                       sc.params)


def integration_case(label: str, n_followers: int, duration: float, record_dt: float) -> dict[str, Any]:
    """The integration alone (no planning, no metrics): wall and CPU time, robot-steps/s."""
    from flatsim.sim import kernel as K
    from flatsim.sim.integrators import Recording, integrate_mapaccum, integrate_numpy

    sc = formation_scenario(n_followers, duration, record_dt=record_dt)
    loop, X0, jets, nominal = integration_inputs(sc)
    threads = K.threads() if label == "kernel" else 1
    t_build = time.perf_counter()
    kernel = K.kernel_for(loop) if label.startswith("kernel") else None
    build_s = time.perf_counter() - t_build
    rec = Recording(loop.n_steps, loop.record_every, loop.team.n)
    final: dict[str, Any] = {}

    def once() -> tuple[float, float]:
        t0, c0 = time.perf_counter(), time.process_time()
        if label == "mapaccum_c":
            integrate_mapaccum(loop, X0, jets, nominal, True)
        elif label == "numpy_backend":
            integrate_numpy(loop, X0, jets, nominal)
        elif label == "numpy_fused":
            final["X"] = integrate_numpy_fused(loop, X0, jets, nominal)
        elif label.startswith("kernel") and kernel is not None:
            K.integrate_kernel(kernel, loop, X0, jets, nominal, rec.X, rec.aux, rec.steps, n_threads=threads)
        return time.perf_counter() - t0, time.process_time() - c0

    first, first_cpu = once()  # compiles (mapaccum), starts the threads, touches the recording
    # the NumPy rows are slow and have nothing to warm up: timed once
    wall, cpu = once() if first < 20.0 and not label.startswith("numpy") else (first, first_cpu)
    extra: dict[str, Any] = {}
    if label == "numpy_fused":  # the same step as the kernel: the same final state
        ref = Recording(loop.n_steps, loop.record_every, loop.team.n)
        K.integrate_kernel(K.kernel_for(loop), loop, X0, jets, nominal, ref.X, ref.aux, ref.steps)
        extra["max_difference_to_kernel"] = float(np.abs(final["X"] - ref.X[-1]).max())
    steps = robots(sc) * loop.n_steps
    return {"label": label, "followers": n_followers, "robots": robots(sc), "duration_s": duration,
            "steps": loop.n_steps, "threads": threads, "wall_s": wall, "cpu_s": cpu, "first_wall_s": first,
            "kernel_lookup_s": build_s,
            "robot_steps_per_s": steps / wall, "robot_steps_per_cpu_s": steps / cpu if cpu > 0 else None, **extra}


def full_run_case(n_followers: int, duration: float, record_dt: float, timeout: float) -> dict[str, Any]:
    """A whole ``simulate.run`` (kernel backend) in a child process: wall, CPU, peak memory."""
    code = ("import json, sys, time; from bench.simulation import formation_scenario; from flatsim import simulate; "
            "from flatsim.compiled import threads; "
            f"sc = formation_scenario({n_followers}, {duration!r}, record_dt={record_dt!r}); "
            "simulate.run(formation_scenario(2, 0.01)); "
            "t0, c0 = time.perf_counter(), time.process_time(); simulate.run(sc); "
            # VmHWM: this process's own peak; ru_maxrss survives exec and reports the parent's at fork
            "import resource; st = open('/proc/self/status').read() if sys.platform == 'linux' else ''; "
            "hwm = [int(l.split()[1]) for l in st.splitlines() if l.startswith('VmHWM:')]; "
            "rss = hwm[0] if hwm else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss; "
            "print(json.dumps({'wall_s': time.perf_counter() - t0, 'cpu_s': time.process_time() - c0, "
            "'peak_rss_gib': rss / 2**20, 'threads': threads()}))")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[1],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return {"followers": n_followers, "duration_s": duration, "error": f"timed out after {timeout:.0f} s"}
    entry: dict[str, Any] = {"followers": n_followers, "robots": n_followers + 1, "duration_s": duration,
                             "record_dt_s": record_dt, "returncode": proc.returncode}
    if proc.returncode != 0:
        entry["error"] = err.strip().splitlines()[-1:] if err.strip() else "no output"
        return entry
    t = json.loads(out.strip().splitlines()[-1])
    steps = (n_followers + 1) * int(round(duration / 0.001))
    entry.update(t, robot_steps_per_s=steps / t["wall_s"])  # peak_rss_gib: the child's own VmHWM
    return entry


def bench_throughput(cfg: Config, deadline: Deadline | None = None) -> dict[str, Any]:
    """Section 3b: the bound, integration-alone rows per backend and N, whole runs with memory."""
    from flatsim.sim.kernel import threads

    deadline = deadline or Deadline(cfg.total_budget_s)
    out: dict[str, Any] = {"load_average_start": load_average(), "threads": threads(), "cpu_count": os.cpu_count()}
    out["micro"] = micro_benchmark()
    out["kernel_operations"] = kernel_counts(10)
    follower_step = next((c for name, c in out["kernel_operations"].items() if "follower_leaf" in name), {})
    out["bound_scalar_1_core"] = bound(out["micro"], follower_step, 1)
    out["bound_scalar_all_threads"] = bound(out["micro"], follower_step, threads())
    out["integration"] = []
    for n in cfg.throughput_followers:
        for label in cfg.throughput_rows:
            if (label == "mapaccum_c" and n > cfg.throughput_mapaccum_max) or \
                    (label == "kernel_1_thread" and n > cfg.throughput_single_thread_max) or \
                    (label.startswith("numpy") and n > cfg.throughput_numpy_max):
                continue
            duration = cfg.throughput_duration if n < 50_000 else min(cfg.throughput_duration, 5.0)
            if deadline.remaining() < cfg.reserve_s + 60:
                out.setdefault("skipped", []).append({"label": label, "followers": n, "reason": "time budget"})
                continue
            out["integration"].append(integration_case(label, n, duration, cfg.throughput_record_dt(n)))
    out["full_runs"] = []
    for n, duration in cfg.full_runs:
        available = min(cfg.sim_case_budget_s, deadline.remaining() - cfg.reserve_s)
        if available < 30:
            out.setdefault("skipped", []).append({"label": "full_run", "followers": n, "reason": "time budget"})
            continue
        out["full_runs"].append(full_run_case(n, duration, cfg.throughput_record_dt(n), available))
    _ratios(out)
    out["load_average_end"] = load_average()
    return out


def _ratios(out: dict[str, Any]) -> None:
    """Each integration row against the bound, and the kernel's cost growth from N to 10 N."""
    b1, ball = out["bound_scalar_1_core"], out["bound_scalar_all_threads"]
    for c in out["integration"]:
        ref = ball if c["threads"] > 1 else b1
        c["fraction_of_scalar_bound"] = c["robot_steps_per_s"] / ref if ref else None
        if c.get("robot_steps_per_cpu_s") and b1:
            c["cpu_fraction_of_scalar_bound"] = c["robot_steps_per_cpu_s"] / b1
    kern = {c["robots"]: c["wall_s"] / c["duration_s"] for c in out["integration"] if c["label"] == "kernel"}
    out["kernel_cost_growth"] = {f"{a}->{b}": {"robots_ratio": b / a, "time_ratio": kern[b] / kern[a]}
                                 for a in kern for b in kern if 9 * a < b < 11 * a}
    full = {c["robots"]: c["wall_s"] / c["duration_s"] for c in out["full_runs"] if "wall_s" in c}
    out["full_run_cost_growth"] = {f"{a}->{b}": {"robots_ratio": b / a, "time_ratio": full[b] / full[a]}
                                   for a in full for b in full if 9 * a < b < 11 * a}
    run_1000 = next((c for c in out["full_runs"] if c.get("robots") == 1000 and "wall_s" in c), None)
    kernel_1000 = next((c for c in out["integration"] if c["label"] == "kernel" and c["robots"] == 1000), None)
    out["goals"] = {
        "full_run_1000_robot_steps_per_s": {
            "goal": GOAL_FULL_RUN_1000, "measured": run_1000["robot_steps_per_s"] if run_1000 else None,
            "threads": run_1000.get("threads") if run_1000 else None,
            "fraction": run_1000["robot_steps_per_s"] / GOAL_FULL_RUN_1000 if run_1000 else None},
        "kernel_1000_fraction_of_scalar_bound": {
            "goal": GOAL_FRACTION_OF_BOUND,
            "measured": kernel_1000.get("fraction_of_scalar_bound") if kernel_1000 else None,
            "threads": kernel_1000["threads"] if kernel_1000 else None}}
