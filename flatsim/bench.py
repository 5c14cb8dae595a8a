"""``python -m flatsim.bench --out DIR [--quick]``: flatsim against the tools users would pick instead.

Every comparison runs side by side in one process run, so its ratios are measured under
the same conditions; absolute times are for information only.

1. **Planning**, the dissertation's rest-to-rest move (Table 4, ``T = 15 s``): the
   closed-form plan (eq 47) plus states and inputs at 1501 instants, against
   python-control ``flatsys.point_to_point`` on an equivalent unicycle ``FlatSystem`` plus
   its ``eval``, and a CasADi/IPOPT multiple-shooting solution of the same move; with the
   endpoint error of every state (heading included) of each.
2. **Model evaluation**: the generated NumPy maps against hand-written NumPy (the floor),
   and the generated CasADi functions called per robot, mapped, and compiled to C.
3. **Simulation**: formations of ``N`` followers for the thesis duration at 1 ms steps on
   each backend, and ``scipy.integrate.solve_ivp`` per robot (small ``N`` only).
4. **Tooling**: wall time of ``make derive`` (into a temporary folder) and ``make test``.

Writes ``DIR/results.json``, ``DIR/BENCH.md`` and ``DIR/sim_cost.png``. ``--quick`` runs
tiny sizes (seconds) and skips the tooling timings.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from flatsim import control, model, planning, scenarios, simulate
from flatsim._generated import numpy_model as gen
from flatsim.backend import NumpyBackend
from flatsim.params import RobotParams

ROOT = Path(__file__).resolve().parents[1]
#: Table 4: rest-to-rest from (0, 0, 0) to (1.5, 0.5, 0) in T = 15 s
START = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
GOAL = np.array([1.5, 0.5, 0.0, 0.0, 0.0])
DURATION = 15.0
STATE_NAMES = ("x", "y", "theta", "v", "omega")
#: thesis gains (section 4.4 leader, section 5.2.2 follower 1) for the fallback formation
LEADER_GAINS = {"rho0_x": 2.0, "rho1_x": 1.0, "rho0_y": 9.0, "rho1_y": 6.0}
FOLLOWER_GAINS = {"rho0_x": 3.0, "rho1_x": 2.0, "rho0_y": 8.0, "rho1_y": 5.0}
#: order of the gains expected by :func:`flatsim.control.flatness_law`
GAIN_NAMES = ("rho0_x", "rho1_x", "rho0_y", "rho1_y")


@dataclass(frozen=True)
class Config:
    """Sizes and repeat counts of one benchmark run (defaults: the full ``make bench``)."""

    plan_instants: int = 1501
    plan_repeats: int = 21
    pc_repeats: int = 5
    ipopt_intervals: int = 1500
    ipopt_repeats: int = 3
    model_batches: tuple[int, ...] = (1, 1_000, 100_000)
    model_budget_s: float = 0.3
    #: the per-robot CasADi loop costs ~0.1 ms a call: one sample at batches above this
    loop_single_above: int = 10_000
    sim_followers: tuple[int, ...] = (3, 10, 100, 1000)
    sim_duration: float = DURATION
    #: a case whose first run is shorter than this is repeated, ``sim_repeats`` runs in all
    sim_repeats: int = 3
    sim_repeat_below_s: float = 12.0
    ivp_followers: tuple[int, ...] = (3, 10)
    ivp_rtol: float = 1e-6
    ivp_atol: float = 1e-9
    #: a simulation case whose linear-in-N estimate from the last size measured exceeds this
    #: (or the time left) is not run and is reported as skipped, never extrapolated
    sim_case_budget_s: float = 240.0
    #: wall-clock budget of the whole run (make bench must finish in 15 minutes)
    total_budget_s: float = 810.0
    #: time kept back for the remaining cases and writing the outputs
    reserve_s: float = 20.0
    tooling: bool = True
    tooling_commands: dict = field(default_factory=dict)

    @classmethod
    def quick(cls) -> Config:
        """Tiny sizes for the smoke test and ``--quick`` (a few seconds in all)."""
        return cls(plan_instants=51, plan_repeats=3, pc_repeats=2, ipopt_intervals=100, ipopt_repeats=2,
                   model_batches=(1, 50), model_budget_s=0.01, loop_single_above=10, sim_followers=(2,),
                   sim_duration=0.5, sim_repeats=2, ivp_followers=(2,), ivp_rtol=1e-4, ivp_atol=1e-7, tooling=False)


# ---------------------------------------------------------------------------------------
# timing


def stats(samples: list[float]) -> dict:
    """Median, quartiles, min and max of per-call times in seconds."""
    a = np.asarray(samples, dtype=float)
    q1, med, q3 = np.percentile(a, [25, 50, 75])
    return {"median_s": float(med), "q1_s": float(q1), "q3_s": float(q3), "min_s": float(a.min()),
            "max_s": float(a.max()), "repeats": len(a)}


def measure(fn: Callable[[], object], *, repeats: int | None = None, budget_s: float = 0.3,
            min_repeats: int = 5, max_repeats: int = 51, min_sample_s: float = 2e-3,
            warmup: bool = True) -> tuple[dict, object]:
    """Time ``fn()``: median and spread over repeats, each sample of enough calls to last
    ``min_sample_s``.

    Parameters
    ----------
    fn : callable
        The measured work, no arguments.
    repeats : int, optional
        Fixed number of samples; otherwise as many as fit ``budget_s`` within
        ``[min_repeats, max_repeats]``.
    warmup : bool
        Make one untimed call first (recorded as ``first_call_s``). Turn off for work that
        is expensive and has no one-time cost to exclude.

    Returns
    -------
    stats : dict
        :func:`stats` of the per-call times, plus ``calls_per_sample`` and ``first_call_s``.
    value : object
        What the last call returned.
    """
    first = None
    if warmup:
        t0 = time.perf_counter()
        value = fn()
        first = time.perf_counter() - t0
    t0 = time.perf_counter()
    value = fn()
    single = time.perf_counter() - t0
    number = max(1, math.ceil(min_sample_s / max(single, 1e-9))) if repeats is None else 1
    if repeats is None:
        repeats = int(np.clip(budget_s / max(single * number, 1e-9), min_repeats, max_repeats))
    samples = [single] if number == 1 else []
    while len(samples) < repeats:
        t0 = time.perf_counter()
        for _ in range(number):
            value = fn()
        samples.append((time.perf_counter() - t0) / number)
    out = stats(samples)
    out.update(calls_per_sample=number, first_call_s=first)
    return out, value


def ratio(a: dict | None, b: dict | None) -> float | None:
    """``median(a) / median(b)``, None if either is missing."""
    if not a or not b or "median_s" not in a or "median_s" not in b:
        return None
    return a["median_s"] / b["median_s"]


# ---------------------------------------------------------------------------------------
# machine


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(name: str) -> str | None:
    try:
        from importlib.metadata import version

        return version(name)
    except Exception:  # noqa: BLE001 (a missing optional package is reported as None)
        return None


def machine_info() -> dict:
    """Cores, CPU model, OS, library versions and the BLAS-related environment."""
    return {
        "cpu_count": os.cpu_count(),
        "cpu_model": _cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": {n: _version(n) for n in ("numpy", "casadi", "sympy", "scipy", "control", "matplotlib")},
        "env": {k: os.environ.get(k) for k in ("OPENBLAS_CORETYPE", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
        "gcc": _gcc_version(),
        "code": _code_version(),
    }


def _code_version() -> dict:
    """The commit benchmarked and any uncommitted changes to the runtime it imports."""
    def git(*args: str) -> str:
        try:
            proc = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.TimeoutExpired):
            return ""
        return proc.stdout.strip() if proc.returncode == 0 else ""

    return {"commit": git("rev-parse", "HEAD") or None,
            "uncommitted": git("status", "--porcelain", "--", "flatsim", "generated").splitlines()}


def _gcc_version() -> str | None:
    cc = shutil.which("gcc")
    if cc is None:
        return None
    out = subprocess.run([cc, "--version"], capture_output=True, text=True)
    return out.stdout.splitlines()[0] if out.stdout else None


# ---------------------------------------------------------------------------------------
# 1. planning


def endpoint_errors(first: np.ndarray, last: np.ndarray) -> dict:
    """Absolute errors of ``[x, y, theta, v, omega]`` at ``t = 0`` and ``t = T`` against
    Table 4 (heading wrapped to ``[-pi, pi)``)."""
    out = {}
    for where, got, want in (("start", first, START), ("goal", last, GOAL)):
        err = np.abs(np.asarray(got, dtype=float) - want)
        err[2] = abs(float(planning.wrap_angle(got[2] - want[2])))
        out[where] = {n: float(e) for n, e in zip(STATE_NAMES, err, strict=True)}
    return out


def plan_flatsim(t: np.ndarray, heading_aware: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """flatsim's closed-form plan and its states ``(n, 5)`` and torques ``(n, 2)`` at ``t``.

    ``heading_aware=False`` is the dissertation's eq 47 quintic (:func:`planning.thesis_plan`),
    ``True`` the heading-aware :func:`planning.rest_to_rest`.
    """
    if heading_aware:
        traj = planning.rest_to_rest(START[:3], GOAL[:3], DURATION)
    else:
        traj = planning.thesis_plan(tuple(START[:2]), tuple(GOAL[:2]), DURATION)
    return traj.states(t)


def unicycle_flatsys():
    """The unicycle ``x' = v cos theta, y' = v sin theta, theta' = omega`` as a python-control
    ``FlatSystem`` with flat output ``(x, y)`` and flag ``z, z', z''`` (``v' = 0`` in the
    forward map, as python-control's own vehicle example does; exact at rest)."""
    import control.flatsys as fs

    def forward(x, u, params=None):
        c, s = np.cos(x[2]), np.sin(x[2])
        v, w = u
        return [np.array([x[0], v * c, -v * w * s]), np.array([x[1], v * s, v * w * c])]

    def reverse(z, params=None):
        zx, zy = z
        v = math.hypot(zx[1], zy[1])
        theta = math.atan2(zy[1], zx[1])
        w = (zx[1] * zy[2] - zy[1] * zx[2]) / v**2 if v > 0 else 0.0
        return np.array([zx[0], zy[0], theta]), np.array([v, w])

    return fs.flatsys(forward, reverse, inputs=2, states=3, name="unicycle")


