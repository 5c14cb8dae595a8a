"""Table 6 (follower 1 error ranges) against the thesis scenario simulated by this toolkit.

The printed numbers are :data:`flatsim.thesis.TABLE6`, the one transcription; their last
printed digit sets the tolerance (written with ``:g``, ``0.0`` prints as the text's ``0``).
"""

from __future__ import annotations

from dataclasses import replace

from derive.errata.numbers import snum, tolerance
from derive.errata.record import DIFFERS, MATCHES, Verdict
from flatsim import thesis
from review.convention import EQ49, follower_errors, metric_convention
from review.runs import thesis_run

#: the simulated variants Table 6's PID row can be compared with
PID_FORMS = {"pid_as_printed": "eq 68 as printed", "pid": "eq 68 corrected (feedforward)"}


def printed_rows() -> dict[str, tuple[tuple[str, str], tuple[str, str]]]:
    """Table 6 as printed strings: controller -> (distance range (m), bearing range (rad))."""
    return {ctrl: tuple(tuple(f"{x:g}" for x in cols[err]) for err in ("distance_error", "bearing_error"))
            for ctrl, cols in thesis.TABLE6.items()}


def measured(sim: dict) -> tuple[dict[str, dict[str, dict[str, float]]], int]:
    """Follower 1 error summaries in eq 49's sign per simulated controller, and the metrics' sign."""
    out: dict = {}
    sign = 1
    for key in ("pid_as_printed", "pid", "flatness"):
        out[key], sign = follower_errors(sim, key, "follower1")
    return out, sign


def range_gap(printed: tuple[tuple[str, str], tuple[str, str]], got: dict[str, dict[str, float]]) -> float:
    """Sum of ``|printed - simulated|`` over the four range ends (distance and bearing, min and max).

    The measure of closeness is this review's choice (an implementation choice, not the text's).
    """
    total = 0.0
    for err, rng in zip(("distance_error", "bearing_error"), printed, strict=True):
        total += abs(float(rng[0]) - got[err]["min"]) + abs(float(rng[1]) - got[err]["max"])
    return total


def closer_form(rows: dict, meas: dict) -> str:
    """Which PID form Table 6's PID row is closer to, in eq 49's sign, computed."""
    gaps = {k: range_gap(rows["pid"], meas[k]) for k in PID_FORMS}
    best = min(gaps, key=gaps.get)
    other = max(gaps, key=gaps.get)
    return (f"In {EQ49}, Table 6's PID row is closer to {PID_FORMS[best]} ({best}) than to {PID_FORMS[other]}: "
            f"summed gap of the four range ends {snum(gaps[best])} against {snum(gaps[other])} (the gap measure is "
            "this review's choice).")


def check_table_6(symbolic: Verdict) -> Verdict:
    """The ``table 6`` verdict, from the symbolic stage's entry (quote, line) and the thesis run."""
    rows = printed_rows()
    printed = "; ".join(f"{k}: distance {a[0]} to {a[1]} m, bearing {b_[0]} to {b_[1]} "
                        "rad" for k, (a, b_) in rows.items())
    meas, sign = measured(thesis_run())
    sim_key = {"pid": "pid_as_printed", "flatness": "flatness"}
    lines, bad, derived = [], 0, []
    for ctrl, cols in rows.items():
        for err, printed_range in zip(("distance_error", "bearing_error"), cols, strict=True):
            e = meas[sim_key[ctrl]][err]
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
              f"(pid_as_printed); errors in {EQ49} ({metric_convention(sign)}). The PID row reads as the "
              "range min to max; the flatness row ('0.018 to 0') as the initial value decaying to the final one. "
              + "; ".join(lines) + ". " + closer_form(rows, meas))
    conseq = ""
    if bad:
        both = {"pid": meas["pid_as_printed"], "flatness": meas["flatness"]}
        width = {c_: e_["distance_error"]["max"] - e_["distance_error"]["min"] for c_, e_ in both.items()}
        bwidth = {c_: e_["bearing_error"]["max"] - e_["bearing_error"]["min"] for c_, e_ in both.items()}
        holds = width["flatness"] < width["pid"] and bwidth["flatness"] < bwidth["pid"]
        conseq = ("The printed PID ranges understate the printed PID law: its distance error spans "
                  f"{snum(width['pid'])} m and its bearing error {snum(bwidth['pid'])} rad, against "
                  f"{snum(width['flatness'])} m and {snum(bwidth['flatness'])} rad for the flatness controller, so "
                  "Table 6's conclusion (flatness has the narrower range) "
                  f"{'still holds, by a wider margin' if holds else 'does NOT hold'}.")
    return replace(symbolic, verdict=DIFFERS if bad else MATCHES, printed=printed,
                   derived="simulated: " + "; ".join(derived), detail=detail, consequence=conseq)
