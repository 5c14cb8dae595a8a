"""Symbols named as in the dissertation, and time differentiation on jets.

The derivation works with plain symbols for every quantity and its time derivatives (a
*jet*), and differentiates along time with :func:`d_dt`, which applies the chain rule
``d/dt f = sum_k  df/ds_k * ds_k/dt`` with ``ds_k/dt`` given by a map. This keeps every
expression a polynomial/trigonometric function of plain symbols, which prints directly to
code.
"""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp

#: time
t = sp.Symbol("t", real=True)

# Table 3 parameters: mass about the CM, inertia about the CM, half axle, CM offset ahead
# of the axle midpoint, wheel radius.
m, I, b, d, r = sp.symbols("m I b d r", positive=True)  # noqa: E741 (I as in the text)
PARAMS: tuple[sp.Symbol, ...] = (m, I, b, d, r)
PARAM_NAMES: tuple[str, ...] = ("m", "I", "b", "d", "r")

# Configuration q = [x, y, theta] of the axle midpoint (eq 9) and its velocities.
x, y, theta = sp.symbols("x y theta", real=True)
x_dot, y_dot, theta_dot = sp.symbols("x_dot y_dot theta_dot", real=True)
x_ddot, y_ddot, theta_ddot = sp.symbols("x_ddot y_ddot theta_ddot", real=True)

# Quasi-velocities v_bar = [v, omega] (eq 9) and their rates.
v, omega = sp.symbols("v omega", real=True)
v_dot, omega_dot = sp.symbols("v_dot omega_dot", real=True)

# Inputs: wheel torques (eq 13), extended-kinematic input u_bar = v_dot (eq 37).
tau_r, tau_l = sp.symbols("tau_r tau_l", real=True)
u_bar = sp.Symbol("u_bar", real=True)

# Constraint multiplier (eq 12).
lam = sp.Symbol("lambda", real=True)

# Leader-follower geometry (eq 27): separation distance and bearing.
l_ref, phi_ref = sp.symbols("l phi", real=True)

# Named intermediate quantities of the compact forms (:mod:`derive.named`); the generated
# code computes them under these names, EQUATIONS.md prints them under the LaTeX names below.
h_1, h_2, n_1, n_2 = sp.symbols("h_1 h_2 n_1 n_2", real=True)
nu_eps, nu_eps_dot = sp.symbols("nu_eps nu_eps_dot", real=True)
u_1, u_2, w_1, w_2 = sp.symbols("u_1 u_2 w_1 w_2", real=True)
alpha = sp.Symbol("alpha", real=True)
sigma, sigma_dot, sigma_ddot = sp.symbols("sigma sigma_dot sigma_ddot", real=True)
kappa, kappa_dot, kappa_ddot = sp.symbols("kappa kappa_dot kappa_ddot", real=True)
beta, dx_ji, dy_ji = sp.symbols("beta dx_ji dy_ji", real=True)

#: highest flat-output derivative that appears anywhere (F'''' for the formation maps)
FLAT_ORDER = 4


def flat_symbols(prefix: str = "F") -> list[tuple[sp.Symbol, sp.Symbol]]:
    """Return the flat-output jet ``[(F1, F2), (F1_d1, F2_d1), ...]`` up to FLAT_ORDER.

    Row ``k`` holds the ``k``-th time derivative of the flat outputs ``F = (x, y)``
    (eq 35).
    """
    rows = []
    for k in range(FLAT_ORDER + 1):
        suffix = "" if k == 0 else f"_d{k}"
        rows.append(
            (
                sp.Symbol(f"{prefix}1{suffix}", real=True),
                sp.Symbol(f"{prefix}2{suffix}", real=True),
            )
        )
    return rows


#: the flat-output jet F, F', F'', F''', F''''
F = flat_symbols("F")


def flat_jet_derivatives(rows: list[tuple[sp.Symbol, sp.Symbol]]) -> dict[sp.Symbol, sp.Expr]:
    """Map each flat-jet symbol to its time derivative (the next row of the jet)."""
    jet: dict[sp.Symbol, sp.Expr] = {}
    for k in range(len(rows) - 1):
        for i in range(2):
            jet[rows[k][i]] = rows[k + 1][i]
    return jet


