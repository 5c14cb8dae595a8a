"""Section 3, simulation: formations of ``N`` followers for the thesis duration at 1 ms steps.

Every backend of :func:`flatsim.simulate.run`, and ``scipy.integrate.solve_ivp`` per robot
(:mod:`bench.ivp`, small ``N`` only). Cases run in increasing ``N``; a case whose estimated
cost does not fit the budget is reported as not run, never extrapolated.
"""

from __future__ import annotations

import os
import tempfile
from typing import TYPE_CHECKING, Any

import numpy as np

from bench.config import DURATION, GOAL, START, Config
from bench.ivp import ivp_team
from bench.timing import Deadline, timed_runs
from flatsim import scenarios, simulate, thesis

if TYPE_CHECKING:
    from flatsim.scenarios import Scenario
    from flatsim.simulate import Result

#: ``{label: run() keyword arguments}``; the first is the reference of the ratios
SIM_VARIANTS: dict[str, dict[str, Any]] = {
    "casadi_c": {"backend": "casadi", "compiled": True},  # the fused kernel (flatsim.sim.kernel)
    "casadi_vm": {"backend": "casadi", "compiled": False},
    "numpy": {"backend": "numpy"},
}


def formation_scenario(n_followers: int, duration: float = DURATION, record_dt: float | None = 0.01,
                       spacing: float = 0.5) -> Scenario:
    """A leader and ``n_followers`` flatness-controlled followers on it, on the Table 4 move.

    :func:`flatsim.scenarios.formation` (grid shape, leader topology), the leader with the
    section 4.4 gains. A ``duration`` below the thesis's 15 s scales the move with it (same
    speeds), so tiny smoke runs stay well posed.
    """
    goal = [GOAL[0] * duration / DURATION, GOAL[1] * duration / DURATION, GOAL[2]]
    leader = {"start": START[:3].tolist(), "goal": goal, "planner": "quintic", "controller": "flatness",
              "flatness": dict(thesis.FLATNESS_GAINS["leader"])}
    extra = {"record_dt": record_dt} if record_dt is not None else {}
    return scenarios.formation(n_followers, shape="grid", spacing=spacing, topology="leader",
                               controller="flatness", duration=duration, leader=leader, **extra)


def robots(sc: Scenario) -> int:
    """Leader plus followers."""
    return 1 + len(sc.followers)


def position_difference(states: dict[str, np.ndarray], result: Result) -> float:
    """Max position difference (m) between a per-robot solution and a flatsim result."""
    ref = result.states[result.primary]
    return float(max(np.abs(s[:, :2] - ref[name][:, :2]).max() for name, s in states.items()))


def final_error(result: Result | None) -> float | None:
    """Largest distance of a follower from its reference at the final time (a sanity check)."""
    if result is None:
        return None
    ctrl = result.primary
    errs = [float(np.hypot(*(result.states[ctrl][r][-1, :2] - result.references[ctrl][r][-1])))
            for r in result.references[ctrl] if r != "leader"]
    return max(errs) if errs else 0.0


def sim_entry(sc: Scenario, st: dict[str, Any], label: str, **extra: Any) -> dict[str, Any]:
    """One case of ``results.json``: sizes, time, robot-steps per second, wall per simulated second."""
    steps = int(round(sc.duration / sc.dt))
    n = robots(sc)
    return {"label": label, "followers": len(sc.followers), "robots": n, "duration_s": sc.duration,
            "dt_s": sc.dt, "steps": steps, "record_dt_s": sc.record_dt, "time": st,
            "robot_steps_per_s": n * steps / st["median_s"], "wall_per_sim_s": st["median_s"] / sc.duration,
            **extra}


