"""Table 6 (follower 1 error ranges) against the thesis scenario simulated by this toolkit.

The printed numbers are :data:`flatsim.thesis.TABLE6`, the one transcription; their last
printed digit sets the tolerance (written with ``:g``, ``0.0`` prints as the text's ``0``).
"""

from __future__ import annotations

from dataclasses import replace

from derive.errata.numbers import snum, tolerance
from derive.errata.record import DIFFERS, MATCHES, Verdict
from flatsim import thesis
from review.runs import thesis_run


def printed_rows() -> dict[str, tuple[tuple[str, str], tuple[str, str]]]:
    """Table 6 as printed strings: controller -> (distance range (m), bearing range (rad))."""
    return {ctrl: tuple(tuple(f"{x:g}" for x in cols[err]) for err in ("distance_error", "bearing_error"))
            for ctrl, cols in thesis.TABLE6.items()}


def measured(sim: dict) -> dict[str, dict[str, dict[str, float]]]:
    """Follower 1 error summaries in the dissertation's sign (eq 49: reference minus actual)."""
    out: dict = {}
    for ctrl, key in (("pid", "pid_as_printed"), ("flatness", "flatness")):
        fol = sim["metrics"]["controllers"][key]["follower1"]
        out[ctrl] = {}
        for err in ("distance_error", "bearing_error"):
            e = fol[err]
            out[ctrl][err] = {"min": -e["max"], "max": -e["min"], "initial": -e["initial"], "final": -e["final"]}
    return out


def check_table_6(symbolic: Verdict) -> Verdict:
    """The ``table 6`` verdict, from the symbolic stage's entry (quote, line) and the thesis run."""
    rows = printed_rows()
    printed = "; ".join(f"{k}: distance {a[0]} to {a[1]} m, bearing {b_[0]} to {b_[1]} "
                        "rad" for k, (a, b_) in rows.items())
    meas = measured(thesis_run())
    lines, bad, derived = [], 0, []
    for ctrl, cols in rows.items():
        for err, printed_range in zip(("distance_error", "bearing_error"), cols, strict=True):
            e = meas[ctrl][err]
            keys = ("min", "max") if ctrl == "pid" else ("initial", "final")
            got = (e[keys[0]], e[keys[1]])
            tol = tolerance(printed_range)
            ok = all(abs(float(p_) - g_) <= tol for p_, g_ in zip(printed_range, got, strict=True))
            bad += not ok
            unit = "m" if err.startswith("distance") else "rad"
            lines.append(f"{ctrl} {err.split('_')[0]} ({keys[0]} to {keys[1]}): printed {printed_range[0]} to "
                         f"{printed_range[1]}, simulated {snum(got[0])} to {snum(got[1])} {unit} "
                         f"({'reproduced' if ok else 'not reproduced'} at tolerance {snum(tol)})")
            derived.append(f"{ctrl} {err.split('_')[0]} {snum(got[0])} to {snum(got[1])} {unit}")
    detail = ("Thesis scenario (flatsim.simulate, Table 3-5 values, RK4 1 ms); 'PID' is eq 68 as printed "
              "(pid_as_printed); errors in the sign of eq 49 (reference minus measured). The PID row reads as the "
              "range min to max; the flatness row ('0.018 to 0') as the initial value decaying to the final one. "
              + "; ".join(lines) + ".")
    conseq = ""
    if bad:
        width = {c_: meas[c_]["distance_error"]["max"] - meas[c_]["distance_error"]["min"] for c_ in meas}
        bwidth = {c_: meas[c_]["bearing_error"]["max"] - meas[c_]["bearing_error"]["min"] for c_ in meas}
        holds = width["flatness"] < width["pid"] and bwidth["flatness"] < bwidth["pid"]
        conseq = ("The printed PID ranges understate the printed PID law: its distance error spans "
                  f"{snum(width['pid'])} m and its bearing error {snum(bwidth['pid'])} rad, against "
                  f"{snum(width['flatness'])} m and {snum(bwidth['flatness'])} rad for the flatness controller, so "
                  "Table 6's conclusion (flatness has the narrower range) "
                  f"{'still holds, by a wider margin' if holds else 'does NOT hold'}.")
    return replace(symbolic, verdict=DIFFERS if bad else MATCHES, printed=printed,
                   derived="simulated: " + "; ".join(derived), detail=detail, consequence=conseq)
