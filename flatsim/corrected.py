"""The "thesis-corrected" scenario's additions, and the side-by-side report of both scenarios.

- :func:`plan_for`: the leader's plan by planner name (``quintic``, the dissertation's
  eq 47, or ``rest_to_rest``, the heading-aware plan of :mod:`flatsim.planning`).
- :class:`TorqueLevel` / :func:`parse_torque_level`: the optional ``[torque_level]`` table
  of a scenario: the leader is also driven on the torque plant, by the torque-level
  flatness controller and by the dissertation's kinematic design through an inner loop
  (:mod:`flatsim.torque_control`), optionally with torque saturation.
- :func:`extras`: JSON-ready facts of a simulated scenario that the comparison needs:
  the plan's boundary conditions against Table 4, the leader's final heading, the
  torque-level runs.
- :func:`report_lines`: their Markdown section of a scenario's REPORT.md;
  :func:`side_by_side` / ``python -m flatsim.corrected DIR... --out REPORT.md``: several
  scenarios' results in one table.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from flatsim import model, planning, torque_control
from flatsim.planning import FlatTrajectory

PLANNERS = ("quintic", "rest_to_rest")


def plan_for(planner: str, start, goal, duration: float, plan_start=None) -> FlatTrajectory:
    """The leader's plan from ``start``/``goal`` poses (``plan_start`` overrides ``x, y``)."""
    xy0 = tuple(plan_start) if plan_start is not None else tuple(start[:2])
    if planner == "quintic":
        return planning.thesis_plan(xy0, tuple(goal[:2]), duration)
    if planner == "rest_to_rest":
        return planning.rest_to_rest((*xy0, start[2]), tuple(goal), duration)
    raise ValueError(f"planner: unknown planner {planner!r} (expected one of {PLANNERS})")


@dataclass(frozen=True)
class TorqueLevel:
    """``[torque_level]``: the leader on the torque plant (see :mod:`flatsim.torque_control`)."""

    poles: tuple[float, float, float] = (-2.0, -2.5, -3.0)
    epsilon: float = 0.01
    dt: float = 0.01
    torque_limit: float | None = None
    saturation: str = "clip"
    k_omega: float = 20.0


def parse_torque_level(data, where: str = "scenario.torque_level", error=ValueError) -> TorqueLevel | None:
    """Validate a ``[torque_level]`` mapping (``None``: absent); ``error`` is raised with the field named."""
    if data is None:
        return None
    if not isinstance(data, dict):
        raise error(f"{where}: expected a table, got {type(data).__name__}")
    known = {"poles", "epsilon", "dt", "torque_limit", "saturation", "k_omega"}
    for key in data:
        if key not in known:
            raise error(f"{where}.{key}: unknown key")

    def number(key, default, positive=True, allow_zero=False):
        value = data.get(key, default)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise error(f"{where}.{key}: expected a finite number, got {value!r}")
        if positive and (value < 0 or (value == 0 and not allow_zero)):
            raise error(f"{where}.{key}: must be > 0, got {value!r}")
        return float(value)

    poles = data.get("poles", list(TorqueLevel.poles))
    if not (isinstance(poles, list) and len(poles) == 3 and all(
            isinstance(p, (int, float)) and not isinstance(p, bool) and math.isfinite(p) and p < 0 for p in poles)):
        raise error(f"{where}.poles: expected 3 negative real poles, got {poles!r}")
    saturation = data.get("saturation", "clip")
    if saturation not in torque_control.SATURATION_MODES:
        raise error(f"{where}.saturation: expected one of {torque_control.SATURATION_MODES}, got {saturation!r}")
    return TorqueLevel(tuple(float(p) for p in poles), number("epsilon", 0.01, allow_zero=True),
                       number("dt", 0.01), number("torque_limit", None), saturation, number("k_omega", 20.0))


def boundary_facts(plan: FlatTrajectory, start, goal, params) -> dict:
    """The plan's state at both ends against the requested rest poses (Table 4)."""
    T = plan.duration
    state, torque = plan.states(np.array([0.0, T]), params)
    rates = model.dynamics(state, torque, params)
    out = {}
    for i, (end, want) in enumerate((("start", start), ("goal", goal))):
        out[end] = {
            "requested_heading": float(want[2]),
            "heading": float(state[i, 2]),
            "heading_error": float(planning.wrap_angle(state[i, 2] - want[2])),
            "v": float(state[i, 3]), "v_dot": float(rates[i, 3]), "omega": float(state[i, 4]),
        }
    return out