def plan_python_control(sys_, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``point_to_point`` on a quintic basis (the eq 47 problem exactly) and ``eval`` at ``t``:
    states ``(3, n)`` and inputs ``(2, n)``."""
    import control.flatsys as fs

    traj = fs.point_to_point(sys_, DURATION, START[:3], [0.0, 0.0], GOAL[:3], [0.0, 0.0],
                             basis=fs.PolyFamily(6, DURATION))
    return traj.eval(t)


def plan_ipopt(n_intervals: int, params: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Multiple-shooting CasADi ``Opti``/IPOPT solution of the move on the torque model.

    States ``[x, y, theta, v, omega]`` at ``n_intervals + 1`` nodes, torques piecewise
    constant, one RK4 step of the generated CasADi ``dynamics`` per interval, minimum
    ``integral |tau|^2``, every state fixed at both ends; initial guess: the straight line
    at rest heading 0.

    Returns
    -------
    X : ndarray, shape (5, n_intervals + 1)
    U : ndarray, shape (2, n_intervals)
    info : dict
        IPOPT return status and iteration count.
    """
    import casadi as ca

    p = RobotParams().as_array() if params is None else params
    dyn = model.casadi_functions()["dynamics"]
    h = DURATION / n_intervals
    x, u = ca.SX.sym("x", 5), ca.SX.sym("u", 2)
    k1 = dyn(x, u, p)
    k2 = dyn(x + h / 2 * k1, u, p)
    k3 = dyn(x + h / 2 * k2, u, p)
    k4 = dyn(x + h * k3, u, p)
    step = ca.Function("rk4", [x, u], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    opti = ca.Opti()
    X, U = opti.variable(5, n_intervals + 1), opti.variable(2, n_intervals)
    opti.minimize(h * ca.sumsqr(U))
    opti.subject_to(X[:, 1:] == step.map(n_intervals)(X[:, :-1], U))
    opti.subject_to(X[:, 0] == START)
    opti.subject_to(X[:, -1] == GOAL)
    s = np.linspace(0.0, 1.0, n_intervals + 1)
    opti.set_initial(X[0, :], GOAL[0] * s)
    opti.set_initial(X[1, :], GOAL[1] * s)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10})
    try:
        value = opti.solve().value
    except RuntimeError:  # not converged: report the last iterate and its status
        value = opti.debug.value
    st = opti.stats()
    return (np.asarray(value(X)).reshape(5, -1), np.asarray(value(U)).reshape(2, -1),
            {"status": st.get("return_status"), "iterations": st.get("iter_count")})


