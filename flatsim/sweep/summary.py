"""The Markdown summary: answers (tolerated ranges, who leaves a criterion first), then one
section per study; :func:`write_report` writes it with its figures beside it.
"""

from __future__ import annotations

import functools
import json
import math
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from flatsim.io import write_atomic, write_text
from flatsim.schema import is_number
from flatsim.sweep.analysis import (
    Tolerance,
    by_value,
    compared,
    describe,
    num_text,
    numeric_vary,
    shown,
    study_rows,
    tolerance,
    within,
    worst,
)
from flatsim.sweep.spec import Criterion, Study, Sweep

#: axis and table labels of the metrics, with units
METRIC_LABELS = {
    "formation_shape_error_max": "max formation error (m)", "formation_shape_error_final": "final formation error (m)",
    "formation_error_max": "max error against own reference (m)",
    "formation_error_final": "final error against own reference (m)", "saturated_time": "time at the torque limit (s)",
    "torque_peak": "peak commanded wheel torque (N m)",
}


def metric_label(metric: str) -> str:
    """Readable name of a metric column (with its unit)."""
    return METRIC_LABELS.get(metric, metric.replace("_", " "))


def _label(ctrl: str) -> str:
    from flatsim.plots import STYLE  # matplotlib is imported only when a report is written

    return STYLE.get(ctrl, {}).get("label", ctrl)


def _criterion_text(c: Criterion) -> str:
    return c.label or f"{c.metric.replace('_', ' ')} <= {c.threshold:g}"


def answers(sweep: Sweep, rows: list[dict]) -> list[dict]:
    """Per study and criterion, per controller: the tolerated range (grid studies with one
    numeric parameter) or the share of runs within the threshold (others)."""
    out = []
    ctrls = compared(sweep, rows)
    for study in sweep.studies:
        srows = study_rows(rows, study)
        vary = numeric_vary(study)
        for c in study.criteria:
            entry: dict[str, Any] = {"study": study.name, "criterion": c, "vary": vary, "cells": {}, "tolerances": {}}
            for ctrl in ctrls:
                if study.draws is None and len(study.vary) == 1 and vary is not None:
                    t = tolerance(by_value(srows, study, vary, c.metric, ctrl), c.threshold, vary.nominal)
                    entry["tolerances"][ctrl] = t
                    entry["cells"][ctrl] = describe(t, vary)
                else:
                    k, n = within(srows, c.metric, c.threshold, ctrl)
                    entry["cells"][ctrl] = f"{k}/{n} runs within ({100 * k / n:.0f} %)" if n else "-"
            out.append(entry)
    return out


def _first_exceeded(t: Tolerance, nominal: float) -> tuple[float, float] | None:
    """``(distance from nominal, value)`` of the nearest exceeded value (the interpolated
    crossing on the upper side); None when nothing tested was exceeded."""
    sides = []
    if t.above is not None:
        x = t.crossing if t.crossing is not None else t.above
        sides.append((abs(x - nominal), x))
    if t.below is not None:
        sides.append((abs(nominal - t.below), t.below))
    return min(sides) if sides else None


def order_sentence(entry: dict) -> str:
    """Which controller exceeds the criterion first as the perturbation moves away from
    nominal; empty when none is exceeded within the tested range (beyond nominal)."""
    tol: dict[str, Tolerance] = entry["tolerances"]
    nominal = entry["vary"].nominal if entry["vary"] else 0.0
    at_nominal = [k for k, t in tol.items() if t.low is None]
    firsts = {k: _first_exceeded(t, nominal) for k, t in tol.items() if t.low is not None}
    exceeded = sorted((f, k) for k, f in firsts.items() if f is not None)
    if not exceeded:
        return ""
    steps: list[tuple[tuple[float, float], list[str]]] = []
    for f, k in exceeded:
        if steps and num_text(steps[-1][0][1]) == num_text(f[1]):
            steps[-1][1].append(k)
        else:
            steps.append((f, [k]))
    parts = []
    for f, ks in steps:
        how = "near" if any(f[1] == tol[k].crossing for k in ks) else "at"
        parts.append(" and ".join(_label(k) for k in ks) + (" together" if len(ks) > 1 else "")
                     + f" ({how} {num_text(f[1])})")
    text = "exceeded first by " + ", then ".join(parts)
    never = [_label(k) for k, f in firsts.items() if f is None]
    if never:
        text += f"; {' and '.join(never)} within it over the whole tested range"
    if at_nominal:
        text += f"; {' and '.join(_label(k) for k in at_nominal)} beyond it already at the nominal {num_text(nominal)}"
    return text + "."


