"""``generated/EQUATIONS.md``: every derived equation in LaTeX, for a human reviewer.

Equations are numbered (G1), (G2), ... (numbers are stable: new formulas are appended)
and each names the dissertation equation it derives and the generated function that
evaluates it. Long results are written in named intermediate quantities (the "where" list
under the formula, :mod:`derive.named`), the same names the generated code computes. Every
displayed line holds at most :data:`WIDTH` characters of LaTeX (longer sums are broken
with ``aligned``); math is in ``$$`` blocks on their own lines (GitHub-safe). The identity
checks of eq 34 are evaluated here, by the derivation, and their results printed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from derive import flatness as fl
from derive import lagrangian as lg
from derive import projection as pj
from derive.catalog import Spec
from derive.emit import op_count
from derive.named import Where
from derive.symbols import latex_names, tau_l, tau_r

_NAMES = latex_names()
#: at most this many characters of LaTeX on one displayed line
WIDTH = 200


def tex(expr) -> str:
    """LaTeX of ``expr`` with the dissertation's symbol names."""
    out = sp.latex(expr, symbol_names=_NAMES, mat_delim="", mat_str="bmatrix")
    return out.replace(r"\operatorname{atan}_{2}", r"\operatorname{atan2}")


def _terms_lines(expr: sp.Expr, width: int) -> list[str]:
    """``expr`` as LaTeX lines of at most ``width`` characters: a long sum is split between its terms."""
    whole = tex(expr)
    if len(whole) <= width or not isinstance(expr, sp.Add):
        if len(whole) > width and isinstance(expr, sp.Mul):
            coeff, rest = expr.as_independent(*[a for a in expr.args if isinstance(a, sp.Add)])
            adds = [a for a in sp.Mul.make_args(rest) if isinstance(a, sp.Add)]
            if adds:
                big = adds[0] if coeff != 1 else max(adds, key=lambda a: len(tex(a)))
                inner = _terms_lines(big, width - 20)
                others = sp.Mul(*[a for a in sp.Mul.make_args(rest) if a is not big])
                head = (tex(coeff * others) + " " if coeff * others != 1 else "") + r"\Big("
                return [head + inner[0], *inner[1:-1], inner[-1] + r"\Big)"] if len(inner) > 1 else [whole]
        return [whole]
    lines, line = [], ""
    for term in sp.Add.make_args(expr):
        t = tex(term)
        sub = _terms_lines(term, width) if len(t) > width and isinstance(term, sp.Mul) else [t]
        if len(sub) > 1:  # one long product: broken inside its largest sum
            head = sub[0] if not (lines or line) or sub[0].startswith("-") else "+ " + sub[0]
            lines += [*([line] if line else []), head, *sub[1:-1]]
            line = sub[-1]
            continue
        piece = t if not line else (t if t.startswith("-") else "+ " + t)
        if line and len(line) + len(piece) + 1 > width:
            lines.append(line)
            line = piece if piece.startswith(("-", "+")) else "+ " + piece
        else:
            line = f"{line} {piece}" if line else piece
    return lines + [line]


def _entry(expr: sp.Expr, width: int) -> str:
    """One expression, broken with ``aligned`` where it does not fit one line."""
    lines = _terms_lines(expr, width)
    if len(lines) == 1:
        return lines[0]
    return "\\begin{aligned}\n" + " \\\\\n".join(f"& {ln}" for ln in lines) + "\n\\end{aligned}"


def block(lhs: str, rhs, number: int | None = None) -> str:
    """A ``$$`` display: ``lhs = rhs`` with one matrix row per line, long entries broken."""
    tag = f" \\qquad \\text{{(G{number})}}" if number is not None else ""
    if isinstance(rhs, str):
        body = rhs
    elif isinstance(rhs, sp.MatrixBase):
        rows = []
        for i in range(rhs.rows):
            cells = [_entry(e, WIDTH - 10) for e in rhs.row(i)]
            joined = " & ".join(cells)
            rows.append(joined if len(joined) <= WIDTH and "\n" not in joined else " &\n".join(cells))
        body = "\\begin{bmatrix}\n" + " \\\\\n".join(rows) + "\n\\end{bmatrix}"
    else:
        lines = _terms_lines(sp.sympify(rhs), WIDTH - 10)
        body = lines[0] if len(lines) == 1 else (
            "\\begin{aligned}\n&" + " \\\\\n& ".join(lines) + "\n\\end{aligned}")
    return f"$$\n{lhs} = {body}{tag}\n$$\n"


def _needed(where: Where, exprs: sp.Matrix) -> Where:
    """The named quantities ``exprs`` depends on (transitively), in their order."""
    need = set(exprs.free_symbols)
    for item in reversed(where):
        if item.symbol in need:
            need |= item.expr.free_symbols
    return tuple(item for item in where if item.symbol in need)


