"""Formation errors in the dissertation's sign (eq 49: reference minus measured), whatever the metrics use.

The review never assumes the sign of ``metrics.json``: :func:`metric_sign` measures it on
the run (the metric's initial distance error against ``l_ref - l`` measured here with
:func:`flatsim.model.formation_measure` at ``t = 0``), and :func:`eq49` turns a metric
summary into eq 49's sign. So the errata read the same before and after a change of the
metric convention, and say which convention the metrics use.
"""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np

from flatsim import metrics, model, thesis

#: the convention the errata state every error in
EQ49 = "eq 49 sign (reference minus measured: l_ref - l, phi_ref - phi)"


def metric_sign(sim: dict[str, Any], controller: str, robot: str, l_ref: float, parent: str = "leader") -> int:
    """``+1`` if the metrics report ``l_ref - l`` (eq 49), ``-1`` if ``l - l_ref``.

    Raises ``ValueError`` if the metric's initial distance error is neither (a metric that
    this review does not understand).
    """
    states = sim["states"][controller]
    measured = model.formation_measure(states[parent][0, :3], states[robot][0, :2])
    eq49_initial = l_ref - float(np.asarray(measured)[0])
    got = sim["metrics"]["controllers"][controller][robot]["distance_error"]["initial"]
    scale = max(abs(eq49_initial), 1e-9)
    if abs(got - eq49_initial) <= 1e-6 * scale:
        return 1
    if abs(got + eq49_initial) <= 1e-6 * scale:
        return -1
    raise ValueError(f"review: {controller} {robot} initial distance error {got} is neither l_ref - l "
                     f"({eq49_initial}) nor its negative")


def eq49(summary: dict[str, Any], sign: int) -> dict[str, Any]:
    """A metric error summary (min, max, initial, final, rms, ...) in eq 49's sign."""
    if sign == 1:
        return dict(summary)
    out = dict(summary)
    out["min"], out["max"] = -summary["max"], -summary["min"]
    for key in ("initial", "final"):
        if key in summary:
            out[key] = -summary[key]
    return out


def metric_convention(sign: int) -> str:
    """How ``metrics.json`` signs the errors, measured on the run."""
    return ("metrics.json reports reference minus measured (eq 49)" if sign == 1
            else "metrics.json reports measured minus reference; the errata flip it to eq 49")


def settling_rule() -> str:
    """The settling criterion of :func:`flatsim.metrics.settling_time`, as its docstring states it."""
    doc = inspect.getdoc(metrics.settling_time) or "see flatsim.metrics.settling_time"
    return " ".join(doc.split("\n\n")[0].split())


def follower_errors(sim: dict[str, Any], controller: str, robot: str) -> tuple[dict[str, dict[str, Any]], int]:
    """``{distance_error, bearing_error}`` summaries of a thesis follower in eq 49's sign, and the metric sign."""
    sign = metric_sign(sim, controller, robot, thesis.TABLE5[robot]["l"])
    fol = sim["metrics"]["controllers"][controller][robot]
    return {err: eq49(fol[err], sign) for err in ("distance_error", "bearing_error")}, sign