def bench_planning(cfg: Config) -> dict:
    """Planning comparison (item 1): times, ratios to flatsim and endpoint errors."""
    t = np.linspace(0.0, DURATION, cfg.plan_instants)
    out: dict = {"instants": cfg.plan_instants, "duration_s": DURATION, "start": START.tolist(),
                 "goal": GOAL.tolist(), "tools": {}}
    tools = out["tools"]
    for key, heading in (("flatsim_eq47", False), ("flatsim_rest_to_rest", True)):
        st, (state, _) = measure(lambda h=heading: plan_flatsim(t, h), repeats=cfg.plan_repeats)
        tools[key] = {"time": st, "endpoint_errors": endpoint_errors(state[0], state[-1])}
    try:
        from flatsim import optimal

        st, (state, _) = measure(lambda: optimal.plan(START[:3], GOAL[:3], DURATION).states(t),
                                 repeats=cfg.plan_repeats)
        tools["flatsim_optimal"] = {"time": st, "endpoint_errors": endpoint_errors(state[0], state[-1])}
    except ImportError as exc:
        tools["flatsim_optimal"] = {"skipped": f"flatsim.optimal not available ({exc})"}
    eq47 = plan_flatsim(t)[0]
    try:
        sys_ = unicycle_flatsys()
        st, (xs, us) = measure(lambda: plan_python_control(sys_, t), repeats=cfg.pc_repeats)
        full = np.vstack([xs, us]).T
        tools["python_control"] = {
            "time": st, "endpoint_errors": endpoint_errors(full[0], full[-1]),
            "max_position_difference_to_flatsim_m": float(np.abs(full[:, :2] - eq47[:, :2]).max()),
        }
    except ImportError as exc:
        tools["python_control"] = {"skipped": f"python-control not installed ({exc})"}
    st, (X, U, info) = measure(lambda: plan_ipopt(cfg.ipopt_intervals), repeats=cfg.ipopt_repeats, warmup=False)
    tools["casadi_ipopt"] = {"time": st, "endpoint_errors": endpoint_errors(X[:, 0], X[:, -1]),
                             "intervals": cfg.ipopt_intervals, **info}
    base = tools["flatsim_eq47"]["time"]
    for entry in tools.values():
        if "time" in entry:
            entry["ratio_to_flatsim"] = ratio(entry["time"], base)
    return out


# ---------------------------------------------------------------------------------------
# 2. model evaluation


def hand_dynamics(state: np.ndarray, torque: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Hand-written NumPy torque model (eqs 20-24, as derived): ``(n,5), (n,2) -> (n,5)``."""
    m, inertia, b, d, r = p
    th, v, w = state[:, 2], state[:, 3], state[:, 4]
    tr, tl = torque[:, 0], torque[:, 1]
    j = inertia + d * d * m
    return np.stack([v * np.cos(th), v * np.sin(th), w, (d * m * r * w * w + tr + tl) / (m * r),
                     (b * (tr - tl) - d * m * r * w * v) / (r * j)], axis=-1)


def hand_flat_to_state(flat: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand-written NumPy flat map: ``(n, 4, 2)`` rows ``F..F'''`` -> state, torques."""
    m, inertia, b, d, r = p
    a1, b1 = flat[:, 1, 0], flat[:, 1, 1]
    a2, b2 = flat[:, 2, 0], flat[:, 2, 1]
    a3, b3 = flat[:, 3, 0], flat[:, 3, 1]
    s2 = a1 * a1 + b1 * b1
    v = np.sqrt(s2)
    cross = a1 * b2 - a2 * b1
    dot = a1 * a2 + b1 * b2
    w = cross / s2
    v_dot = dot / v
    w_dot = (a1 * b3 - a3 * b1) / s2 - 2 * cross * dot / (s2 * s2)
    t_sum = m * r * (v_dot - d * w * w)
    t_diff = r / b * ((inertia + d * d * m) * w_dot + d * m * w * v)
    state = np.stack([flat[:, 0, 0], flat[:, 0, 1], np.arctan2(b1, a1), v, w], axis=-1)
    return state, np.stack([(t_sum + t_diff) / 2, (t_sum - t_diff) / 2], axis=-1)


def hand_state_to_flat(state: np.ndarray, torque: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Hand-written NumPy inverse flat map: state, torques -> ``(n, 3, 2)`` rows ``F, F', F''``."""
    m, _, _, d, r = p
    c, s = np.cos(state[:, 2]), np.sin(state[:, 2])
    v, w = state[:, 3], state[:, 4]
    v_dot = (torque[:, 0] + torque[:, 1]) / (m * r) + d * w * w
    vw = v * w
    return np.stack([state[:, :2], np.stack([v * c, v * s], axis=-1),
                     np.stack([v_dot * c - vw * s, v_dot * s + vw * c], axis=-1)], axis=1)


MODEL_FUNCTIONS = ("dynamics", "flat_to_state", "state_to_flat")


def model_inputs(n: int, seed: int = 8) -> dict:
    """Random states, torques and flat jets (speed away from 0) for ``n`` robots, in both
    layouts: NumPy ``(n, ...)`` and CasADi column blocks ``(rows, n)`` / ``(4, 2 n)``."""
    rng = np.random.default_rng(seed)
    state = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-np.pi, np.pi, n),
                             rng.uniform(0.2, 2.0, n), rng.uniform(-2, 2, n)])
    torque = rng.uniform(-0.5, 0.5, (n, 2))
    flat = rng.uniform(-1, 1, (n, 4, 2))
    flat[:, 1] += np.sign(flat[:, 1]) * 0.3
    return {"state": state, "torque": torque, "flat": flat, "stateT": np.ascontiguousarray(state.T),
            "torqueT": np.ascontiguousarray(torque.T),
            "flatT": np.ascontiguousarray(flat.transpose(1, 0, 2).reshape(4, 2 * n))}


def normalise(name: str, label: str, value, n: int) -> np.ndarray:
    """Any implementation's output of ``name`` as one ``(n, k)`` array, for the agreement check."""
    if label == "casadi_loop":
        return np.stack([np.concatenate([np.ravel(np.asarray(o)) for o in (r if isinstance(r, tuple) else (r,))])
                         for r in value])
    parts = value if isinstance(value, tuple) else (value,)
    parts = tuple(o.full() if hasattr(o, "full") else o for o in parts)
    if label.startswith("numpy"):
        return np.concatenate([np.asarray(o).reshape(n, -1) for o in parts], axis=1)
    if name == "state_to_flat":  # CasADi (3, 2 n): robot i in columns 2 i, 2 i + 1
        return np.asarray(parts[0]).reshape(3, n, 2).transpose(1, 0, 2).reshape(n, 6)
    return np.concatenate([np.asarray(o) for o in parts], axis=0).T


def numpy_variants(name: str, data: dict, p: np.ndarray) -> dict[str, Callable[[], object]]:
    """The hand-written, generated and public-API NumPy evaluations of ``name``."""
    hand = {"dynamics": hand_dynamics, "flat_to_state": hand_flat_to_state, "state_to_flat": hand_state_to_flat}
    args = (data["flat"],) if name == "flat_to_state" else (data["state"], data["torque"])
    return {
        "numpy_hand": lambda: hand[name](*args, p),
        "numpy_generated": lambda: getattr(gen, name)(*args, p),
        "numpy_flatsim_model": lambda: getattr(model, name)(*args, p),
    }