def bench_simulation(cfg: Config, deadline: Deadline | None = None) -> dict[str, Any]:
    """Simulation comparison (section 3): wall time and robot-steps per second per backend and N."""
    deadline = deadline or Deadline(cfg.total_budget_s)
    out: dict[str, Any] = {"cases": [], "skipped": [], "variants": {k: dict(v) for k, v in SIM_VARIANTS.items()}}
    old_cache = os.environ.get("FLATSIM_CACHE")
    with tempfile.TemporaryDirectory(prefix="flatsim-bench-cache-") as cache:
        os.environ["FLATSIM_CACHE"] = cache  # the compiled variant starts from an empty cache
        try:
            from bench.throughput import bench_throughput

            out["throughput"] = bench_throughput(cfg, deadline)
            _simulate_sizes(cfg, out, deadline)
        finally:
            if old_cache is None:
                os.environ.pop("FLATSIM_CACHE", None)
            else:
                os.environ["FLATSIM_CACHE"] = old_cache
    _sim_ratios(out["cases"], next(iter(out["variants"])))
    return out


def _simulate_sizes(cfg: Config, out: dict[str, Any], deadline: Deadline) -> None:
    """Every backend over the sizes in increasing N, the fast ones first (so a tight budget
    drops the slow backend's large cases, not the others'), solve_ivp after the CasADi ones."""
    labels = [k for k in out["variants"] if k != "numpy"] + ["solve_ivp"] + [k for k in out["variants"] if k == "numpy"]
    base = next(iter(out["variants"]))
    history: dict[str, list[tuple[int, float]]] = {}  # label -> [(robots, wall s per simulated s)]
    references: dict[int, Result] = {}
    for label in labels:
        sizes = cfg.ivp_followers if label == "solve_ivp" else cfg.sim_followers
        if label == "numpy":
            sizes = tuple(n for n in sizes if n <= cfg.numpy_max_followers)
        for n in sizes:
            sc = formation_scenario(n, cfg.sim_duration)
            skip = skip_reason(cfg, history.get(label, []), robots(sc), sc.duration, deadline)
            if skip:
                out["skipped"].append({"label": label, "followers": n, "duration_s": sc.duration, "reason": skip})
                continue
            if label == "solve_ivp":
                entry = _ivp_case(cfg, sc, references.get(n))
            else:
                kwargs = out["variants"][label]
                st, result = timed_runs(lambda sc=sc, kw=kwargs: simulate.run(sc, **kw), cfg.sim_repeats,
                                        cfg.sim_repeat_below_s)
                entry = sim_entry(sc, st, label, run_kwargs=kwargs, final_max_error_m=final_error(result))
                if label == base and n in cfg.ivp_followers:
                    references[n] = result
                del result
            out["cases"].append(entry)
            history.setdefault(label, []).append((robots(sc), entry["time"]["min_s"] / sc.duration))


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


def skip_reason(cfg: Config, history: list[tuple[int, float]], robots: int, duration: float,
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


def _ivp_case(cfg: Config, sc: Scenario, reference: Result | None) -> dict[str, Any]:
    """solve_ivp per robot on the scenario, outputs on the reference result's time grid."""
    if reference is not None:
        t_eval = reference.time
    else:
        t_eval = np.linspace(0.0, sc.duration, int(round(sc.duration / (sc.record_dt or sc.dt))) + 1)
    st, (states, info) = timed_runs(lambda: ivp_team(sc, t_eval, cfg.ivp_rtol, cfg.ivp_atol), cfg.sim_repeats,
                                    cfg.sim_repeat_below_s)
    extra = dict(info, outputs=len(t_eval))
    if reference is not None:
        extra["max_position_difference_to_reference_m"] = position_difference(states, reference)
    return sim_entry(sc, st, "solve_ivp", **extra)


def _sim_ratios(cases: list[dict[str, Any]], base_label: str) -> None:
    """Each case's wall time per simulated second relative to ``base_label`` at the same N."""
    base = {c["followers"]: c["wall_per_sim_s"] for c in cases if c["label"] == base_label}
    for c in cases:
        b = base.get(c["followers"])
        c["ratio_to_base"] = c["wall_per_sim_s"] / b if b else None
        c["base"] = base_label
