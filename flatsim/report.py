"""Reports: a scenario's ``REPORT.md`` and the side-by-side report of several scenarios.

- :func:`render`: one simulated scenario: Table 6 against the dissertation, the metrics of
  every controller and robot, the post-step's section (:func:`postprocess_lines`: Table 4 at
  rest, the leader on the torque plant), notes and figures.
- :func:`comparison` / :func:`load_results`: several result folders in one table, written by
  ``flatsim compare DIR... --out REPORT.md`` and appended by ``flatsim simulate --compare DIR``.

Everything here reads ``metrics`` (the JSON of ``metrics.json``), so a report can be
rebuilt from result folders without simulating again.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flatsim.io import confined
from flatsim.postprocess import KEY as POSTPROCESS_KEY
from flatsim.thesis import TABLE6

if TYPE_CHECKING:
    from flatsim.simulate import Result

__all__ = ["TABLE6", "comparison", "load_results", "metrics_table", "postprocess_lines", "render", "side_by_side",
           "table6_rows", "table6_verdict"]

CONTROLLER_TITLES = {
    "open_loop": "open loop (nominal inputs, no feedback)",
    "pid_as_printed": "PID, eq 68 as printed (speed channel times v_j)",
    "pid": "PID, corrected (reference feedforward + PID)",
    "flatness": "flatness-based (eqs 63-66)",
}


def _fmt(x: float | None) -> str:
    if x is None:
        return "never"
    return f"{x:.4g}"


def _range_gap(measured: dict, printed: tuple[float, float]) -> float:
    """Distance between a measured [min, max] and a printed range (ends sorted)."""
    lo, hi = sorted(printed)
    return abs(measured["min"] - lo) + abs(measured["max"] - hi)


def table6_rows(metrics: dict) -> list[str]:
    """Markdown rows comparing follower 1's ranges with Table 6."""
    ctrl = metrics["controllers"]
    rows = [
        "| controller | distance error range (m): printed | measured | bearing error range (rad): printed | measured |",
        "|---|---|---|---|---|",
    ]
    pairs = [("pid_as_printed", "pid"), ("pid", "pid"), ("flatness", "flatness")]
    for name, printed_key in pairs:
        if name not in ctrl:
            continue
        f1 = ctrl[name].get("follower1")
        if f1 is None:
            continue
        p = TABLE6[printed_key]
        d, b = f1["distance_error"], f1["bearing_error"]
        rows.append(
            f"| {CONTROLLER_TITLES[name]} | {p['distance_error'][0]} to {p['distance_error'][1]} "
            f"| {_fmt(d['min'])} to {_fmt(d['max'])} | {p['bearing_error'][0]} to {p['bearing_error'][1]} "
            f"| {_fmt(b['min'])} to {_fmt(b['max'])} |"
        )
    return rows


def table6_verdict(metrics: dict) -> str:
    """Which PID form Table 6's PID row is closer to, by the summed gap of range ends."""
    ctrl = metrics["controllers"]
    if not {"pid", "pid_as_printed"} <= set(ctrl) or "follower1" not in ctrl["pid"]:
        return ""
    gaps = {}
    for name in ("pid_as_printed", "pid"):
        f1 = ctrl[name]["follower1"]
        gaps[name] = sum(_range_gap(f1[k], TABLE6["pid"][k]) for k in ("distance_error", "bearing_error"))
    closer = min(gaps, key=lambda name: gaps[name])
    return (
        f"Table 6's PID ranges are closer to **{CONTROLLER_TITLES[closer]}** (summed gap of the range ends "
        f"{gaps[closer]:.3g} against {max(gaps.values()):.3g} for the other form)."
    )


#: rows per controller in REPORT.md's metrics table (the robots with the largest position errors)
MAX_TABLE_ROBOTS = 12