def compile_c(functions: list, workdir: Path) -> tuple[dict, float]:
    """Generate C for CasADi ``functions``, build one shared library with gcc, load it.

    Returns ``({name: casadi.external}, seconds to generate and compile)``.
    """
    import casadi as ca

    t0 = time.perf_counter()
    gen_c = ca.CodeGenerator("bench_model.c", {"with_header": False})
    for f in functions:
        gen_c.add(f)
    gen_c.generate(str(workdir) + os.sep)
    lib = workdir / "bench_model.so"
    subprocess.run(["gcc", "-O3", "-fPIC", "-shared", str(workdir / "bench_model.c"), "-o", str(lib), "-lm"],
                   check=True, capture_output=True)
    loaded = {f.name(): ca.external(f.name(), str(lib)) for f in functions}
    return loaded, time.perf_counter() - t0


def mapped_function(name: str, n: int):
    """The generated CasADi ``name`` mapped over ``n`` robots (serial), parameters shared."""
    f = model.casadi_functions()[name]
    return f.map(f"{name}_map{n}", "serial", n, [f.n_in() - 1], [])


def casadi_variants(name: str, data: dict, p: np.ndarray, compiled: dict | None) -> dict[str, Callable[[], object]]:
    """Per-robot calls (interpreted), one mapped call in the virtual machine, and the
    compiled mapped call; the mapped ones from and to NumPy, and with CasADi ``DM``
    arguments made beforehand and results left as ``DM`` (``_dm``: the evaluation alone)."""
    import casadi as ca

    f = model.casadi_functions()[name]
    n = data["state"].shape[0]
    if name == "flat_to_state":
        per_robot = [(data["flat"][i],) for i in range(n)]
        block = (data["flatT"],)
    else:
        per_robot = [(data["state"][i], data["torque"][i]) for i in range(n)]
        block = (data["stateT"], data["torqueT"])
    block_dm = tuple(ca.DM(b) for b in block)
    p_dm = ca.DM(p)

    def full(out):
        return tuple(o.full() for o in out) if isinstance(out, tuple) else out.full()

    vm = mapped_function(name, n)
    out = {"casadi_loop": lambda: [full(f(*a, p)) for a in per_robot],
           "casadi_map": lambda: full(vm(*block, p)),
           "casadi_map_dm": lambda: vm(*block_dm, p_dm)}
    if compiled is not None:
        fc = compiled[vm.name()]
        out["casadi_c"] = lambda: full(fc(*block, p))
        out["casadi_c_dm"] = lambda: fc(*block_dm, p_dm)
    return out


def bench_model(cfg: Config) -> dict:
    """Model-evaluation comparison (item 2): per-call times and ratios to hand-written NumPy."""
    p = RobotParams().as_array()
    out: dict = {"batches": list(cfg.model_batches), "functions": {}}
    with tempfile.TemporaryDirectory(prefix="flatsim-bench-") as tmp:
        try:
            mapped = [mapped_function(name, n) for name in MODEL_FUNCTIONS for n in cfg.model_batches]
            compiled, seconds = compile_c(mapped, Path(tmp))
            out["compile_s"] = seconds
        except (OSError, subprocess.CalledProcessError) as exc:
            compiled = None
            out["compile_s"] = None
            out["compile_error"] = str(exc)
        for name in MODEL_FUNCTIONS:
            out["functions"][name] = {str(n): _model_case(cfg, name, n, p, compiled) for n in cfg.model_batches}
    return out


def _model_case(cfg: Config, name: str, n: int, p: np.ndarray, compiled: dict | None) -> dict:
    data = model_inputs(n)
    variants = {**numpy_variants(name, data, p), **casadi_variants(name, data, p, compiled)}
    reference = normalise(name, "numpy_generated", variants["numpy_generated"](), n)
    case: dict = {}
    for label, fn in variants.items():
        if label == "casadi_loop" and n > cfg.loop_single_above:
            st, value = measure(fn, repeats=1, warmup=False)
        else:
            st, value = measure(fn, budget_s=cfg.model_budget_s)
        got = normalise(name, label, value, n)
        case[label] = {"time": st, "max_abs_difference": float(np.max(np.abs(got - reference)))}
    for entry in case.values():
        entry["ratio_to_numpy_hand"] = ratio(entry["time"], case["numpy_hand"]["time"])
    return case


# ---------------------------------------------------------------------------------------
# 3. simulation


def formation_scenario(n_followers: int, duration: float = DURATION, record_dt: float | None = 0.01,
                       spacing: float = 0.5):
    """A leader and ``n_followers`` flatness-controlled followers on it, on the Table 4 move.

    Uses :func:`flatsim.scenarios.formation` (grid shape, leader topology) when the package
    has it, else builds a grid behind the leader through ``from_mapping`` (distinct
    ``(l, phi)``, each follower 2 cm off its reference, follower 1's gains of section 5.2.2).
    A ``duration`` below the thesis's 15 s scales the move with it (same speeds), so tiny
    smoke runs stay well posed. ``record_dt`` is passed on where the scenario supports it.
    """
    goal = [GOAL[0] * duration / DURATION, GOAL[1] * duration / DURATION, GOAL[2]]
    leader = {"start": START[:3].tolist(), "goal": goal, "planner": "quintic", "controller": "flatness",
              "flatness": dict(LEADER_GAINS)}
    fields = {f.name for f in dataclasses.fields(scenarios.Scenario)}
    extra = {"record_dt": record_dt} if record_dt is not None and "record_dt" in fields else {}
    if hasattr(scenarios, "formation"):
        return scenarios.formation(n_followers, shape="grid", spacing=spacing, topology="leader",
                                   controller="flatness", duration=duration, leader=leader, **extra)
    cols = math.ceil(math.sqrt(n_followers + 1))
    followers = []
    for k in range(n_followers):
        row, col = divmod(k + 1, cols)
        fwd, left = -spacing * (row + 0.5), spacing * (col - (cols - 1) / 2)
        followers.append({"name": f"follower{k + 1}", "l": math.hypot(fwd, left), "phi": math.atan2(-left, -fwd),
                          "start": [fwd + 0.02, left - 0.02, 0.0], "flatness": dict(FOLLOWER_GAINS)})
    return scenarios.from_mapping({"name": f"formation{n_followers}", "duration": duration, "dt": 0.001,
                                   "controllers": ["flatness"], "leader": leader, "followers": followers, **extra})


