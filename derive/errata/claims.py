"""The testable claims of chapters 3-6 that SymPy decides; the others are the review stage's."""

from __future__ import annotations

import numpy as np
import sympy as sp

from derive import flatness as fl
from derive import printed as pr
from derive import projection as pj
from derive.errata.compare import TABLE3
from derive.errata.latex import plain
from derive.errata.numbers import ZERO, num
from derive.errata.record import AMBIGUOUS, ClaimResult
from derive.symbols import omega, v


def _result(key: str, status: str | None, measured: str | None) -> ClaimResult:
    c_ = next(c_ for c_ in pr.CLAIMS if c_.key == key)
    return ClaimResult(c_.key, c_.where, c_.line, c_.quote, status, measured)


def claim_spin() -> ClaimResult:
    """Section 3.2's wheel-direction sentence against eq 11 inverted."""
    wr, wl = sp.symbols("w_r w_l", real=True)
    sol = sp.solve(list(pj.wheel_speeds() - sp.Matrix([wr, wl])), [v, omega], dict=True)[0]
    same = [float(sol[q].subs({wr: 1, wl: 1}).subs(TABLE3)) for q in (v, omega)]
    opposite = [float(sol[q].subs({wr: 1, wl: -1}).subs(TABLE3)) for q in (v, omega)]
    text_holds = abs(same[0]) < ZERO and abs(same[1]) > ZERO and abs(opposite[1]) < ZERO
    swapped = abs(same[1]) < ZERO and abs(opposite[0]) < ZERO
    # the sentence does not say whether "direction" is the wheel rate of eq 11 or the motor's rotation sense
    status = "reproduced" if text_holds else (AMBIGUOUS if swapped else "not reproduced")
    return _result("spin", status,
                       f"eq 11 inverted: v = {plain(sol[v])}, omega = {plain(sol[omega])}. Equal speeds in the same "
                       f"direction (1 rad/s each) give v = {num(same[0])} m/s, omega = {num(same[1])}: a straight "
                       "line; "
                       f"opposite directions give v = {num(opposite[0])}, omega = {num(opposite[1])} rad/s: a spin. "
                       "Read with eq 11's wheel rates (both positive when rolling forward) the text swaps the two "
                       "cases; read with 'direction' as each motor's rotation sense seen from outside the robot "
                       "(the two motors mounted mirror-wise, so equal wheel rates are opposite motor senses) the "
                       "text is right. The sentence does not say which, so it is ambiguous, not wrong.")


def claim_singular() -> ClaimResult:
    """Section 4.2.1: eq 38 is invertible iff ``v != 0``."""
    det = sp.simplify(fl.decoupling_matrix().det())
    ok = sp.simplify(det - v) == 0
    return _result("singular", "reproduced" if ok else "not reproduced", f"det J = {plain(det)}.")


def claim_stable() -> ClaimResult:
    """Section 4.4 and 5.2.2.2: the chosen gains make ``s^2 + rho_1 s + rho_0`` Hurwitz?"""
    sets = {"leader x (2, 1)": (2, 1), "leader y (9, 6)": (9, 6)}
    for name, g in pr.eqs_63_66().data["gains"].items():
        sets[f"{name} x ({g['rho0']}, {g['rho1']})"] = (float(g["rho0"]), float(g["rho1"]))
        sets[f"{name} y ({g['rho0t']}, {g['rho1t']})"] = (float(g["rho0t"]), float(g["rho1t"]))
    texts, ok = [], True
    for name, (r0, r1) in sets.items():
        roots = np.roots([1.0, r1, r0])
        ok &= bool(np.all(roots.real < 0))
        texts.append(f"{name}: max Re(root) = {num(roots.real.max())}")
    return _result("stable", "reproduced" if ok else "not reproduced",
                       "Roots of s^2 + rho_1 s + rho_0 (rho_0, rho_1): " + "; ".join(texts) + ".")


def claim_cost() -> ClaimResult:
    """Section 6.2: flatness reduces computational cost (no baseline is given)."""
    s5, tau5 = fl.flat_to_state()
    exprs = list(s5) + list(tau5)
    reps, reduced = sp.cse(exprs, order="canonical")
    ops_flat = int(sum(sp.count_ops(e) for _, e in reps) + sum(sp.count_ops(e) for e in reduced))
    reps2, reduced2 = sp.cse(list(pj.reduced_dynamics()), order="canonical")
    ops_dyn = int(sum(sp.count_ops(e) for _, e in reps2) + sum(sp.count_ops(e) for e in reduced2))
    steps = 15000
    return _result("cost", "untestable as stated",
                       f"No baseline is named. Measured: state and torques at any instant from F..F''' cost {ops_flat} "
                       f"operations (CSE) with no integration, the plan one 6 x 6 solve (eq 47); reproducing one "
                       f"15 s state by integrating eq 24 at 1 ms costs {steps} RK4 steps x 4 x {ops_dyn} operations.")


#: claims whose test needs a simulation or an integration (measured by the review stage)
MEASURED = ("open_loop_fig13", "pid_ranges", "converges", "table6", "pid_saturates")
_SYMBOLIC = {"spin": claim_spin, "singular": claim_singular, "stable": claim_stable, "cost": claim_cost}


def claims() -> tuple[ClaimResult, ...]:
    """Every testable claim of chapters 3-6 in the order of the text; measured ones left open."""
    return tuple(_SYMBOLIC[c_.key]() if c_.key in _SYMBOLIC else _result(c_.key, None, None) for c_ in pr.CLAIMS)