def d_dt(
    expr: sp.Expr | sp.MatrixBase,
    jet: Mapping[sp.Symbol, sp.Expr],
    constants: tuple[sp.Symbol, ...] = PARAMS,
):
    """Total time derivative of ``expr`` along the jet ``{symbol: d symbol / dt}``.

    ``constants`` are time-invariant (the Table 3 parameters by default). Raises
    ``ValueError`` if ``expr`` depends on a symbol that is neither in the jet nor constant,
    since its derivative would silently be taken as zero.
    """
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(lambda e: d_dt(e, jet, constants))
    unknown = expr.free_symbols - set(jet) - set(constants)
    if unknown:
        names = ", ".join(sorted(str(s) for s in unknown))
        raise ValueError(f"d_dt: no time derivative known for {names}")
    return sp.Add(*[sp.diff(expr, s) * ds for s, ds in jet.items() if expr.has(s)])


def latex_names() -> dict[sp.Symbol, str]:
    """LaTeX names for the symbols whose code names are not already LaTeX."""
    names: dict[sp.Symbol, str] = {
        x_dot: r"\dot{x}",
        y_dot: r"\dot{y}",
        theta_dot: r"\dot{\theta}",
        x_ddot: r"\ddot{x}",
        y_ddot: r"\ddot{y}",
        theta_ddot: r"\ddot{\theta}",
        v_dot: r"\dot{v}",
        omega_dot: r"\dot{\omega}",
        u_bar: r"\bar{u}",
        lam: r"\lambda",
        l_ref: r"l^{ref}",
        phi_ref: r"\phi^{ref}",
        h_1: "h_1", h_2: "h_2", n_1: "n_1", n_2: "n_2",
        nu_eps: r"\nu_\epsilon", nu_eps_dot: r"\dot\nu_\epsilon",
        u_1: "u_1", u_2: "u_2", w_1: "w_1", w_2: "w_2", alpha: r"\alpha",
        sigma: r"\sigma", sigma_dot: r"\dot\sigma", sigma_ddot: r"\ddot\sigma",
        kappa: r"\kappa", kappa_dot: r"\dot\kappa", kappa_ddot: r"\ddot\kappa",
        beta: r"\beta", dx_ji: r"\Delta x", dy_ji: r"\Delta y",
        sp.Symbol("theta_j", real=True): r"\theta_j",
        sp.Symbol("theta_j_dot", real=True): r"\dot\theta_j",
        sp.Symbol("theta_j_ddot", real=True): r"\ddot\theta_j",
        sp.Symbol("theta_j_dddot", real=True): r"\dddot\theta_j",
        sp.Symbol("x_i", real=True): "x_i", sp.Symbol("y_i", real=True): "y_i",
        sp.Symbol("x_j", real=True): "x_j", sp.Symbol("y_j", real=True): "y_j",
        sp.Symbol("delta_1", real=True): r"\delta_1", sp.Symbol("delta_2", real=True): r"\delta_2",
        sp.Symbol("delta_1_dot", real=True): r"\dot\delta_1", sp.Symbol("delta_2_dot", real=True): r"\dot\delta_2",
        sp.Symbol("mu_1", real=True): r"\mu_1", sp.Symbol("mu_2", real=True): r"\mu_2",
        sp.Symbol("epsilon", positive=True): r"\epsilon",
        sp.Symbol("a", real=True): "a", sp.Symbol("a_dot", real=True): r"\dot a",
        # the platforms' rates (derive/models): steering, hitch angle, quasi-velocity rates
        sp.Symbol("delta_dot", real=True): r"\dot\delta", sp.Symbol("delta_ddot", real=True): r"\ddot\delta",
        sp.Symbol("phi_dot", real=True): r"\dot\phi",
    }
    accents = ["", r"\dot", r"\ddot", r"\dddot", r"\ddddot"]
    for prefix, tex in (("F", "F"), ("L", "F^{j}")):
        for k, row in enumerate(flat_symbols(prefix)):
            for i, s in enumerate(row):
                base = f"{tex}_{{{i + 1}}}"
                names[s] = base if k == 0 else f"{accents[k]} {base}"
    return names