def sim_variants() -> dict[str, dict]:
    """``{label: run() keyword arguments}`` for every backend :func:`simulate.run` offers; the
    first is the reference of the ratios."""
    params = inspect.signature(simulate.run).parameters
    if "compiled" in params:
        return {"casadi_c": {"backend": "casadi", "compiled": True},
                "casadi_vm": {"backend": "casadi", "compiled": False}, "numpy": {"backend": "numpy"}}
    return {"casadi": {"backend": "casadi"}, "numpy": {"backend": "numpy"}}


def _robots(sc) -> int:
    return 1 + len(sc.followers)


def ivp_team(sc, t_eval: np.ndarray, rtol: float, atol: float) -> tuple[dict, dict]:
    """The scenario with ``scipy.integrate.solve_ivp`` (RK45) per robot, as a user would
    write it: the leader first (dense output), then each follower against it.

    Each robot's right-hand side is the same closed-loop law as flatsim's (flatness law,
    broadcast, eqs 28-30) on one-element NumPy columns. Returns ``({robot: (n_t, 4)}, info)``.
    """
    from scipy.integrate import solve_ivp

    B = NumpyBackend()
    plan = simulate.plan_for(sc)
    eps = np.array([sc.epsilon])

    def one(value) -> np.ndarray:
        return np.array([value], dtype=float)

    def law(z, ref, gains):
        pose, v = [one(z[0]), one(z[1]), one(z[2])], one(z[3])
        g = [one(gains[k]) for k in GAIN_NAMES]
        return pose, v, control.flatness_law(B, pose, v, ref, g, eps)

    def plan_ref(t):
        rows = plan.eval(t, order=3)[0]
        return [[one(rows[k, 0]), one(rows[k, 1])] for k in range(4)]

    def leader_rate(t, z):
        _, _, fo = law(z, plan_ref(t), sc.leader.flatness)
        return [z[3] * math.cos(z[2]), z[3] * math.sin(z[2]), fo.omega[0], fo.u_bar[0]]

    T = sc.duration
    lead = solve_ivp(leader_rate, (0.0, T), [*sc.leader.start, 0.0], rtol=rtol, atol=atol, t_eval=t_eval,
                     dense_output=True)
    states = {"leader": lead.y.T}
    nfev = lead.nfev
    for f in sc.followers:
        if f.parent != "leader":
            raise ValueError("ivp_team: only followers of the leader are supported")

        def rate(t, z, f=f):
            pose, v, fo = law(lead.sol(t), plan_ref(t), sc.leader.flatness)
            rows, head = control.broadcast(B, pose, v, fo.u_bar, fo.omega, fo.u_bar_dot, fo.omega_dot)
            ref = B.call("formation_reference", rows, head, [one(f.l), one(f.phi)])
            _, _, fo = law(z, ref, f.flatness)
            return [z[3] * math.cos(z[2]), z[3] * math.sin(z[2]), fo.omega[0], fo.u_bar[0]]

        sol = solve_ivp(rate, (0.0, T), [*f.start, 0.0], rtol=rtol, atol=atol, t_eval=t_eval)
        states[f.name] = sol.y.T
        nfev += sol.nfev
    return states, {"nfev": int(nfev), "rtol": rtol, "atol": atol, "method": "RK45"}


def _position_difference(states: dict, result) -> float:
    """Max position difference (m) between a per-robot solution and a flatsim result."""
    ref = result.states[result.primary]
    return float(max(np.abs(s[:, :2] - ref[name][:, :2]).max() for name, s in states.items()))


def _final_error(result) -> float | None:
    """Largest distance of a follower from its reference at the final time (a sanity check)."""
    if result is None:
        return None
    ctrl = result.primary
    errs = [float(np.hypot(*(result.states[ctrl][r][-1, :2] - result.references[ctrl][r][-1])))
            for r in result.references[ctrl] if r != "leader"]
    return max(errs) if errs else 0.0


def _sim_entry(sc, st: dict, label: str, **extra) -> dict:
    steps = int(round(sc.duration / sc.dt))
    robots = _robots(sc)
    return {"label": label, "followers": len(sc.followers), "robots": robots, "duration_s": sc.duration,
            "dt_s": sc.dt, "steps": steps, "record_dt_s": getattr(sc, "record_dt", None), "time": st,
            "robot_steps_per_s": robots * steps / st["median_s"], "wall_per_sim_s": st["median_s"] / sc.duration,
            **extra}


class Deadline:
    """Wall-clock budget of the whole run; the simulation cases check it before starting."""

    def __init__(self, seconds: float):
        self.end = time.perf_counter() + seconds

    def remaining(self) -> float:
        return self.end - time.perf_counter()


def bench_simulation(cfg: Config, deadline: Deadline | None = None) -> dict:
    """Simulation comparison (item 3): wall time and robot-steps per second per backend and N."""
    deadline = deadline or Deadline(cfg.total_budget_s)
    out: dict = {"cases": [], "skipped": [], "variants": sim_variants()}
    old_cache = os.environ.get("FLATSIM_CACHE")
    with tempfile.TemporaryDirectory(prefix="flatsim-bench-cache-") as cache:
        os.environ["FLATSIM_CACHE"] = cache  # the compiled variant starts from an empty cache
        try:
            _simulate_sizes(cfg, out, deadline)
        finally:
            if old_cache is None:
                os.environ.pop("FLATSIM_CACHE", None)
            else:
                os.environ["FLATSIM_CACHE"] = old_cache
    _sim_ratios(out["cases"], next(iter(out["variants"])))
    return out


def _simulate_sizes(cfg: Config, out: dict, deadline: Deadline) -> None:
    """Every backend over the sizes in increasing N, the fast ones first (so a tight budget
    drops the slow backend's large cases, not the others'), solve_ivp after the CasADi ones."""
    labels = [k for k in out["variants"] if k != "numpy"] + ["solve_ivp"] + [k for k in out["variants"] if k == "numpy"]
    base = next(iter(out["variants"]))
    history: dict[str, list[tuple[int, float]]] = {}  # label -> [(robots, wall s per simulated s)]
    references: dict[int, object] = {}
    for label in labels:
        for n in cfg.ivp_followers if label == "solve_ivp" else cfg.sim_followers:
            sc = formation_scenario(n, cfg.sim_duration)
            skip = _skip_reason(cfg, history.get(label, []), _robots(sc), sc.duration, deadline)
            if skip:
                out["skipped"].append({"label": label, "followers": n, "duration_s": sc.duration, "reason": skip})
                continue
            if label == "solve_ivp":
                entry = _ivp_case(cfg, sc, references.get(n))
            else:
                kwargs = out["variants"][label]
                st, result = _timed_runs(lambda sc=sc, kw=kwargs: simulate.run(sc, **kw), cfg)
                entry = _sim_entry(sc, st, label, run_kwargs=kwargs, final_max_error_m=_final_error(result))
                if label == base and n in cfg.ivp_followers:
                    references[n] = result
                del result
            out["cases"].append(entry)
            history.setdefault(label, []).append((_robots(sc), entry["time"]["min_s"] / sc.duration))


