"""Section 2, model evaluation: the generated maps against hand-written NumPy (the floor).

Per call, for a batch of robots: the hand-written NumPy formulas, the generated NumPy code,
the public :mod:`flatsim.model` wrappers, and the generated CasADi functions called per
robot, mapped, and compiled to C.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bench.config import Config
from bench.timing import measure, ratio
from flatsim import RobotParams, model

MODEL_FUNCTIONS = ("dynamics", "flat_to_state", "state_to_flat")


# --- the hand-written NumPy baselines (not the model: the floor it is measured against)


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


HAND = {"dynamics": hand_dynamics, "flat_to_state": hand_flat_to_state, "state_to_flat": hand_state_to_flat}


def generated_numpy(name: str) -> Callable[..., Any]:
    """The generated NumPy function ``name`` itself, without the :mod:`flatsim.model` wrapper
    (the ``numpy_generated`` row measures the emitted code, the ``numpy_flatsim_model`` row the
    wrapper's shape checks on top), from the model's one entry point."""
    return model.numpy_functions()[name]


# --- inputs and outputs in both layouts


def model_inputs(n: int, seed: int = 8) -> dict[str, np.ndarray]:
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


def normalise(name: str, label: str, value: Any, n: int) -> np.ndarray:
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


# --- the implementations compared


def numpy_variants(name: str, data: dict[str, np.ndarray], p: np.ndarray) -> dict[str, Callable[[], Any]]:
    """The hand-written, generated and public-API NumPy evaluations of ``name``."""
    args = (data["flat"],) if name == "flat_to_state" else (data["state"], data["torque"])
    generated = generated_numpy(name)
    public = getattr(model, name)
    return {
        "numpy_hand": lambda: HAND[name](*args, p),
        "numpy_generated": lambda: generated(*args, p),
        "numpy_flatsim_model": lambda: public(*args, p),
    }


def compile_c(functions: list[Any], workdir: Path) -> tuple[dict[str, Any], float]:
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


def mapped_function(name: str, n: int) -> Any:
    """The generated CasADi ``name`` mapped over ``n`` robots (serial), parameters shared."""
    f = model.casadi_functions()[name]
    return f.map(f"{name}_map{n}", "serial", n, [f.n_in() - 1], [])


def casadi_variants(name: str, data: dict[str, np.ndarray], p: np.ndarray,
                    compiled: dict[str, Any] | None) -> dict[str, Callable[[], Any]]:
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


def bench_model(cfg: Config) -> dict[str, Any]:
    """Model-evaluation comparison (section 2): per-call times and ratios to hand-written NumPy."""
    p = RobotParams().as_array()
    out: dict[str, Any] = {"batches": list(cfg.model_batches), "functions": {}}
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
            out["functions"][name] = {str(n): model_case(cfg, name, n, p, compiled) for n in cfg.model_batches}
    return out


def model_case(cfg: Config, name: str, n: int, p: np.ndarray, compiled: dict[str, Any] | None) -> dict[str, Any]:
    """Every implementation of ``name`` at batch ``n``: time, ratio to the hand-written
    NumPy floor and largest difference to the generated NumPy result."""
    data = model_inputs(n)
    variants = {**numpy_variants(name, data, p), **casadi_variants(name, data, p, compiled)}
    reference = normalise(name, "numpy_generated", variants["numpy_generated"](), n)
    case: dict[str, Any] = {}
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