def where_block(where: Where) -> str:
    """The "where" list: one aligned line per named quantity, then their code names and meanings."""
    lines = []
    for item in where:
        parts = _terms_lines(item.expr, WIDTH - 20)
        lines.append(f"{tex(item.symbol)} &= " + " \\\\\n&\\quad ".join(parts))
    math = "$$\n\\begin{aligned}\n" + " \\\\\n".join(lines) + "\n\\end{aligned}\n$$\n"
    legend = "\n".join(f"- `{item.symbol.name}`: {item.meaning}" for item in where)
    return f"where\n\n{math}\nNames in the generated code:\n\n{legend}\n"


@dataclass(frozen=True)
class Formula:
    """One numbered display: a derivation step (``expr``) or an output of an emitted function."""

    lhs: str
    ref: str
    expr: object = None
    function: str = ""
    output: str = ""


def _sections() -> list[tuple[str, str, list[Formula]]]:
    """(title, introduction, formulas) for each section, in G-number order (append only)."""
    return [
        (
            "Euler-Lagrange model (dissertation eqs 1-13)",
            "Configuration $q = [x, y, \\theta]^T$ of the axle midpoint; centre of mass a "
            "distance $d$ ahead on the heading; wheel tractions $\\tau_w / r$ at the "
            "contact points $b$ to either side.",
            [
                Formula("T", "kinetic energy: starting point of eq 12", lg.kinetic_energy()),
                Formula("M(q)", "inertia matrix, eq 13 (Hessian of T)", lg.mass_matrix()),
                Formula("V(q, \\dot{q})", "centripetal/Coriolis matrix, eq 13", lg.coriolis_matrix()),
                Formula("E(q)", "actuation matrix, eq 13 (virtual work)", lg.input_matrix()),
                Formula("A(q)", "no-side-slip constraint, eqs 1-2", lg.constraint_matrix()),
                Formula("\\lambda", "constraint force of eq 12 on the admissible motion",
                        function="constraint_force", output="lambda"),
            ],
        ),
        (
            "Null-space projection and reduced model (eqs 9-11, 14-24)",
            "Admissible velocities $\\dot q = S(q) \\bar v$ with $\\bar v = [v, \\omega]^T$.",
            [
                Formula("S(q)", "eq 9", pj.null_space()),
                Formula("A(q) S(q)", "eq 10: vanishes identically", pj.constraint_check()),
                Formula("\\bar{M}", "eqs 14-15, 19", pj.reduced_mass_matrix()),
                Formula("\\bar{V}", "eqs 18-19", pj.reduced_velocity_terms()),
                Formula("\\bar{E}", "eqs 14-15, 19", pj.reduced_input_matrix()),
                Formula("\\frac{d}{dt}[x, y, \\theta, v, \\omega]^T", "eqs 20-24 (compare eq 23)",
                        function="dynamics", output="state_dot"),
                Formula("[\\tau_r, \\tau_l]^T", "eq 19 solved for the torques", function="inverse_dynamics",
                        output="torque"),
                Formula("[\\dot\\theta_r, \\dot\\theta_l]^T", "eq 11", function="wheel_speeds", output="wheel_rates"),
            ],
        ),
        (
            "Flatness of the extended kinematic model (eqs 35-40)",
            "Flat outputs $F = (x, y)$ (eq 35); $v$ extended as a state (eq 37). "
            "Forward branch $v = |\\dot F| > 0$; $h$ is the heading vector and $n$ its left normal.",
            [
                Formula("\\frac{d}{dt}[x, y, \\theta, v]^T", "eq 37", function="kin_dynamics", output="state_dot"),
                Formula("J", "eq 38: $\\ddot F = J [\\bar u, \\omega]^T$, $\\det J = v$", fl.decoupling_matrix()),
                Formula("[x, y, \\theta, v]^T", "eq 39 (state)", function="kin_flat_to_state", output="state"),
                Formula("[\\bar u, \\omega]^T", "eq 39 (inputs)", function="kin_flat_to_state", output="inputs"),
                Formula("[F, \\dot F, \\ddot F]", "eq 40 (derived)", function="kin_state_to_flat", output="flat"),
                Formula("[\\bar u, \\omega]^T_{\\epsilon}", "eq 38 inverted, $1/v$ regularised",
                        function="kin_decouple", output="inputs"),
            ],
        ),
        (
            "Flatness of the torque model (extension of eqs 39-40)",
            "The torques need $\\dddot F$: $\\dot\\omega$ is the time derivative of "
            "$\\omega(\\dot F, \\ddot F)$ and the torques follow from eq 19 (G13) in $v, \\omega, \\dot v, "
            "\\dot\\omega$.",
            [
                Formula("[x, y, \\theta, v, \\omega]^T", "eq 39 extended", function="flat_to_state", output="state"),
                Formula("[\\tau_r, \\tau_l]^T", "eq 19 with the flat rates", function="flat_to_state",
                        output="torque"),
                Formula("[F, \\dot F, \\ddot F]", "eq 40 with $\\dot v$ from the reduced model",
                        function="state_to_flat", output="flat"),
            ],
        ),
        (
            "Leader-follower reference (eqs 27-30, 60-61)",
            "Follower reference from the leader's flat jet and heading $\\theta_j$ "
            "(eq 28 prints $\\theta_i$, inconsistent with eq 27; see ERRATA.md). The bearing is measured with the "
            "convention that inverts the reference. Rows are $F^{ref}, \\dot F^{ref}, \\ddot F^{ref}, "
            "\\dddot F^{ref}$.",
            [
                Formula("[F^{ref}; \\dots; \\dddot F^{ref}]", "eqs 28-30 with $\\theta_j$, one derivative further",
                        function="formation_reference", output="flat"),
                Formula("[l, \\phi]^T", "eq 27, consistent with eq 28", function="formation_measure", output="l_phi"),
                Formula("[F^{ref}; \\dots; \\dddot F^{ref}]", "eqs 60-61: the leader's heading jet from its flat jet",
                        function="formation_reference_flat", output="flat"),
            ],
        ),
        (
            "Closed-loop inversions (beyond the dissertation's text)",
            "What the flatness controllers evaluate at each step besides eq 38 inverted (G20).",
            [
                Formula("\\frac{d}{dt}[\\bar u, \\omega]^T_{\\epsilon}", "d/dt of eq 38 inverted along eq 37",
                        function="kin_decouple_rate", output="input_rates"),
                Formula("[\\dot a, \\dot\\omega]^T", "third-order linearisation of eqs 22-24 ($a = \\dot v$)",
                        function="torque_decouple", output="rates"),
            ],
        ),
    ]