def _timed_runs(fn: Callable[[], object], cfg: Config) -> tuple[dict, object]:
    """Run once; repeat up to ``cfg.sim_repeats`` times in all if the first run was short."""
    t0 = time.perf_counter()
    value = fn()
    samples = [time.perf_counter() - t0]
    if samples[0] < cfg.sim_repeat_below_s:
        for _ in range(cfg.sim_repeats - 1):
            t0 = time.perf_counter()
            value = fn()
            samples.append(time.perf_counter() - t0)
    st = stats(samples)
    st["first_s"] = samples[0]
    return st, value


def estimate_seconds(history: list[tuple[int, float]], robots: int, duration: float) -> float | None:
    """Rough cost of a case, only to decide whether to run it: affine in robots through the
    last two sizes measured (slope >= 0), proportional to robots from a single one."""
    if not history:
        return None
    r1, c1 = history[-1]
    if len(history) == 1:
        return c1 * duration * robots / r1
    r0, c0 = history[-2]
    slope = max(0.0, (c1 - c0) / (r1 - r0)) if r1 != r0 else 0.0
    return (c1 + slope * (robots - r1)) * duration


def _skip_reason(cfg: Config, history: list[tuple[int, float]], robots: int, duration: float,
                 deadline: Deadline) -> str | None:
    """Why a case is not run (its estimated cost exceeds the per-case budget or the time
    left), or None. Only decides; no estimate is reported as a result."""
    estimate = estimate_seconds(history, robots, duration)
    available = min(cfg.sim_case_budget_s, deadline.remaining() - cfg.reserve_s)
    if estimate is None or estimate <= available:
        return None
    r, c = history[-1]
    return (f"not run: {r} robots took {c * duration:.0f} s, so {robots} robots would take roughly "
            f"{estimate:.0f} s > {max(available, 0):.0f} s available")


def _ivp_case(cfg: Config, sc, reference) -> dict:
    """solve_ivp per robot on the scenario, outputs on the reference result's time grid."""
    if reference is not None:
        t_eval = reference.time
    else:
        t_eval = np.linspace(0.0, sc.duration, int(round(sc.duration / (sc.record_dt or sc.dt))) + 1)
    st, (states, info) = _timed_runs(lambda: ivp_team(sc, t_eval, cfg.ivp_rtol, cfg.ivp_atol), cfg)
    extra = dict(info, outputs=len(t_eval))
    if reference is not None:
        extra["max_position_difference_to_reference_m"] = _position_difference(states, reference)
    return _sim_entry(sc, st, "solve_ivp", **extra)


def _sim_ratios(cases: list[dict], base_label: str) -> None:
    """Each case's wall time per simulated second relative to ``base_label`` at the same N."""
    base = {c["followers"]: c["wall_per_sim_s"] for c in cases if c["label"] == base_label}
    for c in cases:
        b = base.get(c["followers"])
        c["ratio_to_base"] = c["wall_per_sim_s"] / b if b else None
        c["base"] = base_label


# ---------------------------------------------------------------------------------------
# 4. tooling


def default_tooling_commands(tmp: Path) -> dict[str, list[str]]:
    """``make derive`` (its command, into ``tmp`` so ``generated/`` is left alone) and
    ``make test``."""
    return {"make derive": [sys.executable, "-m", "derive", "--out", str(tmp)], "make test": ["make", "test"]}


def summary_line(output: str) -> str:
    """The pytest/derive summary line of a command's output, else its last line (300 chars)."""
    lines = [ln.strip() for ln in output.strip().splitlines() if ln.strip() and not ln.startswith("make[")]
    for ln in reversed(lines):
        if re.search(r"\b(passed|failed|error|errors|wrote)\b", ln):
            return ln.strip("= ")[:300]
    return (lines[-1] if lines else "")[:300]


def bench_tooling(commands: dict[str, list[str]]) -> dict:
    """Wall time and exit status of each command, run once from the repository root."""
    out = {}
    for label, cmd in commands.items():
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        out[label] = {"command": " ".join(cmd), "time": stats([wall]), "returncode": proc.returncode,
                      "last_line": summary_line(proc.stdout + proc.stderr)}
    return out


# ---------------------------------------------------------------------------------------
# report


SECTIONS = ("planning", "model", "tooling", "simulation")


def run_all(cfg: Config, sections: tuple[str, ...] = SECTIONS) -> dict:
    """Every requested section in this process (simulation last: it fills the time left).

    Returns the results as a JSON-ready dict.
    """
    t0 = time.perf_counter()
    deadline = Deadline(cfg.total_budget_s)
    res: dict = {"generated": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"), "machine": machine_info(),
                 "config": _jsonable(asdict(cfg)), "section_wall_s": {}}
    for name in sorted(sections, key=SECTIONS.index):
        res.setdefault("load_average_at_start", {})[name] = _load_average()
        s0 = time.perf_counter()
        if name == "planning":
            res[name] = bench_planning(cfg)
        elif name == "model":
            res[name] = bench_model(cfg)
        elif name == "simulation":
            res[name] = bench_simulation(cfg, deadline)
        elif not cfg.tooling:
            res[name] = {"skipped": "tooling timings off (--quick)"}
        else:
            with tempfile.TemporaryDirectory(prefix="flatsim-bench-derive-") as tmp:
                res[name] = bench_tooling(cfg.tooling_commands or default_tooling_commands(Path(tmp)))
        res["section_wall_s"][name] = time.perf_counter() - s0
        print(f"bench: {name} done in {time.perf_counter() - s0:.1f} s", flush=True)
    res["total_wall_s"] = time.perf_counter() - t0
    return res