def torque_level(plan: FlatTrajectory, params, cfg: TorqueLevel, x0=None) -> dict:
    """Leader runs on the torque plant: torque-level law and kinematic cascade, free and saturated."""
    runs = {}
    limits = [None] if cfg.torque_limit is None else [None, cfg.torque_limit]
    for limit in limits:
        tag = "" if limit is None else "_saturated"
        t_run = torque_control.simulate(plan, params, poles=cfg.poles, dt=cfg.dt, x0=x0, epsilon=cfg.epsilon,
                                        torque_limit=limit, saturation=cfg.saturation)
        c_run = torque_control.simulate_cascade(plan, params, k_omega=cfg.k_omega, dt=cfg.dt, x0=x0,
                                                epsilon=max(cfg.epsilon, 1e-6), torque_limit=limit,
                                                saturation=cfg.saturation)
        for run in (t_run, c_run):
            summary = {k: (v[0] if isinstance(v, list) else v) for k, v in run.summary().items()}
            summary["torque_series"] = {"time": run.time[::10].tolist(),
                                        "tau_r": run.torque[::10, 0, 0].tolist(),
                                        "tau_l": run.torque[::10, 0, 1].tolist(),
                                        "position_error": run.position_error[::10, 0].tolist()}
            runs[run.controller + tag] = summary
    return {"config": asdict(cfg), "runs": runs}


def extras(result, cfg: TorqueLevel | None = None) -> dict:
    """Facts of a simulated scenario (:class:`flatsim.simulate.Result`) for the reports."""
    sc = result.scenario
    plan = result.plan
    out = {"planner": sc.leader.planner,
           "plan": boundary_facts(plan, sc.leader.start, sc.leader.goal, sc.params)}
    leader = result.states.get(result.primary, {}).get("leader")
    if leader is not None:
        out["leader_final_heading_error"] = float(planning.wrap_angle(leader[-1, 2] - sc.leader.goal[2]))
    if cfg is not None:
        x0 = None
        if sc.leader.plan_start is not None and tuple(sc.leader.plan_start) != tuple(sc.leader.start[:2]):
            x0 = np.array([[*sc.leader.start, 0.0, 0.0]])
        out["torque_level"] = torque_level(plan, sc.params, cfg, x0)
    return out


TITLES = {
    "torque_flatness": "torque-level flatness (F''' decoupling, poles {poles})",
    "kinematic_cascade": "dissertation's kinematic design + inner loop (k_omega = {k_omega})",
}


def _g(x) -> str:
    return "-" if x is None else f"{x:.3g}"


def report_lines(metrics: dict) -> list[str]:
    """Markdown section of one scenario: boundary conditions and torque-level runs."""
    ex = metrics.get("corrected")
    if not ex:
        return []
    lines = ["## Plan boundary conditions (Table 4)", "",
             f"Planner `{ex['planner']}`. At rest the heading is that of the first non-vanishing derivative.", "",
             "| end | requested heading (rad) | planned heading (rad) | error (rad) | v (m/s) | v_dot (m/s^2) "
             "| omega (rad/s) |", "|---|---|---|---|---|---|---|"]
    for end, f in ex["plan"].items():
        lines.append(f"| {end} | {f['requested_heading']:.4g} | {f['heading']:.4g} | {f['heading_error']:.3g} "
                     f"| {f['v']:.3g} | {f['v_dot']:.3g} | {f['omega']:.3g} |")
    lines.append("")
    tl = ex.get("torque_level")
    if tl:
        cfg = tl["config"]
        lines += ["## Leader on the torque plant", "",
                  f"RK4 step {cfg['dt']} s, exact initial conditions, rest regularisation "
                  f"epsilon = {cfg['epsilon']} m/s"
                  + (f"; saturated runs clip each wheel at {cfg['torque_limit']} N m ({cfg['saturation']})."
                     if cfg["torque_limit"] else "."), "",
                  "| controller | max / final position error (m) | max heading error (rad) | max abs torque (N m) "
                  "| saturated (s) |", "|---|---|---|---|---|"]
        for name, s in tl["runs"].items():
            base = name.removesuffix("_saturated")
            title = TITLES.get(base, base).format(poles=tuple(cfg["poles"]), k_omega=cfg["k_omega"])
            if name.endswith("_saturated"):
                title += f", torques limited to {cfg['torque_limit']} N m"
            lines.append(f"| {title} | {_g(s['max_position_error_m'])} / {_g(s['final_position_error_m'])} "
                         f"| {_g(s['max_heading_error_rad'])} | {_g(s['max_abs_torque_Nm'])} "
                         f"| {_g(s['saturation_time_s'])} |")
        lines.append("")
    return lines


def _row(label: str, cells: list[str]) -> str:
    return f"| {label} | " + " | ".join(cells) + " |"


