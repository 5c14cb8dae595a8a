"""The claims of chapters 4-6 that only a simulation or an integration can test.

One function per claim key of :data:`MEASURED`; each completes the symbolic stage's
open entry (key, where, line, quote) with a status and what was measured.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from derive.errata.numbers import snum, tolerance, vec
from derive.errata.record import DIFFERS, MATCHES, NOT_REPRODUCED, REPRODUCED, UNTESTABLE, ClaimResult, Verdict
from flatsim import thesis
from review.convention import EQ49, follower_errors, metric_convention, settling_rule
from review.open_loop import open_loop
from review.runs import thesis_run
from review.table6 import printed_rows


def _printed(ranges: dict[str, tuple[float, float]]) -> tuple[tuple[str, str], tuple[str, str]]:
    """Printed ranges as the text's strings (their last digit sets the tolerance)."""
    return tuple(tuple(f"{x:g}" for x in ranges[err]) for err in ("distance_error", "bearing_error"))


def claim_open_loop_fig13(_: dict[str, Verdict]) -> tuple[str, str]:
    """Figure 13's open-loop end point (0.78, 1.25) against open-loop runs of this toolkit."""
    target = np.array(thesis.FIG13_END)
    runs = {"derived model from the plan's heading": open_loop("derived", "thesis")[-1, :2],
            "derived model from theta(0) = 0": open_loop("derived", "thesis", theta0=0.0)[-1, :2],
            "eq 23 as printed": open_loop("eq 23", "thesis")[-1, :2],
            "thesis scenario open_loop leader": thesis_run()["states"]["open_loop"]["leader"][-1, :2]}
    close = [k for k, p in runs.items() if np.linalg.norm(p - target) < 0.05]
    return (REPRODUCED if close else NOT_REPRODUCED,
            "; ".join(f"{k}: ends at {vec(p)} m" for k, p in runs.items())
            + ". The open-loop end point depends only on the model and the start; none is near (0.78, 1.25).")


def claim_pid_ranges(_: dict[str, Verdict]) -> tuple[str, str]:
    """Section 5.2.2.1's PID error ranges against eq 68 as printed in the thesis scenario."""
    sim = thesis_run()
    printed = {"follower1": printed_rows()["pid"], "follower2": _printed(thesis.FOLLOWER2_PID_RANGES)}
    texts, ok, sign = [], True, 1
    for rob, (dist, bear) in printed.items():
        for ctrl in ("pid_as_printed", "pid"):
            errs, sign = follower_errors(sim, ctrl, rob)
            got_d = (errs["distance_error"]["min"], errs["distance_error"]["max"])
            got_b = (errs["bearing_error"]["min"], errs["bearing_error"]["max"])
            if ctrl == "pid_as_printed":
                for pr_range, got in ((dist, got_d), (bear, got_b)):
                    tol = tolerance(pr_range)
                    ok &= all(abs(float(p_) - g_) <= tol for p_, g_ in zip(pr_range, got, strict=True))
            texts.append(f"{rob} {ctrl}: distance {snum(got_d[0])} to {snum(got_d[1])} m (printed {dist[0]} to "
                         f"{dist[1]}), bearing {snum(got_b[0])} to {snum(got_b[1])} rad (printed {bear[0]} to "
                         f"{bear[1]})")
    return (REPRODUCED if ok else NOT_REPRODUCED,
            f"In {EQ49}; {metric_convention(sign)}: " + "; ".join(texts) + ".")


def claim_converges(_: dict[str, Verdict]) -> tuple[str, str]:
    """Section 5.2.2.2: the flatness controller's distance and bearing errors converge to zero."""
    sim = thesis_run()
    texts, ok, sign = [], True, 1
    for rob in ("follower1", "follower2"):
        errs, sign = follower_errors(sim, "flatness", rob)
        for err, e in errs.items():
            ok &= abs(e["final"]) < 1e-4
            st = e["settling_time"]
            settle = f"settled after {snum(st)} s" if st is not None else "not settled by t = 15 s"
            texts.append(f"{rob} {err.split('_')[0]}: initial {snum(e['initial'])}, final {snum(e['final'])}, {settle}")
    return (REPRODUCED if ok else NOT_REPRODUCED,
            f"Flatness controller, errors in {EQ49} ({metric_convention(sign)}); settling as flatsim.metrics "
            f"defines it ({settling_rule()}): " + "; ".join(texts) + ".")


def claim_table6(verdicts: dict[str, Verdict]) -> tuple[str, str]:
    """Table 6, as a claim: see the completed ``table 6`` verdict."""
    v_ = verdicts["table 6"]
    status = {MATCHES: REPRODUCED, DIFFERS: NOT_REPRODUCED}.get(v_.verdict, UNTESTABLE)
    return status, v_.derived + " (see the table 6 entry)."


def claim_pid_saturates(_: dict[str, Verdict]) -> tuple[str, str]:
    """Section 5.2.3: raising PID gains saturates it; flatness gains rise freely."""
    texts = []
    for k in (1.0, 5.0):
        sim = thesis_run(k)
        parts = []
        for ctrl in ("pid_as_printed", "pid", "flatness"):
            fol = sim["metrics"]["controllers"][ctrl]["follower1"]
            cmd = sim["inputs"][ctrl]["follower1"]
            parts.append(f"{ctrl} rms distance error {snum(fol['distance_error']['rms'])} m, peak |v| "
                         f"{snum(np.max(np.abs(cmd[:, 0])))} m/s, peak |omega| {snum(np.max(np.abs(cmd[:, 1])))} rad/s")
        texts.append(f"gains x{snum(k)}: " + ", ".join(parts))
    return (UNTESTABLE,
            "The text names no actuator limit, and the unicycle plant has none, so nothing can saturate; "
            "follower 1: " + "; ".join(texts) + ".")


MEASURED: dict[str, Callable[[dict[str, Verdict]], tuple[str, str]]] = {
    "open_loop_fig13": claim_open_loop_fig13,
    "pid_ranges": claim_pid_ranges,
    "converges": claim_converges,
    "table6": claim_table6,
    "pid_saturates": claim_pid_saturates,
}


def complete(claim: ClaimResult, verdicts: dict[str, Verdict]) -> ClaimResult:
    """``claim`` with its status and measurement, if the symbolic stage left them open."""
    if claim.status is not None:
        return claim
    if claim.key not in MEASURED:
        raise KeyError(f"claims: no measurement for the open claim {claim.key!r}")
    status, measured = MEASURED[claim.key](verdicts)
    return replace(claim, status=status, measured=measured)


__all__ = ["MEASURED", "complete"]