def _load_average() -> list[float] | None:
    """1, 5 and 15 minute load averages (other work on the machine shows up here)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _fmt_t(st: dict | None) -> str:
    if not st:
        return "-"
    def one(s: float) -> str:
        if s >= 1:
            return f"{s:.2f} s"
        if s >= 1e-3:
            return f"{s * 1e3:.2f} ms"
        return f"{s * 1e6:.1f} us"
    spread = f" [{one(st['q1_s'])}, {one(st['q3_s'])}]" if st["repeats"] > 1 else " (1 run)"
    return one(st["median_s"]) + spread


def _fmt_r(r: float | None) -> str:
    if r is None:
        return "-"
    return f"{r:.3g}x" if r < 100 else f"{r:,.0f}x"


def _fmt_e(e: float) -> str:
    return "0" if e == 0 else f"{e:.1e}"


def summary_rows(res: dict) -> list[tuple[str, str, str]]:
    """``(comparison, ratio, meaning)``: the headline ratios of every section."""
    rows = []
    tools = res.get("planning", {}).get("tools", {})
    for key, what in (("python_control", "python-control point_to_point + eval"),
                      ("casadi_ipopt", "CasADi/IPOPT multiple shooting"),
                      ("flatsim_rest_to_rest", "flatsim heading-aware rest_to_rest"),
                      ("flatsim_optimal", "flatsim optimal.plan (min jerk, IPOPT)")):
        if tools.get(key, {}).get("ratio_to_flatsim") is not None:
            rows.append((f"planning: {what} / flatsim eq 47 plan", _fmt_r(tools[key]["ratio_to_flatsim"]),
                         "time ratio, >1: flatsim faster"))
    fns = res.get("model", {}).get("functions", {})
    for name, cases in fns.items():
        for label in ("numpy_generated", "casadi_loop", "casadi_map", "casadi_c", "casadi_c_dm"):
            cells = [f"{int(n):,}: {_fmt_r(case[label]['ratio_to_numpy_hand'])}" for n, case in cases.items()
                     if label in case]
            if cells:
                rows.append((f"model `{name}`: {label} / hand-written NumPy, by batch", ", ".join(cells),
                             "time ratio, 1 = the NumPy floor"))
    sim = res.get("simulation", {})
    order = [*sim.get("variants", {}), "solve_ivp"]
    for c in sorted(sim.get("cases", []), key=lambda c: (c["followers"], order.index(c["label"]))):
        if c["label"] != c["base"] and c.get("ratio_to_base") is not None:
            rows.append((f"simulation N={c['followers']}: {c['label']} / {c['base']}", _fmt_r(c["ratio_to_base"]),
                         f"wall time per simulated second, >1: {c['base']} faster"))
    return rows


def render_markdown(res: dict) -> str:
    """BENCH.md: machine, the summary of ratios, then one table per comparison."""
    m = res["machine"]
    v = m["versions"]
    lines = [
        "# flatsim benchmarks",
        "",
        f"Generated by `make bench` (`python -m flatsim.bench`) at {res['generated']}, "
        f"total {res.get('total_wall_s', 0):.0f} s. All ratios are measured in this one process run; "
        "absolute times are for information. Times are medians with the interquartile range in brackets.",
        "",
        f"Machine: {m['cpu_count']} cores, {m['cpu_model']}, {m['platform']}; Python {m['python']}, "
        + ", ".join(f"{k} {val}" for k, val in v.items() if val) + f"; {m.get('gcc') or 'no gcc'}; "
        + (", ".join(f"{k}={val}" for k, val in m["env"].items() if val is not None) or "OPENBLAS_CORETYPE unset")
        + ".",
        "",
        f"Code: commit {str((m.get('code') or {}).get('commit'))[:12]}"
        + (f" with uncommitted changes to {len(m['code']['uncommitted'])} runtime files"
           if (m.get("code") or {}).get("uncommitted") else "") + ". Load average (1 min) at the start of "
        "each section, from other work on the machine: "
        + ", ".join(f"{k} {v[0]:.2f}" for k, v in res.get("load_average_at_start", {}).items() if v) + ".",
        "",
        "## Ratios",
        "",
        "| comparison | ratio | meaning |",
        "|---|---|---|",
        *[f"| {a} | {b} | {c} |" for a, b, c in summary_rows(res)],
        "",
    ]
    for section, render in (("planning", _md_planning), ("model", _md_model), ("simulation", _md_simulation),
                            ("tooling", _md_tooling)):
        if section in res:
            lines += render(res[section])
    return "\n".join(lines) + "\n"


def _md_planning(p: dict) -> list[str]:
    labels = {"flatsim_eq47": "flatsim eq 47 quintic (`thesis_plan` + `states`)",
              "flatsim_rest_to_rest": "flatsim heading-aware `rest_to_rest` + `states`",
              "flatsim_optimal": "flatsim `optimal.plan` (Bernstein, min jerk, IPOPT) + `states`",
              "python_control": "python-control `point_to_point` (quintic basis) + `eval`",
              "casadi_ipopt": "CasADi Opti/IPOPT multiple shooting"}
    out = ["## 1. Planning: Table 4 rest-to-rest move, T = 15 s", "",
           f"Plan plus states and inputs at {p['instants']} instants. Endpoint errors: the larger of "
           "|planned - required| at t = 0 and at t = T, per state (heading wrapped to [-pi, pi)); both are in "
           "results.json.", "",
           "| tool | time / flatsim | time | x | y | theta | v | omega |", "|---|---|---|---|---|---|---|---|"]
    for key, e in p["tools"].items():
        if "time" not in e:
            out.append(f"| {labels.get(key, key)} | - | {e.get('skipped', '')} | | | | | |")
            continue
        ee = e["endpoint_errors"]
        g = {n: max(ee["start"][n], ee["goal"][n]) for n in STATE_NAMES}
        out.append(f"| {labels.get(key, key)} | {_fmt_r(e['ratio_to_flatsim'])} | {_fmt_t(e['time'])} | "
                   + " | ".join(_fmt_e(g[n]) for n in STATE_NAMES) + " |")
    ip = p["tools"].get("casadi_ipopt", {})
    pc = p["tools"].get("python_control", {})
    out += ["", f"IPOPT: {ip.get('intervals')} intervals (one RK4 step each, so its nodes are the "
            f"{p['instants']} instants), status {ip.get('status')}, {ip.get('iterations')} iterations, "
            "minimum integral of squared torque on the torque model, every state fixed at both ends.",
            f"python-control's plan is the same quintic (positions agree with flatsim's to "
            f"{pc.get('max_position_difference_to_flatsim_m', float('nan')):.1e} m); its heading and yaw rate "
            "at the rest instants are arctan2 and cross/|F'|^2 of round-off (F' = 0 there), whereas flatsim "
            "evaluates the exact limits. The eq 47 plan itself is a straight line, so its heading is the "
            "line's direction (0.32 rad) at both ends: the dissertation's planner does not meet the Table 4 "
            "headings; `rest_to_rest` does.", ""]
    return out


def _md_model(mdl: dict) -> list[str]:
    batches = mdl["batches"]
    out = ["## 2. Model evaluation", "",
           "Time per call for a batch of robots, ratio to hand-written NumPy of the same formulas (the "
           "floor). `numpy_generated`: `generated/numpy_model.py`; `numpy_flatsim_model`: the public "
           "`flatsim.model` wrappers (shape checks included); `casadi_loop`: the generated CasADi Function "
           "called once per robot from Python (interpreted); `casadi_map`: one call of the Function mapped "
           "over the batch (`Function.map`, CasADi's virtual machine); `casadi_c`: the same mapped function "
           "generated as C, compiled with gcc -O3 and loaded with `casadi.external` (generation and "
           f"compilation once, {mdl.get('compile_s') or 0:.1f} s, not included). These three take NumPy "
           "arrays in CasADi's column layout (prepared outside the timing) and return NumPy arrays; the "
           "`_dm` rows are the same calls with `DM` arguments made beforehand and `DM` results, i.e. without "
           "the NumPy conversions. `max abs diff`: largest difference to `numpy_generated` over the batch.",
           ""]
    for name, cases in mdl["functions"].items():
        out += [f"### `{name}`", "",
                "| implementation | " + " | ".join(f"ratio @ {n:,}" for n in batches) + " | "
                + " | ".join(f"time @ {n:,}" for n in batches) + " | max abs diff |",
                "|---|" + "---|" * (2 * len(batches) + 1)]
        labels = list(next(iter(cases.values())).keys())
        for label in labels:
            cells = [cases[str(n)].get(label) for n in batches]
            diff = max(c["max_abs_difference"] for c in cells if c)
            out.append(f"| {label} | " + " | ".join(_fmt_r(c["ratio_to_numpy_hand"]) if c else "-" for c in cells)
                       + " | " + " | ".join(_fmt_t(c["time"]) if c else "-" for c in cells)
                       + f" | {_fmt_e(diff)} |")
        out.append("")
    return out


def _md_simulation(s: dict) -> list[str]:
    base = next(iter(s["variants"]), "casadi")
    out = ["## 3. Simulation: formations of N followers on the leader, 1 ms RK4 steps", "",
           "Flatness-controlled followers on a grid behind the leader (leader topology) over the whole "
           "Table 4 move (15 s, 15,000 steps), states recorded every 10 ms. `casadi_c`: "
           "`simulate.run(backend=\"casadi\", compiled=True)` (RK4 under `mapaccum`, compiled to C; the first "
           "run starts from an empty compile cache); `casadi_vm`: the same in CasADi's virtual machine "
           "(`compiled=False`); `numpy`: the Python-stepped NumPy backend; `solve_ivp`: scipy RK45 per robot "
           "(the leader first, then each follower against the leader's dense output) with the same control "
           "laws, at the tolerances shown, outputs on the same grid, small N only. Wall time is the whole "
           "`run()` (model build, integration, metrics). Ratios are wall time per simulated second against "
           f"`{base}` at the same N, medians over the runs (min-max in brackets when repeated). Every number "
           "is measured; cases that would not fit the time budget are listed as not run, not extrapolated.",
           "", f"| N followers | backend | ratio to {base} | wall time | runs | robot-steps/s | "
           "final max error (m) | notes |", "|---|---|---|---|---|---|---|---|"]
    order = [*s["variants"], "solve_ivp"]
    for c in sorted(s["cases"], key=lambda c: (c["followers"], order.index(c["label"]))):
        note = ""
        if c["label"] == "solve_ivp":
            diff = c.get("max_position_difference_to_reference_m")
            note = (f"rtol {c['rtol']:g}, atol {c['atol']:g}, {c['nfev']:,} right-hand-side calls"
                    + ("" if diff is None else f"; max position difference to {base}: {diff:.1e} m"))
        elif c["label"].endswith("_c") and c["time"]["repeats"] > 1:
            note = f"first run {c['time']['first_s']:.2f} s"
        fe = c.get("final_max_error_m")
        t = c["time"]
        wall = f"{t['median_s']:.2f} s" + (f" [{t['min_s']:.2f}-{t['max_s']:.2f}]" if t["repeats"] > 1 else "")
        out.append(f"| {c['followers']} | {c['label']} | {_fmt_r(c['ratio_to_base'])} | {wall} | {t['repeats']} | "
                   f"{c['robot_steps_per_s']:,.0f} | {'-' if fe is None else f'{fe:.1e}'} | {note} |")
    for sk in s.get("skipped", []):
        out.append(f"| {sk['followers']} | {sk['label']} | - | - | 0 | - | - | {sk['reason']} |")
    out += ["", "![simulation cost against team size](sim_cost.png)", ""]
    return out


def _md_tooling(t: dict) -> list[str]:
    if "skipped" in t:
        return ["## 4. Tooling", "", t["skipped"], ""]
    out = ["## 4. Tooling", "", "Each run once. `make derive` is timed as its command writing into a "
           "temporary folder (so `generated/` is not rewritten).", "",
           "| target | wall time | exit status | command | last line of output |", "|---|---|---|---|---|"]
    for label, e in t.items():
        out.append(f"| `{label}` | {_fmt_t(e['time'])} | {e['returncode']} | `{e['command']}` | {e['last_line']} |")
    return out + [""]


def plot_simulation(sim: dict, path: Path) -> None:
    """Wall time per simulated second against robots, one line per backend (log-log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    by_label: dict[str, list] = {}
    for c in sim["cases"]:
        by_label.setdefault(c["label"], []).append((c["robots"], c["wall_per_sim_s"]))
    for label, pts in by_label.items():
        pts.sort()
        ax.loglog(*zip(*pts, strict=True), marker="o", label=label)
    ax.axhline(1.0, color="grey", lw=0.8, ls="--", label="real time")
    ax.set_xlabel("robots (leader + followers)")
    ax.set_ylabel("wall seconds per simulated second")
    ax.set_title("Simulation cost against team size (1 ms RK4 steps)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_outputs(res: dict, out: Path) -> None:
    """``results.json``, ``BENCH.md`` and (with a simulation section) ``sim_cost.png`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(_jsonable(res), indent=1, sort_keys=False) + "\n")
    if res.get("simulation", {}).get("cases"):
        plot_simulation(res["simulation"], out / "sim_cost.png")
    (out / "BENCH.md").write_text(render_markdown(res))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flatsim.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("bench"), help="output folder (default bench/)")
    parser.add_argument("--quick", action="store_true", help="tiny sizes, no tooling timings (seconds)")
    parser.add_argument("--sections", default=",".join(SECTIONS), help=f"comma-separated subset of {SECTIONS}")
    args = parser.parse_args(argv)
    cfg = Config.quick() if args.quick else Config()
    sections = tuple(s.strip() for s in args.sections.split(",") if s.strip())
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        parser.error(f"unknown sections: {', '.join(sorted(unknown))}")
    res = run_all(cfg, sections)
    write_outputs(res, args.out)
    print(f"bench: wrote {args.out / 'results.json'} and {args.out / 'BENCH.md'} in {res['total_wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