@cache
def numbered() -> tuple[tuple[int, str, Formula], ...]:
    """Every formula with its G-number and section title."""
    out, n = [], 0
    for title, _, formulas in _sections():
        for f in formulas:
            n += 1
            out.append((n, title, f))
    return tuple(out)


def numbers_by_function() -> dict[str, tuple[int, ...]]:
    """``{generated function: its G-numbers}``, for the generated docstrings."""
    out: dict[str, tuple[int, ...]] = {}
    for n, _, f in numbered():
        if f.function:
            out[f.function] = (*out.get(f.function, ()), n)
    return out


def _formula_text(n: int, f: Formula, by_name: dict[str, Spec]) -> str:
    if not f.function:
        return block(f.lhs, f.expr, n) + f"\n*{f.ref}; a derivation step (no generated function).*\n"
    spec = by_name[f.function]
    out = next(o for o in spec.outs if o.name == f.output)
    expr = out.exprs[0] if out.exprs.shape == (1, 1) else out.exprs
    text = block(f.lhs, expr, n)
    used = _needed(spec.where, out.exprs)
    if used:
        text += "\n" + where_block(used)
    return text + (f"\n*{f.ref}; evaluated by `numpy_model.{spec.name}` and `casadi_model.functions()"
                   f"[\"{spec.name}\"]` (output `{out.name}`; {op_count(spec).total} operations after CSE for the "
                   "whole function).*\n")


def equations_markdown(specs: list[Spec]) -> str:
    """Render ``EQUATIONS.md``."""
    by_name = {s.name: s for s in specs}
    residuals = fl.identity_residuals()
    out = [
        "<!-- generated by `make derive` from derive/ (derive/document.py); do not edit. -->",
        "# Derived equations",
        "",
        "Every equation below is computed by `derive/` with SymPy from the kinetic energy, the",
        "virtual work of the wheel tractions and the no-side-slip constraint. Italic lines",
        "name the dissertation equation each one derives and the generated function that evaluates it;",
        "`ERRATA.md` compares the printed forms. Long results are written in named quantities, defined in",
        "the \"where\" list under the formula and computed under the same names by the generated code.",
        "Symbols: mass $m$, inertia $I$ about the CM, half axle $b$, CM offset $d$,",
        f"wheel radius $r$, torques ${tex(tau_r)}$, ${tex(tau_l)}$.",
        "",
    ]
    sections = _sections()
    numbers = iter(numbered())
    for title, intro, formulas in sections:
        out += [f"## {title}", "", intro, ""]
        for _ in formulas:
            n, _, f = next(numbers)
            out.append(_formula_text(n, f, by_name))
    out += ["## Identity checks (eq 34)", ""]
    out += [f"- {name}: residual {'is identically zero' if all(e == 0 for e in res) else 'NONZERO: ' + str(res)}"
            for name, res in residuals.items()]
    fn_numbers = numbers_by_function()
    out += ["", "## Generated functions", "",
            "| function | computes | dissertation | formula | operations after CSE |", "|---|---|---|---|---|"]
    out += [f"| `{s.name}` | {s.summary} | {s.refs} | {', '.join(f'G{k}' for k in fn_numbers.get(s.name, ()))} | "
            f"{op_count(s).text()} |" for s in specs]
    return "\n".join(out) + "\n"
