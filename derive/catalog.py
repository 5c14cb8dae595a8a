"""The functions that ``make derive`` emits, with their inputs, outputs and sources.

One entry per generated function; the NumPy module, the CasADi module and the equations
document are all rendered from this list, so the three always describe the same maps.
Long maps are written in named intermediate quantities (:mod:`derive.named`), which the
code computes under the same names and ``EQUATIONS.md`` lists under each formula.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from derive import flatness as fl
from derive import formation as fm
from derive import named as nm
from derive import projection as pj
from derive.named import Where
from derive.symbols import PARAMS, omega, v


@dataclass(frozen=True)
class Arg:
    """A function input: a column of symbols (shape ``(n,)``) or a ``k x 2`` matrix; ``doc`` gives units."""

    name: str
    symbols: sp.Matrix
    doc: str


@dataclass(frozen=True)
class Out:
    """A function output: a column ``(n,)`` or a ``k x 2`` matrix of expressions."""

    name: str
    exprs: sp.Matrix
    doc: str


@dataclass(frozen=True, eq=False)
class Spec:
    """One generated function (hashed by identity, so its emission can be cached).

    ``where`` lists the named intermediate quantities (:mod:`derive.named`) in which the
    outputs are written, in order; the code computes them under the same names.
    """

    name: str
    summary: str
    refs: str
    args: tuple[Arg, ...]
    outs: tuple[Out, ...]
    notes: str = ""
    where: Where = ()

    def expanded(self, out: Out) -> sp.Matrix:
        """``out`` in the inputs only (every named quantity replaced by its definition)."""
        return nm.expand(self.where, out.exprs)


def _col(*symbols: sp.Symbol) -> sp.Matrix:
    return sp.Matrix(list(symbols))


PARAMS_ARG = Arg("params", _col(*PARAMS), "[m, I, b, d, r] (Table 3) in kg, kg m^2, m, m, m")
STATE_ARG = Arg("state", pj.state, "[x, y, theta, v, omega] in m, m, rad, m/s, rad/s")
TORQUE_ARG = Arg("torque", pj.torque, "[tau_r, tau_l] wheel torques in N m")
KIN_STATE_ARG = Arg("state", fl.kin_state, "[x, y, theta, v] (eq 37) in m, m, rad, m/s")
KIN_INPUT_ARG = Arg("inputs", fl.kin_input, "[u_bar, omega] (eq 37) in m/s^2, rad/s")
EPS_ARG = Arg("epsilon", _col(fl.eps), "[epsilon] regularisation speed in m/s")
L_PHI_ARG = Arg("l_phi", _col(fm.l_ref, fm.phi_ref), "[l, phi] separation and bearing in m, rad")
JET_UNITS = ("m", "m/s", "m/s^2", "m/s^3", "m/s^4")


def _jet_arg(name: str, rows: sp.Matrix, what: str) -> Arg:
    units = ", ".join(JET_UNITS[: rows.shape[0]])
    return Arg(name, rows, f"{what} in {units} (row k: k-th time derivative)")


def specs() -> list[Spec]:
    """Every emitted function, in the order they appear in the generated files."""
    w5, s5, tau5 = nm.flat_to_state()
    wk, ks, ki = nm.kin_flat_to_state()
    w_ksf, ksf = nm.kin_state_to_flat()
    w_sf, sf = nm.state_to_flat()
    w_dec, dec = nm.kin_decouple()
    w_rate, rate = nm.kin_decouple_rate()
    w_td, td = nm.torque_decouple()
    w_ref, ref = nm.formation_reference()
    w_rf, rf = nm.formation_reference_flat()
    w_m, meas = nm.formation_measure()
    leader4 = sp.Matrix([list(fm.L[k]) for k in range(4)])
    leader5 = sp.Matrix([list(fm.L[k]) for k in range(5)])
    return [
        Spec(
            "dynamics",
            "Reduced torque model: state derivative.",
            "eqs 20-24 (derived; eqs 23-24 as printed have sign and factor errors)",
            (STATE_ARG, TORQUE_ARG, PARAMS_ARG),
            (Out("state_dot", pj.reduced_dynamics(), "d/dt [x, y, theta, v, omega] in m/s, m/s, rad/s, m/s^2, "
                                                      "rad/s^2"),),
        ),
        Spec(
            "inverse_dynamics",
            "Wheel torques that produce given rates of the quasi-velocities.",
            "eq 19 solved for tau",
            (STATE_ARG, Arg("rates", _col(*pj.v_bar_dot), "[v_dot, omega_dot] in m/s^2, rad/s^2"), PARAMS_ARG),
            (Out("torque", pj.torque_from_rates(), "[tau_r, tau_l] in N m"),),
        ),
        Spec(
            "constraint_force",
            "Lateral constraint force lambda of the no-side-slip constraint.",
            "eq 12 with eq 1 differentiated",
            (STATE_ARG, TORQUE_ARG, PARAMS_ARG),
            (Out("lambda", sp.Matrix([pj.constraint_multiplier()]), "[lambda] in N"),),
        ),
        Spec(
            "wheel_speeds",
            "Wheel spin rates from forward speed and yaw rate.",
            "eq 11",
            (Arg("v_bar", _col(v, omega), "[v, omega] in m/s, rad/s"), PARAMS_ARG),
            (Out("wheel_rates", pj.wheel_speeds(), "[theta_r_dot, theta_l_dot] in rad/s"),),
        ),
        Spec(
            "flat_to_state",
            "Torque-model state and wheel torques from the flat outputs F..F'''.",
            "eq 39 extended to the torque model (eq 19)",
            (_jet_arg("flat", fl.flat_rows(4), "rows F, F', F'', F'''"), PARAMS_ARG),
            (Out("state", s5, "[x, y, theta, v, omega] in m, m, rad, m/s, rad/s"),
             Out("torque", tau5, "[tau_r, tau_l] in N m")),
            "Forward branch v = |F'| > 0; singular where F' = 0.",
            w5,
        ),
        Spec(
            "state_to_flat",
            "Flat outputs F, F', F'' from the torque-model state and torques.",
            "eq 40 (corrected) with eq 23 (derived)",
            (STATE_ARG, TORQUE_ARG, PARAMS_ARG),
            (Out("flat", sf, "rows F, F', F'' in m, m/s, m/s^2"),),
            where=w_sf,
        ),
        Spec(
            "kin_dynamics",
            "Extended kinematic model with v as a state.",
            "eq 37",
            (KIN_STATE_ARG, KIN_INPUT_ARG),
            (Out("state_dot", fl.kinematic_dynamics(), "d/dt [x, y, theta, v] in m/s, m/s, rad/s, m/s^2"),),
        ),
        Spec(
            "kin_flat_to_state",
            "Extended kinematic state and input from F, F', F''.",
            "eq 39",
            (_jet_arg("flat", fl.flat_rows(3), "rows F, F', F''"),),
            (Out("state", ks, "[x, y, theta, v] in m, m, rad, m/s"),
             Out("inputs", ki, "[u_bar, omega] in m/s^2, rad/s")),
            "Forward branch v = |F'| > 0; singular where F' = 0.",
            wk,
        ),
        Spec(
            "kin_state_to_flat",
            "Flat outputs F, F', F'' from the extended kinematic state and input.",
            "eq 40 (corrected sign in F2'')",
            (KIN_STATE_ARG, KIN_INPUT_ARG),
            (Out("flat", ksf, "rows F, F', F'' in m, m/s, m/s^2"),),
            where=w_ksf,
        ),
        Spec(
            "kin_decouple",
            "Inputs [u_bar, omega] that realise F'' = delta (regularised at v = 0).",
            "eq 38 inverted, for eqs 51-52 and 63-64",
            (KIN_STATE_ARG, Arg("delta", fl.delta, "[delta_1, delta_2] = desired F'' in m/s^2"), EPS_ARG),
            (Out("inputs", dec, "[u_bar, omega] in m/s^2, rad/s"),),
            where=w_dec,
        ),
        Spec(
            "kin_decouple_rate",
            "Time derivative of kin_decouple's output along the closed loop.",
            "d/dt of eq 38 inverted",
            (KIN_STATE_ARG, Arg("delta", fl.delta, "[delta_1, delta_2] in m/s^2"),
             Arg("delta_dot", fl.delta_dot, "[delta_1_dot, delta_2_dot] in m/s^3"), EPS_ARG),
            (Out("input_rates", rate, "[u_bar_dot, omega_dot] in m/s^3, rad/s^2"),),
            where=w_rate,
        ),
        Spec(
            "torque_decouple",
            "Rates [a_dot, omega_dot] realising F''' = mu on the torque model extended with a = v_dot.",
            "beyond the dissertation: third-order linearisation of eqs 22-24",
            (STATE_ARG, Arg("a", _col(fl.a), "[a] = v_dot, the extension state, in m/s^2"),
             Arg("mu", fl.mu, "[mu_1, mu_2] = desired F''' in m/s^3"), EPS_ARG),
            (Out("rates", td, "[a_dot, omega_dot] in m/s^3, rad/s^2"),),
            "Torques then follow from inverse_dynamics(state, [a, omega_dot]).",
            w_td,
        ),
        Spec(
            "formation_reference",
            "Follower reference F_ref..F_ref''' from the leader's flat jet and heading jet.",
            "eqs 28-30 with the leader heading theta_j (see ERRATA)",
            (_jet_arg("leader_flat", leader4, "leader rows F..F'''"),
             Arg("leader_heading", fm.theta_j, "[theta_j, theta_j_dot, theta_j_ddot, theta_j_dddot] in rad, rad/s, "
                                               "rad/s^2, rad/s^3"),
             L_PHI_ARG),
            (Out("flat", ref, "follower reference rows F..F''' in m, m/s, m/s^2, m/s^3"),),
            "Row k depends on inputs of order <= k only; never divides by the leader's speed.",
            w_ref,
        ),
        Spec(
            "formation_reference_flat",
            "Follower reference F_ref..F_ref''' from the leader's flat jet L..L'''' alone.",
            "eqs 60-61 in flat output space",
            (_jet_arg("leader_flat", leader5, "leader rows F..F''''"), L_PHI_ARG),
            (Out("flat", rf, "follower reference rows F..F''' in m, m/s, m/s^2, m/s^3"),),
            "Row k depends on leader rows 0..k+1 only; singular where the leader is at rest.",
            w_rf,
        ),
        Spec(
            "formation_measure",
            "Separation distance and bearing of a follower to its leader.",
            "eq 27 (convention that inverts eq 28; see ERRATA)",
            (Arg("leader_pose", _col(fm.x_j, fm.y_j, fm.theta_j[0]), "[x_j, y_j, theta_j] in m, m, rad"),
             Arg("follower_position", _col(fm.x_i, fm.y_i), "[x_i, y_i] in m")),
            (Out("l_phi", meas, "[l, phi] in m, rad; phi in (-pi, pi]"),),
            where=w_m,
        ),
    ]