def _margin(t: Tolerance, nominal: float) -> float:
    """How far from nominal a criterion holds: -1 exceeded at nominal, inf never exceeded."""
    if t.low is None:
        return -1.0
    first = _first_exceeded(t, nominal)
    return math.inf if first is None else first[0]


def head_to_head(group: list[dict], ctrls: list[str]) -> list[str]:
    """Per pair of controllers, in how many studies of ``group`` each is exceeded first."""
    lines = []
    studies = [e for e in group if e["tolerances"]]
    for i, a in enumerate(ctrls):
        for b in ctrls[i + 1 :]:
            counts = {"a": 0, "b": 0, "same": 0, "neither": 0}
            for e in studies:
                nominal = e["vary"].nominal
                ma, mb = _margin(e["tolerances"][a], nominal), _margin(e["tolerances"][b], nominal)
                if ma == mb:
                    counts["neither" if ma == math.inf else "same"] += 1
                else:
                    counts["a" if ma < mb else "b"] += 1
            lines.append(f"- {_label(a)} against {_label(b)}, over {len(studies)} studies: {_label(a)} exceeds it "
                         f"first in {counts['a']}, {_label(b)} first in {counts['b']}, both at the same tested value "
                         f"in {counts['same']}, neither in {counts['neither']}.")
    return lines


def _markdown_table(header: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines)


def study_table(sweep: Sweep, study: Study, rows: list[dict], metric: str) -> str:
    """Worst-follower ``metric`` at each tested value (median over repeats), per controller."""
    vary = numeric_vary(study)
    srows = study_rows(rows, study)
    ctrls = compared(sweep, rows)
    if vary is None or study.draws is not None:
        body = []
        for ctrl in ctrls:
            vals = [v for v in worst([r for r in srows if r["controller"] == ctrl], metric).values()]
            ok = [v for v in vals if v is not None]
            q = np.percentile(ok, [0, 50, 90, 100]) if ok else [math.nan] * 4
            body.append([_label(ctrl), str(len(vals)), str(len(vals) - len(ok)), *[num_text(float(x)) for x in q]])
        return _markdown_table(["controller", "runs", "failed/diverged", "min", "median", "90 %", "max"], body)
    groups = {ctrl: dict(by_value(srows, study, vary, metric, ctrl)) for ctrl in ctrls}
    xs = sorted({x for g in groups.values() for x in g})
    body = []
    for x in xs:
        cells = [num_text(x)]
        for ctrl in ctrls:
            vals = groups[ctrl].get(x, [])
            bad = sum(v is None for v in vals)
            ok = [v for v in vals if v is not None]
            cell = num_text(float(np.median(ok))) if ok else "-"
            if len(ok) > 1:
                cell += f" ({num_text(min(ok))}-{num_text(max(ok))})"
            if bad:
                cell += f" [{bad} failed]"
            cells.append(cell)
        body.append(cells)
    return _markdown_table([vary.label, *[_label(c) for c in ctrls]], body)