def metrics_table(metrics: dict, max_robots: int = MAX_TABLE_ROBOTS) -> list[str]:
    """One row per controller and robot; beyond ``max_robots`` robots the worst ones and a count of the rest."""
    rows = [
        "| controller | robot | position error max / rms / final (m) | distance error min / max / final (m) "
        "| settling (s) | bearing error min / max / final (rad) | settling (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    left_out = 0
    for name, robots in metrics["controllers"].items():
        items = list(robots.items())
        if len(items) > max_robots:
            left_out = max(left_out, len(items) - max_robots)
            items = sorted(items, key=lambda kv: -kv[1]["position_error"]["max"])[:max_robots]
        for robot, m in items:
            p = m["position_error"]
            cells = [name, robot, f"{_fmt(p['max'])} / {_fmt(p['rms'])} / {_fmt(p['final'])}"]
            for key in ("distance_error", "bearing_error"):
                if key in m:
                    e = m[key]
                    cells += [f"{_fmt(e['min'])} / {_fmt(e['max'])} / {_fmt(e['final'])}", _fmt(e["settling_time"])]
                else:
                    cells += ["-", "-"]
            rows.append("| " + " | ".join(cells) + " |")
    if left_out:
        rows += ["", f"The {max_robots} robots with the largest position error per controller; "
                 f"{left_out} more in `metrics.json`."]
    return rows


#: titles of the torque-plant runs of :func:`flatsim.postprocess.torque_plant_runs`
TORQUE_RUN_TITLES = {
    "torque_flatness": "torque-level flatness (F''' decoupling, poles {poles})",
    "kinematic_cascade": "dissertation's kinematic design + inner loop (k_omega = {k_omega})",
}


def _g(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}"


def postprocess_lines(metrics: dict[str, Any]) -> list[str]:
    """Markdown section of the post-step's facts (``metrics["corrected"]``; none: ``[]``).

    The plan at both ends against the requested rest poses of Table 4 and, with
    ``[torque_level]``, the leader's runs on the torque plant (eqs 3-4), see
    :mod:`flatsim.postprocess`.
    """
    ex = metrics.get(POSTPROCESS_KEY)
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
            title = TORQUE_RUN_TITLES.get(base, base).format(poles=tuple(cfg["poles"]), k_omega=cfg["k_omega"])
            if name.endswith("_saturated"):
                title += f", torques limited to {cfg['torque_limit']} N m"
            lines.append(f"| {title} | {_g(s['max_position_error_m'])} / {_g(s['final_position_error_m'])} "
                         f"| {_g(s['max_heading_error_rad'])} | {_g(s['max_abs_torque_Nm'])} "
                         f"| {_g(s['saturation_time_s'])} |")
        lines.append("")
    return lines


def render(result: Result, figures: list[tuple[str, str]], notes: list[str] | None = None) -> str:
    """The Markdown report of one simulated scenario.

    Parameters
    ----------
    result : flatsim.simulate.Result
        The simulated scenario; ``result.metrics`` may hold the post-step's facts
        (:func:`flatsim.postprocess.attach`), reported by :func:`postprocess_lines`.
    figures : list of (str, str)
        ``(file name, title)`` of the figures beside the report (:func:`flatsim.plots.all_figures`).
    notes : list of str, optional
        Lines of the Notes section (run time, safety warnings, animation).
    """
    sc = result.scenario
    lines = [
        f"# Scenario `{sc.name}`",
        "",
        f"Duration {sc.duration} s, RK4 step {sc.dt} s, parameters m={sc.params.m}, I={sc.params.I}, "
        f"b={sc.params.b}, d={sc.params.d}, r={sc.params.r}. Leader from {list(sc.leader.start)} to "
        f"{list(sc.leader.goal)}; followers "
        + ", ".join(f"{f.name} (l={f.l}, phi={f.phi})" for f in sc.followers[:MAX_TABLE_ROBOTS])
        + (f" and {len(sc.followers) - MAX_TABLE_ROBOTS} more" if len(sc.followers) > MAX_TABLE_ROBOTS else "")
        + ".",
        "",
        "Distance and bearing are measured with eq 27 in the convention that inverts eq 28 "
        "(see `generated/ERRATA.md`); errors are measured minus desired. Settling: first time after "
        "which the error stays within 2 % of its initial value.",
        "",
    ]
    if sc.name == "thesis":  # Table 6 is the dissertation's result for this scenario only
        lines += ["## Table 6 (follower 1) against the dissertation", "", *table6_rows(result.metrics), "",
                  table6_verdict(result.metrics), ""]
    lines += ["## Metrics", "", *metrics_table(result.metrics), ""]
    lines += postprocess_lines(result.metrics)  # Table 4 at rest, leader on the torque plant
    from flatsim.sim.mixed import report_lines  # issue 16: a mixed team's section (flatsim/sim/mixed.py)
    lines += report_lines(result.metrics)
    if notes:
        lines += ["## Notes", "", *notes, ""]
    lines += ["## Figures", ""]
    for name, title in figures:
        lines += [f"### {title}", "", f"![{title}]({name})", ""]
    return "\n".join(lines)


def load_results(dirs: Sequence[str | Path], report_dir: str | Path, flag: str = "DIR") -> list[tuple[str, dict]]:
    """``[(link, metrics)]`` of result folders, ``link`` relative to the report's folder.

    Raises ``ValueError`` naming ``flag`` when a folder has no ``metrics.json``.
    """
    entries = []
    for d in dirs:
        path = Path(d) / "metrics.json"
        if not path.is_file():
            raise ValueError(f"{flag}: {path} does not exist (simulate that scenario first: "
                             f"`flatsim simulate --out {d}`)")
        try:
            metrics = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{flag}: {path} is not a readable metrics file ({exc})") from None
        if not isinstance(metrics, dict) or not isinstance(metrics.get("controllers", {}), dict):
            raise ValueError(f"{flag}: {path} is not a metrics file written by `flatsim simulate`")
        link = Path(os.path.relpath(Path(d).resolve(), Path(report_dir).resolve())).as_posix()
        entries.append((link, metrics))
    return entries


def _row(label: str, cells: list[str]) -> str:
    return f"| {label} | " + " | ".join(cells) + " |"


def _cell(m: Any, *path: str) -> str:
    for key in path:
        if not isinstance(m, dict) or key not in m:
            return "-"
        m = m[key]
    return _g(m)


def side_by_side(entries: Sequence[tuple[str, dict]], title: str = "# Results: {names} side by side") -> str:
    """One Markdown table comparing scenarios, a column each: ``entries = [(link, metrics)]``.

    ``title`` is the heading line, ``{names}`` replaced by the scenario names.

    Rows: the leader's plan at both ends (Table 4), the leader's final heading, each robot's
    model when a column is a mixed team, the leader's and every follower's errors under the
    flatness and PID controllers (Table 6's quantities for follower 1) and the torque-plant runs
    of the scenarios that have ``[torque_level]``.
    """
    names = [m.get("scenario", d) for d, m in entries]
    lines = [title.format(names=" and ".join(f"`{n}`" for n in names)), "",
             "Each column is one scenario simulated by `flatsim simulate`; its own report (figures, every "
             "controller and robot) is linked in the header. Plan rows: the leader's plan at both ends against "
             "the requested rest poses of Table 4 (at rest a flat plan's heading is that of its first "
             "non-vanishing derivative).", "",
             "| | " + " | ".join(f"[`{n}`]({d}/REPORT.md)" for n, (d, _) in zip(names, entries, strict=True)) + " |",
             "|---|" + "---|" * len(entries)]
    ex = [m.get(POSTPROCESS_KEY, {}) for _, m in entries]
    lines.append(_row("leader planner", [e.get("planner", "-") for e in ex]))
    for end in ("start", "goal"):
        lines.append(_row(f"planned heading at {end} (requested)", [
            f"{_cell(e, 'plan', end, 'heading')} ({_cell(e, 'plan', end, 'requested_heading')})" for e in ex]))
        lines.append(_row(f"v, v_dot, omega at {end}", [
            ", ".join(_cell(e, "plan", end, k) for k in ("v", "v_dot", "omega")) for e in ex]))
    lines.append(_row("leader final heading error, kinematic plant (rad)",
                      [_cell(e, "leader_final_heading_error") for e in ex]))
    followers: list[str] = []  # every follower of any column, in first-seen order
    for _, m in entries:
        for robots in m.get("controllers", {}).values():
            followers += [r for r in robots if r != "leader" and r not in followers]
    if any(m.get("mixed") for _, m in entries):  # a mixed team names each robot's model
        for robot in followers:
            lines.append(_row(f"{robot} model", [str(m.get("mixed", {}).get("models", {}).get(
                robot, "diffdrive" if robot in m.get("controllers", {}).get("flatness", {}) else "-"))
                for _, m in entries]))
    for variant in ("flatness", "pid"):
        lines.append(_row(f"leader max position error, {variant} (m)",
                          [_cell(m, "controllers", variant, "leader", "position_error", "max") for _, m in entries]))
        shown = [r for r in followers if any(r in m.get("controllers", {}).get(variant, {}) for _, m in entries)]
        for robot in shown or ["follower1"]:
            for key in ("distance_error", "bearing_error"):
                lines.append(_row(f"{robot} {key.replace('_', ' ')} min / max, {variant}", [
                    _cell(m, "controllers", variant, robot, key, "min") + " / "
                    + _cell(m, "controllers", variant, robot, key, "max") for _, m in entries]))
    run_names: list[str] = []
    for e in ex:
        for name in e.get("torque_level", {}).get("runs", {}):
            if name not in run_names:
                run_names.append(name)
    for name in run_names:
        for key, label in (("max_position_error_m", "max position error (m)"),
                           ("max_abs_torque_Nm", "max torque (N m)"), ("saturation_time_s", "saturated (s)")):
            lines.append(_row(f"torque plant, {name.replace('_', ' ')}: {label}",
                              [_cell(e, "torque_level", "runs", name, key) for e in ex]))
    lines += ["", "Torque-plant rows are empty for scenarios that do not drive the leader on the torque plant "
              "(`[torque_level]`).", ""]
    return "\n".join(lines)


def comparison(entries: Sequence[tuple[str, dict]], report_dir: str | Path,
               title: str = "# Results: {names} side by side", figures: bool = True) -> str:
    """:func:`side_by_side` and, with ``figures``, each scenario's torque-plant figure beside the report.

    The figures (:func:`flatsim.plots.torque_figure`) are written to ``report_dir`` as
    ``<scenario>_torque_plant.png``; scenarios without torque-plant runs have none.
    """
    text = side_by_side(entries, title)
    if figures:
        from flatsim.plots import torque_figure

        for _, m in entries:
            scenario = str(m.get("scenario", "scenario"))
            path = confined(Path(report_dir), f"{scenario}_torque_plant.png")  # a name from a file: confined
            if torque_figure(m, path):
                text += f"\n### {scenario}: leader on the torque plant\n\n![torque plant]({path.name})\n"
    return text