def side_by_side(entries: list[tuple[str, dict]]) -> str:
    """One Markdown report comparing scenarios: ``[(relative_dir, metrics), ...]``."""
    names = [m.get("scenario", d) for d, m in entries]
    lines = ["# Results: " + " and ".join(f"`{n}`" for n in names) + " side by side", "",
             "Each column is one scenario, simulated by `make simulate`; its own report (figures, every controller "
             "and robot) is linked below. `thesis` reproduces the dissertation as printed; `thesis-corrected` is "
             "the same experiment with the heading-aware rest-to-rest plan (so Table 4's headings are met) and the "
             "leader also driven on the torque plant by the torque-level flatness controller.", "",
             "| | " + " | ".join(f"[`{n}`]({d}/REPORT.md)" for n, (d, _) in zip(names, entries, strict=True)) + " |",
             "|---|" + "---|" * len(entries)]

    def cell(m, *path, fmt=_g):
        for key in path:
            if not isinstance(m, dict) or key not in m:
                return "-"
            m = m[key]
        return fmt(m)

    ex = [m.get("corrected", {}) for _, m in entries]
    lines.append(_row("leader planner", [e.get("planner", "-") for e in ex]))
    for end in ("start", "goal"):
        lines.append(_row(f"planned heading at {end} (requested)", [
            f"{cell(e, 'plan', end, 'heading')} ({cell(e, 'plan', end, 'requested_heading')})" for e in ex]))
        lines.append(_row(f"v, v_dot, omega at {end}", [
            ", ".join(cell(e, "plan", end, k) for k in ("v", "v_dot", "omega")) for e in ex]))
    lines.append(_row("leader final heading error, kinematic plant (rad)",
                      [cell(e, "leader_final_heading_error") for e in ex]))
    for variant in ("flatness", "pid"):
        lines.append(_row(f"leader max position error, {variant} (m)",
                          [cell(m, "controllers", variant, "leader", "position_error", "max") for _, m in entries]))
        for key in ("distance_error", "bearing_error"):
            lines.append(_row(f"follower1 {key.replace('_', ' ')} min / max, {variant}", [
                cell(m, "controllers", variant, "follower1", key, "min") + " / "
                + cell(m, "controllers", variant, "follower1", key, "max") for _, m in entries]))
    run_names: list[str] = []
    for e in ex:
        for name in e.get("torque_level", {}).get("runs", {}):
            if name not in run_names:
                run_names.append(name)
    for name in run_names:
        for key, label in (("max_position_error_m", "max position error (m)"),
                           ("max_abs_torque_Nm", "max torque (N m)"), ("saturation_time_s", "saturated (s)")):
            lines.append(_row(f"torque plant, {name.replace('_', ' ')}: {label}",
                              [cell(e, "torque_level", "runs", name, key) for e in ex]))
    lines += ["", "Torque-plant rows are empty for scenarios that do not drive the leader on the torque plant "
              "(`[torque_level]`).", ""]
    return "\n".join(lines)


def torque_figure(metrics: dict, path: Path) -> bool:
    """Torques and position errors of a scenario's torque-plant runs (``False`` if it has none)."""
    runs = metrics.get("corrected", {}).get("torque_level", {}).get("runs", {})
    if not runs:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flatsim.io import write_atomic

    fig, (ax_t, ax_e) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name, s in runs.items():
        ts = s["torque_series"]
        (line,) = ax_t.plot(ts["time"], ts["tau_r"], label=f"{name} tau_r")
        ax_t.plot(ts["time"], ts["tau_l"], "--", color=line.get_color(), label=f"{name} tau_l")
        ax_e.semilogy(ts["time"], np.maximum(ts["position_error"], 1e-16), color=line.get_color(), label=name)
    ax_t.set_ylabel("wheel torque (N m)")
    ax_e.set_ylabel("|F - F_ref| (m)")
    ax_e.set_xlabel("t (s)")
    ax_t.legend(fontsize=7, ncol=2)
    ax_e.legend(fontsize=7)
    ax_t.set_title(f"{metrics.get('scenario', '')}: leader on the torque plant")
    fig.tight_layout()
    write_atomic(path, lambda p: fig.savefig(p, dpi=90, format="png"))
    plt.close(fig)
    return True


def main(argv: list[str] | None = None) -> int:
    """``python -m flatsim.corrected DIR [DIR ...] --out REPORT.md``: side-by-side report."""
    parser = argparse.ArgumentParser(prog="python -m flatsim.corrected",
                                     description="side-by-side report of simulated scenarios")
    parser.add_argument("dirs", nargs="+", help="result folders written by `python -m flatsim simulate`")
    parser.add_argument("--out", required=True, help="Markdown file to write")
    args = parser.parse_args(argv)
    out = Path(args.out)
    entries = []
    for d in args.dirs:
        path = Path(d) / "metrics.json"
        if not path.exists():
            print(f"error: {path}: no metrics.json (run `python -m flatsim simulate` first)", file=sys.stderr)
            return 2
        rel = Path(d).resolve().relative_to(out.parent.resolve()) if Path(d).resolve().is_relative_to(
            out.parent.resolve()) else Path(d).resolve()
        entries.append((rel.as_posix(), json.loads(path.read_text())))
    from flatsim.io import write_text

    text = side_by_side(entries)
    for _, m in entries:
        name = f"{m.get('scenario', 'scenario')}_torque_plant.png"
        if torque_figure(m, out.parent / name):
            text += f"\n### {m.get('scenario')}: leader on the torque plant\n\n![torque plant]({name})\n"
    write_text(out, text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