def render_summary(sweep: Sweep, rows: list[dict], figures: dict[str, str], notes: Iterable[str] = ()) -> str:
    """The Markdown summary: answers first, then one section per study."""
    ctrls = compared(sweep, rows)
    n_runs = len({r["run"] for r in rows})
    failed = {(r["run"], r["controller"]) for r in rows if r["status"] != "ok"}
    lines = [f"# {sweep.title}", ""]
    if sweep.intro:
        lines += [sweep.intro.strip(), ""]
    lines += [f"Sweep `{sweep.name}` (`{sweep.source}`) on scenario `{sweep.scenario}`: {n_runs} runs in "
              f"{len(sweep.studies)} studies, controllers {', '.join(_label(c) for c in ctrls)} simulated side by "
              f"side in every run; {len(rows)} table rows (run x controller x robot); "
              f"{len(failed)} controller runs failed or diverged. Values are the worst follower of each run.", ""]
    lines += [*[n for n in notes], ""] if notes else []
    entries = answers(sweep, rows)
    if entries:
        lines += ["## Answers", ""]
        groups: dict[str, list[dict]] = {}
        for e in entries:
            groups.setdefault(_criterion_text(e["criterion"]), []).append(e)
        for label, group in groups.items():
            lines += [f"### {label}", "",
                      "Tolerated range of each perturbation (the tested values where every run kept the criterion):",
                      ""]
            body = [[f"[{e['study']}](#{e['study'].lower()})" + (f": {e['vary'].label}" if e["vary"] else ""),
                     *[e["cells"][c] for c in ctrls]] for e in group]
            lines += [_markdown_table(["study", *[_label(c) for c in ctrls]], body), ""]
            sentences = [(e["study"], order_sentence(e)) for e in group]
            lines += [f"- **{name}**: {text}" for name, text in sentences if text]
            lines.append("")
            if len(ctrls) > 1 and any(e["tolerances"] for e in group):
                lines += ["Head to head (which controller leaves the criterion first as the perturbation grows):",
                          "", *head_to_head(group, ctrls), ""]
    for study in sweep.studies:
        lines += [f"## {study.name}", ""]
        if study.about:
            lines += [study.about.strip(), ""]
        desc = "; ".join(f"`{', '.join(v.keys)}` {'x' if v.op == 'scale' else '='} "
                         + (", ".join(num_text(x) if is_number(x) else str(x) for x in v.values) if v.values is not None
                            else f"{v.distribution} in [{num_text(v.low)}, {num_text(v.high)}]") for v in study.vary)
        extra = f", {study.draws} draws" if study.draws else ""
        extra += f", {study.repeats} seeds per point" if study.repeats > 1 else ""
        lines += [f"Varied: {desc}{extra}." + (f" Fixed: `{_flat(study.set)}`." if study.set else ""), ""]
        if study.name in figures:
            lines += [f"![{study.name}]({figures[study.name]})", ""]
        metrics = shown(sweep, study)
        for metric in metrics:
            lines += [f"{metric_label(metric)}, worst follower (median and range over seeds):", "",
                      study_table(sweep, study, rows, metric), ""]
        reasons = sorted({f"{r['controller']}: {r['reason']}" for r in study_rows(rows, study)
                          if r["status"] != "ok" and r["robot"] == "leader"})
        if reasons:
            lines += ["Failed or diverged:", "", *[f"- {x}" for x in reasons[:10]], ""]
    return "\n".join(lines).rstrip() + "\n"


def _flat(table: dict, prefix: str = "") -> str:
    parts = []
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            parts.append(_flat(v, key + "."))
        else:
            parts.append(f"{key} = {json.dumps(v)}")
    return ", ".join(parts)


def _copy(src: Path, dst: Path) -> None:
    shutil.copyfile(src, dst)


def write_report(out: Path, report: Path, sweep: Sweep, rows: list[dict], notes: Iterable[str] = ()) -> Path:
    """The summary as ``report`` with its figures copied to ``report``'s folder under
    ``<stem in lower case>/`` (e.g. ``docs/ROBUSTNESS.md`` and ``docs/robustness/*.png``)."""
    report = Path(report)
    folder = report.parent / report.stem.lower()
    figures = {}
    for study in sweep.studies:
        src = Path(out) / "figures" / f"{study.name}.png"
        if src.exists():
            folder.mkdir(parents=True, exist_ok=True)
            write_atomic(folder / src.name, functools.partial(_copy, src))
            figures[study.name] = f"{folder.name}/{src.name}"
    write_text(report, render_summary(sweep, rows, figures, notes))
    return report
