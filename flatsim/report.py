"""``REPORT.md``: figures, the metrics table and Table 6 against the dissertation."""

from __future__ import annotations

#: Table 6 of the dissertation (follower 1), as printed: (low, high) of each error range
TABLE6 = {
    "pid": {"distance_error": (-0.02, 0.035), "bearing_error": (-0.15, 0.05)},
    "flatness": {"distance_error": (0.018, 0.0), "bearing_error": (0.1, 0.0)},
}

CONTROLLER_TITLES = {
    "open_loop": "open loop (nominal inputs, no feedback)",
    "pid_as_printed": "PID, eq 68 as printed (speed channel times v_j)",
    "pid": "PID, corrected (reference feedforward + PID)",
    "flatness": "flatness-based (eqs 63-66)",
}


def _fmt(x) -> str:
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
    closer = min(gaps, key=gaps.get)
    return (
        f"Table 6's PID ranges are closer to **{CONTROLLER_TITLES[closer]}** (summed gap of the range ends "
        f"{gaps[closer]:.3g} against {max(gaps.values()):.3g} for the other form)."
    )


def metrics_table(metrics: dict) -> list[str]:
    """One row per controller and robot."""
    rows = [
        "| controller | robot | position error max / rms / final (m) | distance error min / max / final (m) "
        "| settling (s) | bearing error min / max / final (rad) | settling (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, robots in metrics["controllers"].items():
        for robot, m in robots.items():
            p = m["position_error"]
            cells = [name, robot, f"{_fmt(p['max'])} / {_fmt(p['rms'])} / {_fmt(p['final'])}"]
            for key in ("distance_error", "bearing_error"):
                if key in m:
                    e = m[key]
                    cells += [f"{_fmt(e['min'])} / {_fmt(e['max'])} / {_fmt(e['final'])}", _fmt(e["settling_time"])]
                else:
                    cells += ["-", "-"]
            rows.append("| " + " | ".join(cells) + " |")
    return rows


def render(result, figures: list[tuple[str, str]], notes: list[str] | None = None) -> str:
    """The Markdown report of one simulated scenario."""
    sc = result.scenario
    lines = [
        f"# Scenario `{sc.name}`",
        "",
        f"Duration {sc.duration} s, RK4 step {sc.dt} s, parameters m={sc.params.m}, I={sc.params.I}, "
        f"b={sc.params.b}, d={sc.params.d}, r={sc.params.r}. Leader from {list(sc.leader.start)} to "
        f"{list(sc.leader.goal)}; followers "
        + ", ".join(f"{f.name} (l={f.l}, phi={f.phi})" for f in sc.followers)
        + ".",
        "",
        "Distance and bearing are measured with eq 27 in the convention that inverts eq 28 "
        "(see `generated/ERRATA.md`); errors are measured minus desired. Settling: first time after "
        "which the error stays within 2 % of its initial value.",
        "",
        "## Table 6 (follower 1) against the dissertation",
        "",
        *table6_rows(result.metrics),
        "",
        table6_verdict(result.metrics),
        "",
        "## Metrics",
        "",
        *metrics_table(result.metrics),
        "",
    ]
    from flatsim.corrected import report_lines

    lines += report_lines(result.metrics)  # Table 4 at rest, leader on the torque plant
    if notes:
        lines += ["## Notes", "", *notes, ""]
    lines += ["## Figures", ""]
    for name, title in figures:
        lines += [f"### {title}", "", f"![{title}]({name})", ""]
    return "\n".join(lines)
