"""The measured consequences of the differences that need an integration or a simulation.

One function per ``ref`` of :data:`CONSEQUENCES`; each is called only for a verdict that
the symbolic stage found ``differs`` and marked ``measured_by_review``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from derive.errata.numbers import num, snum, vec
from flatsim import thesis
from review.convention import EQ49, follower_errors
from review.open_loop import open_loop, plan_states
from review.runs import thesis_run


def _final_and_deviation(run: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, float]:
    return run[-1, :2], float(np.max(np.linalg.norm(run[:, :2] - plan[:, :2], axis=1)))


def consequence_eq_23() -> str:
    """Eq 23: open-loop runs of the printed and derived models (RK4, 10 ms)."""
    plan = plan_states("thesis")
    der_end, der_dev = _final_and_deviation(open_loop("derived", "thesis"), plan)
    p_end, p_dev = _final_and_deviation(open_loop("eq 23", "thesis"), plan)
    turn = plan_states("turning")
    t_der, t_p = open_loop("derived", "turning"), open_loop("eq 23", "turning")
    return (f"Driven by the Table 4 plan's open-loop torques (eq 19 solved for tau, RK4 10 ms), the derived model "
            f"ends at {vec(der_end)} m (max deviation {num(der_dev)} m from the planned F1, F2); eq 23 as printed "
            f"drives the robot backwards to {vec(p_end)} m (max deviation {num(p_dev)} m). On a 90 degree turn "
            f"(east to north, 0.1 m/s) the printed yaw sign turns it the other way: final heading "
            f"{num(t_p[-1, 2])} rad instead of {num(turn[-1, 2])} (derived model {num(t_der[-1, 2])}).")


def consequence_eq_24() -> str:
    """Eq 24: as eq 23 on the straight plan; the missing inertia factor on a turn."""
    plan = plan_states("thesis")
    p_end, p_dev = _final_and_deviation(open_loop("eq 24", "thesis"), plan)
    turn = plan_states("turning")
    t24, t23 = open_loop("eq 24", "turning"), open_loop("eq 23", "turning")
    t3 = thesis.TABLE3
    gain = t3["d"] ** 2 * t3["m"] + t3["I"]  # yaw inertia about the axle midpoint (eq 19)
    return (f"On the Table 4 plan tau_r = tau_l, so only the sign matters and eq 24 as printed ends at {vec(p_end)} m "
            f"(max deviation {num(p_dev)} m), like eq 23. On the 90 degree turn the yaw row's torque gain is "
            f"-{num(gain)} times the derived one: final heading {num(t24[-1, 2])} rad (eq 24) vs {num(t23[-1, 2])} "
            f"(eq 23 as printed) vs {num(turn[-1, 2])} planned; final position {vec(t24[-1, :2])} m vs "
            f"{vec(turn[-1, :2])} planned.")


def consequence_eq_68() -> str:
    """Eq 68: printed PID against PID with feedforward in the thesis scenario."""
    sim = thesis_run()
    out = []
    for ctrl in ("pid_as_printed", "pid"):
        de = follower_errors(sim, ctrl, "follower1")[0]["distance_error"]
        out.append(f"{ctrl}: follower 1 distance error {snum(de['min'])} to {snum(de['max'])} m "
                   f"(rms {snum(de['rms'])}, final {snum(de['final'])})")
    return f"Thesis scenario (flatsim.simulate), errors in {EQ49}: " + "; ".join(out) + "."


def consequence_table_4() -> str:
    """Table 4: open loop from Table 4's heading vs the plan's, and the flatness leader's final heading."""
    plan = plan_states("thesis")
    run = open_loop("derived", "thesis", theta0=0.0)
    err = float(np.linalg.norm(run[-1, :2] - plan[-1, :2]))
    lead = thesis_run()["states"]["flatness"]["leader"]
    return (f"No flat-output plan of eq 47 can start or stop at heading 0 on this straight line: started at Table 4's "
            f"theta(0) = 0 with the plan's open-loop torques, the derived model ends at {vec(run[-1, :2])} m, "
            f"{num(err)} m from the goal (1.5, 0.5); started at the plan's heading it ends on the goal. In the thesis "
            f"scenario the flatness-controlled leader, started at heading 0, ends at heading {num(lead[-1, 2])} rad, "
            "not Table 4's 0.")


CONSEQUENCES: dict[str, Callable[[], str]] = {
    "eq 23": consequence_eq_23,
    "eq 24": consequence_eq_24,
    "eq 68": consequence_eq_68,
    "table 4": consequence_table_4,
}
