"""Analysis of the table: worst follower per run, spread over followers, and the tolerated
range of a parameter around its nominal value (:class:`Tolerance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from flatsim.schema import is_number
from flatsim.sweep.spec import Study, Sweep, Vary


def compared(sweep: Sweep, rows: list[dict]) -> list[str]:
    """Controllers in the table, in their first-seen order."""
    return list(dict.fromkeys(r["controller"] for r in rows))


def worst(rows: list[dict], metric: str) -> dict[tuple[int, str], float | None]:
    """``{(run, controller): worst follower value of metric}``; None when the run failed or
    diverged (counts as exceeding any threshold)."""
    out: dict[tuple[int, str], float | None] = {}
    for r in rows:
        if r["robot"] == "leader":
            continue
        key = (int(r["run"]), r["controller"])
        v = r[metric] if r["status"] == "ok" else None
        if v is None or (key in out and out[key] is None):
            out[key] = None
        else:
            out[key] = max(v, out.get(key, -math.inf))
    return out


#: per-robot metric whose spread over the followers shows the spread of a team metric
PER_ROBOT = {"formation_error_max": "position_error_max", "formation_error_rms": "position_error_rms",
             "formation_error_final": "position_error_final", "formation_shape_error_max": "shape_error_max",
             "formation_shape_error_final": "shape_error_final"}


def spread(rows: list[dict], metric: str) -> dict[tuple[int, str], tuple[float, float]]:
    """``{(run, controller): (min, max)}`` of ``metric`` over the followers of ok runs (a
    team metric: of its per-robot counterpart, :data:`PER_ROBOT`, so the band spans robots)."""
    metric = PER_ROBOT.get(metric, metric)
    out: dict[tuple[int, str], tuple[float, float]] = {}
    for r in rows:
        if r["robot"] == "leader" or r["status"] != "ok" or r[metric] is None:
            continue
        key = (int(r["run"]), r["controller"])
        lo, hi = out.get(key, (math.inf, -math.inf))
        out[key] = (min(lo, r[metric]), max(hi, r[metric]))
    return out


def study_rows(rows: list[dict], study: Study) -> list[dict]:
    """The rows of one study."""
    return [r for r in rows if r["study"] == study.name]


def by_value(rows: list[dict], study: Study, vary: Vary, metric: str,
             controller: str) -> list[tuple[float, list[float | None]]]:
    """``[(x, [worst value of each run at x])]`` sorted by x (numeric parameters)."""
    runs = {int(r["run"]): r[vary.name] for r in rows if r["controller"] == controller}
    values = worst([r for r in rows if r["controller"] == controller], metric)
    groups: dict[float, list[float | None]] = {}
    for run, x in sorted(runs.items()):
        groups.setdefault(float(x), []).append(values.get((run, controller)))
    return sorted(groups.items())


@dataclass(frozen=True)
class Tolerance:
    """The contiguous range of tested values around the nominal one where every run kept
    the criterion; ``first_exceeded`` the nearest tested values beyond it (None: none
    tested); ``crossing`` the interpolated value where the median worst metric reaches
    the threshold (upper side), when bracketed."""

    low: float | None
    high: float | None
    below: float | None
    above: float | None
    crossing: float | None
    nominal_value: float | None
    tested: tuple[float, float]


def tolerance(groups: list[tuple[float, list[float | None]]], threshold: float, nominal: float) -> Tolerance:
    """Tolerated range of a numeric parameter (see :class:`Tolerance`)."""
    xs = [x for x, _ in groups]
    ok = [all(v is not None and v <= threshold for v in vals) for _, vals in groups]
    med = [float(np.median(cast(list[float], vals))) if all(v is not None for v in vals) else math.inf
           for _, vals in groups]
    i0 = int(np.argmin([abs(x - nominal) for x in xs]))
    tested = (xs[0], xs[-1])
    if not ok[i0]:
        return Tolerance(None, None, None, None, None, med[i0], tested)
    lo = hi = i0
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(xs) - 1 and ok[hi + 1]:
        hi += 1
    crossing = None
    if hi < len(xs) - 1 and math.isfinite(med[hi + 1]) and med[hi + 1] > med[hi]:
        crossing = xs[hi] + (threshold - med[hi]) * (xs[hi + 1] - xs[hi]) / (med[hi + 1] - med[hi])
        crossing = min(max(crossing, xs[hi]), xs[hi + 1])
        if crossing == xs[hi]:  # e.g. a threshold of 0: nothing to interpolate
            crossing = None
    return Tolerance(xs[lo], xs[hi], xs[lo - 1] if lo > 0 else None, xs[hi + 1] if hi < len(xs) - 1 else None,
                     crossing, med[i0], tested)


def num_text(x: float | None) -> str:
    """A number as shown in tables and sentences: 3 significant digits, ``-`` for None."""
    if x is None:
        return "-"
    if x == 0:
        return "0"
    return f"{x:.3g}"


def describe(t: Tolerance, vary: Vary, metric_value_unit: str = "") -> str:
    """One table cell: the tolerated range, where it was first exceeded, the crossing."""
    if t.low is None:
        return f"exceeded at nominal ({num_text(t.nominal_value)}{metric_value_unit})"
    one_sided_low = t.below is None and t.low == t.tested[0] and t.low <= vary.nominal
    if one_sided_low or t.low == t.high:
        text = f"up to {num_text(t.high)}"
    else:
        text = f"{num_text(t.low)} to {num_text(t.high)}"
    beyond = []
    if t.below is not None and not one_sided_low:
        beyond.append(f"{num_text(t.below)}")
    if t.above is not None:
        beyond.append(f"{num_text(t.above)}")
    if beyond:
        text += f" (exceeded at {' and '.join(beyond)}"
        text += f"; crosses near {num_text(t.crossing)})" if t.crossing is not None else ")"
    else:
        text += " (never exceeded in the tested range)"
    return text


def within(rows: list[dict], metric: str, threshold: float, controller: str) -> tuple[int, int]:
    """``(runs within threshold, runs)`` of a controller."""
    values = worst([r for r in rows if r["controller"] == controller], metric)
    return sum(v is not None and v <= threshold for v in values.values()), len(values)


def shown(sweep: Sweep, study: Study) -> list[str]:
    """Metrics a study plots and tabulates: its criteria's, else the sweep's, then its own."""
    return list(dict.fromkeys([*(c.metric for c in study.criteria), *([] if study.criteria else [sweep.metric]),
                               *study.metrics]))


def numeric_vary(study: Study) -> Vary | None:
    """The study's x axis: its first numeric parameter (None if there is none)."""
    for v in study.vary:
        if v.values is None or all(is_number(x) for x in v.values):
            return v
    return None
