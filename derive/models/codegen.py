"""Emit one model's maps: the catalog entries, the NumPy and CasADi modules, EQUATIONS.md section.

The maps of a :class:`~derive.models.pipeline.Derived` become :class:`derive.catalog.Spec`
entries named ``<model>_<map>`` and are printed by the same emitter as the differential
drive's torque model (:mod:`derive.emit`: header, one CSE per function, operation counts),
into ``generated/<model>_numpy.py`` and ``generated/<model>_casadi.py``. The NumPy module
also holds ``MODEL``, the model's names, units, defaults and limits, which
:mod:`flatsim.models` reads (numbers and names come from here, never typed twice).
"""

from __future__ import annotations

import json

import sympy as sp

from derive.catalog import Arg, Out, Spec
from derive.document import block, tex
from derive.emit import CASADI_IMPORT, HEADER, NUMPY_HELPERS, casadi_function, numpy_function, op_count
from derive.models import lagrange
from derive.models.pipeline import EPS, Derived, rows
from derive.symbols import F

JET_UNITS = ("m", "m/s", "m/s^2", "m/s^3", "m/s^4")
#: the maps every platform has (each with one output), in order; ``limit_values`` follows if it has limits
MODEL_MAPS = ("dynamics", "flat_to_state", "flat_to_input", "state_to_flat", "state_to_jet", "decouple",
              "tracking_dynamics", "plant_input", "flat_to_tracking_state")
#: the maps of a platform with a torque-level model (:mod:`derive.models.lagrange`), after the others
TORQUE_MAPS = ("torque_dynamics", "inverse_dynamics", "constraint_forces", "kinetic_energy", "flat_to_torque_state",
               "flat_to_torque")


def display_count(spec) -> int:
    """How many numbered displays the ``EQUATIONS.md`` section of ``spec`` has (one per map output)."""
    return len(MODEL_MAPS) + bool(spec.limits) + (len(TORQUE_MAPS) if spec.has_torque_model else 0)


def _per_second(unit: str) -> str:
    return unit + "^2" if unit.endswith("/s") else unit + "/s"


def torque_catalog(d: Derived) -> list[Spec]:
    """The torque-level maps of one model (eqs 12-24 generalised), empty without a torque model."""
    s = d.spec
    if not s.has_torque_model:
        return []
    n = s.name
    tm = lagrange.torque_model(s)
    every = (*s.params, *s.dynamic_params)
    params = Arg("params", sp.Matrix(len(every), 1, [p.symbol for p in every]),
                 "[" + ", ".join(p.symbol.name for p in every) + "] in " + ", ".join(p.unit for p in every)
                 + " (kinematic, then torque-model parameters)")
    state = Arg("state", sp.Matrix(tm.state), _units(d, tm.state))
    torque = Arg("torque", sp.Matrix(s.torques), _units(d, s.torques))
    nu = [q for q, _ in s.quasi]
    rates = Arg("rates", lagrange.quasi_rates(s),
                "[" + ", ".join(r_.name for r_ in lagrange.quasi_rates(s)) + "] in "
                + ", ".join(_per_second(s.units[q.name]) for q in nu))
    flat = Arg("flat", lagrange.flat_rows(s), _jet_doc(tm.flat_order + 1))
    k = s.constraints.shape[0]
    return [
        Spec(f"{n}_torque_dynamics", "Torque-level model x' = f(x, tau).",
             "eqs 20-24 for this platform (Euler-Lagrange, eq 12, projected on S(q), eqs 14-19; derived)",
             (state, torque, params), (Out("state_dot", tm.dynamics, "d/dt " + _units(d, tm.state) + "/s"),)),
        Spec(f"{n}_inverse_dynamics", "Torques that give the quasi-velocity rates nu'.",
             "eq 19 solved for tau (derived)", (state, rates, params),
             (Out("torque", tm.inverse, _units(d, s.torques)),)),
        Spec(f"{n}_constraint_forces", "Constraint forces lambda of eq 12 along a motion (state and nu').",
             "eq 12 on the admissible motion (derived)", (state, rates, params),
             (Out("lambda", tm.multipliers, f"[lambda_1..lambda_{k}] in N (one per constraint row)"),),
             "The lateral force each no-slip constraint carries (compare with a friction limit)."),
        Spec(f"{n}_kinetic_energy", "Kinetic energy T on the admissible motion.",
             "the spec's kinetic energy with q' = S(q) nu (eq 16)", (state, params),
             (Out("energy", sp.Matrix([tm.energy]), "[T] in J"),)),
        Spec(f"{n}_flat_to_torque_state", f"Torque-model state from the flat jet F..F^({tm.flat_order}).",
             "eq 39 for the torque model (from the proved parametrisation)", (flat, params),
             (Out("state", tm.flat_state, _units(d, tm.state)),), s.branch),
        Spec(f"{n}_flat_to_torque", f"Torques from the flat jet F..F^({tm.flat_order}).",
             "eq 19 on the flat parametrisation (derived, proved)", (flat, params),
             (Out("torque", tm.flat_torque, _units(d, s.torques)),), s.branch),
    ]


def _units(d: Derived, symbols) -> str:
    names = ", ".join(s.name for s in symbols)
    units = ", ".join(d.spec.units[s.name] for s in symbols)
    return f"[{names}] in {units}"


def _jet_doc(k: int) -> str:
    return f"rows F, F', ... (derivatives 0..{k - 1} of the flat output) in {', '.join(JET_UNITS[:k])}"


def catalog(d: Derived) -> list[Spec]:
    """The emitted maps of one model, in order."""
    s = d.spec
    n = s.name
    x, u = sp.Matrix(s.state), sp.Matrix(s.inputs)
    xi, mu = sp.Matrix(s.tracking_state), sp.Matrix(s.tracking_inputs)
    r, K = d.relative_degree, s.flat_order
    params = Arg("params", sp.Matrix(len(s.params), 1, list(s.param_symbols)),
                 "[" + ", ".join(p.symbol.name for p in s.params) + "] in "
                 + (", ".join(p.unit for p in s.params) or "(none)"))
    state = Arg("state", x, _units(d, s.state))
    inputs = Arg("inputs", u, _units(d, s.inputs))
    tstate = Arg("tracking_state", xi, _units(d, s.tracking_state) + " (state, then the tracking extension)")
    tinputs = Arg("tracking_inputs", mu, _units(d, s.tracking_inputs))
    flat = Arg("flat", rows(K + 1), _jet_doc(K + 1))
    w = sp.Matrix(sp.symbols("w_1 w_2", real=True))
    out = [
        Spec(f"{n}_dynamics", "State derivative x' = f(x, u).",
             "eqs 9 and 37 for this platform (q' = S(q) nu, integrated quasi-velocities)",
             (state, inputs, params), (Out("state_dot", d.dynamics, "d/dt " + _units(d, s.state) + "/s"),)),
        Spec(f"{n}_flat_to_state", "State from the flat jet F..F^(K).", "eq 39 for this platform (stated, proved)",
             (flat, params), (Out("state", sp.Matrix(s.flat_state), _units(d, s.state)),),
             f"{s.branch}; proved by the derivation (eq 34)."),
        Spec(f"{n}_flat_to_input", "Inputs from the flat jet F..F^(K).", "eq 39 for this platform (stated, proved)",
             (flat, params), (Out("inputs", sp.Matrix(s.flat_input), _units(d, s.inputs)),),
             f"{s.branch}; proved by the derivation (eq 34)."),
        Spec(f"{n}_state_to_flat", "Flat output F from the state.", "eq 35 for this platform",
             (state, params), (Out("flat", sp.Matrix(s.flat_output), "[F1, F2] in m"),)),
        Spec(f"{n}_state_to_jet", f"Flat output derivatives F..F^({r - 1}) from the tracking state.",
             "eq 40 for this platform (derived)",
             (tstate, params), (Out("jet", d.jet, _jet_doc(r)),)),
        Spec(f"{n}_decouple", f"Tracking inputs that realise F^({r}) = w (1/speed regularised with epsilon).",
             "eq 38 inverted, for eqs 51-52 (derived)",
             (tstate, Arg("w", w, f"[w_1, w_2] = desired F^({r}) in {JET_UNITS[r]}"),
              Arg("epsilon", sp.Matrix([EPS]), f"[epsilon] regularisation of 1/{s.speed.name}, in m/s"), params),
             (Out("tracking_inputs", d.decouple, _units(d, s.tracking_inputs)),),
             "Exact for epsilon = 0 (singular where the speed is zero)."),
        Spec(f"{n}_tracking_dynamics", "Derivative of the tracking state (state and extension).",
             "eq 37 with the dynamic extension",
             (tstate, tinputs, params), (Out("rates", d.tracking_dynamics, "d/dt tracking_state"),)),
        Spec(f"{n}_plant_input", "Model inputs from the tracking state and the tracking inputs.",
             "the dynamic extension's output map",
             (tstate, tinputs, params), (Out("inputs", sp.Matrix(s.plant_input), _units(d, s.inputs)),)),
        Spec(f"{n}_flat_to_tracking_state", f"Tracking state from the flat jet F..F^({r - 1}).",
             "eq 39 for the tracking state (stated, proved)",
             (Arg("flat", rows(r), _jet_doc(r)), params),
             (Out("tracking_state", sp.Matrix(s.tracking_from_flat), _units(d, s.tracking_state)),), s.branch),
    ]
    assert tuple(m.name.removeprefix(f"{n}_") for m in out) == MODEL_MAPS
    if s.limits:
        out.append(Spec(f"{n}_limit_values", "Values of the limited quantities along a flat jet.",
                        "physical limits of this platform",
                        (flat, params),
                        (Out("values", sp.Matrix([sp.Abs(lim.expr) for lim in s.limits]),
                             "[" + ", ".join(f"|{lim.doc}|" for lim in s.limits) + "] in "
                             + ", ".join(lim.unit for lim in s.limits)),)))
    return out + torque_catalog(d)


def metadata(d: Derived, specs: list[Spec]) -> dict:
    """``MODEL``: names, units, defaults, limits and map names of one model (JSON-able)."""
    s = d.spec
    return {
        "name": s.name,
        "title": s.title,
        "state_names": [q.name for q in s.state],
        "input_names": [q.name for q in s.inputs],
        "param_names": [p.symbol.name for p in s.params],
        "param_units": {p.symbol.name: p.unit for p in s.params},
        "default_params": {p.symbol.name: p.default for p in s.params},
        "flat_names": [str(e) for e in s.flat_output],
        "flat_order": s.flat_order,
        "relative_degree": d.relative_degree,
        "tracking_state_names": [q.name for q in s.tracking_state],
        "tracking_input_names": [q.name for q in s.tracking_inputs],
        "limit_names": [lim.name for lim in s.limits],
        "limits": {lim.name: lim.default for lim in s.limits},
        "limit_units": {lim.name: lim.unit for lim in s.limits},
        "units": {k: s.units[k] for k in sorted(s.units)},
        "maps": [sp_.name for sp_ in specs],
        "proved": list(d.proofs),
        **(_torque_metadata(d) if s.has_torque_model else {}),
    }


def _torque_metadata(d: Derived) -> dict:
    """``MODEL["torque"]``: names, units and defaults of the torque-level model."""
    s = d.spec
    tm = lagrange.torque_model(s)
    every = (*s.params, *s.dynamic_params)
    return {"torque": {
        "state_names": [q.name for q in tm.state],
        "torque_names": [q.name for q in s.torques],
        "rate_names": [q.name for q in lagrange.quasi_rates(s)],
        "param_names": [p.symbol.name for p in every],
        "param_units": {p.symbol.name: p.unit for p in every},
        "default_params": {p.symbol.name: p.default for p in every},
        "flat_order": tm.flat_order,
        "proved": list(tm.proofs),
    }}


def numpy_text(d: Derived, specs: list[Spec], numbers: dict[str, tuple[int, ...]]) -> str:
    """``generated/<model>_numpy.py``."""
    s = d.spec
    doc = (f'"""Model ``{s.name}``: {s.title}, as NumPy functions over leading batch axes.\n\n'
           f"Emitted from derive/models/{s.name}.py. ``MODEL`` holds the names, units, defaults and limits;\n"
           "every map takes ``params`` last, in ``MODEL['param_names']`` order.\n"
           '"""\n\n')
    meta = json.dumps(metadata(d, specs), indent=4, sort_keys=True)
    names = ", ".join(f'"{sp_.name}"' for sp_ in specs)
    body = "\n\n".join(numpy_function(sp_, numbers.get(sp_.name, ())) for sp_ in specs)
    return (HEADER.format(source=f"derive/models/{s.name}.py, derive/models/codegen.py") + doc + NUMPY_HELPERS
            + f"\n__all__ = [\"MODEL\", {names}]\n\nMODEL = {meta}\n\n\n" + body)


def casadi_text(d: Derived, specs: list[Spec], numbers: dict[str, tuple[int, ...]]) -> str:
    """``generated/<model>_casadi.py``."""
    s = d.spec
    doc = (f'"""Model ``{s.name}``: {s.title}, as CasADi SX Functions (one robot per call).\n\n'
           "``functions()`` returns ``{name: casadi.Function}``, same names, inputs and outputs as the NumPy\n"
           f"module ``{s.name}_numpy``.\n"
           '"""\n\n')
    builders = "\n".join(f'    "{sp_.name}": _{sp_.name},' for sp_ in specs)
    body = "\n\n".join(casadi_function(sp_, numbers.get(sp_.name, ())) for sp_ in specs)
    footer = ("\n\n_BUILDERS = {\n" + builders + "\n}\n\n\n"
              "def functions():\n"
              '    """Build every Function: ``{name: casadi.Function}``."""\n'
              "    return {name: build() for name, build in _BUILDERS.items()}\n")
    return (HEADER.format(source=f"derive/models/{s.name}.py, derive/models/codegen.py") + doc + CASADI_IMPORT
            + "\n\n" + body + footer)


#: left-hand sides of the displayed outputs
LHS = {"state_dot": "\\dot x", "state": "x", "torque": "\\tau", "lambda": "\\lambda", "energy": "T",
       "inputs": "u", "flat": "F", "jet": "[F; \\dots; F^{(r-1)}]",
       "tracking_inputs": "\\mu", "rates": "\\dot\\xi", "tracking_state": "\\xi",
       "values": "\\text{limited values}"}


def _display(lhs: str, exprs: sp.Matrix, number: int) -> list[str]:
    """One numbered display; a long one in common subexpressions ``c_k`` listed under it."""
    expr = exprs[0] if exprs.shape == (1, 1) else exprs
    if sp.count_ops(exprs) <= 2000:  # larger ones never fit (and printing them whole takes seconds)
        text = block(lhs, expr, number)
        if max(len(line) for line in text.splitlines()) <= 180:
            return [text]
    (p, q) = F[1]
    speed = sp.Symbol("sigma_F", positive=True)
    named = exprs.subs(p**2 + q**2, speed**2)
    reps, reduced = sp.cse(list(named), symbols=sp.numbered_symbols("c"), order="canonical")
    short = sp.Matrix(exprs.shape[0], exprs.shape[1], reduced)
    if max(len(line) for line in block(lhs, short, number).splitlines()) > 180:  # a long product left: expand it
        short = short.applyfunc(lambda e: sp.expand(e) if len(tex(e)) > 170 else e)
    out = [block(lhs, short[0] if short.shape == (1, 1) else short, number), "where\n"]
    if named != exprs:
        out.append(block(tex(speed), sp.sqrt(p**2 + q**2)))
    out += [block(tex(c), e) for c, e in reps]
    return out


def markdown(d: Derived, specs: list[Spec], first: int) -> tuple[str, dict[str, tuple[int, ...]]]:
    """The ``EQUATIONS.md`` section of one model, numbered from ``(G first)``, and the numbers per map."""
    s = d.spec
    def tl(items) -> str:
        return ", ".join(tex(e) for e in items)

    lines = [f"## Model `{s.name}`: {s.title}", "",
             f"Spec `derive/models/{s.name}.py`; {s.refs}. Coordinates $q = [{tl(s.coordinates)}]^T$,"
             f" state $[{tl(s.state)}]^T$, inputs $[{tl(s.inputs)}]^T$,"
             f" flat output $F = ({tl(s.flat_output)})$; {s.branch}.", ""]
    if s.params:
        lines += ["| parameter | unit | default | meaning |", "|---|---|---|---|"]
        lines += [f"| ${tex(p.symbol)}$ | {p.unit} | {p.default} | {p.doc} |" for p in s.params]
        lines.append("")
    lines += [block("A(q)", s.constraints), block("S(q)", d.null_space)]
    if s.has_torque_model:
        tm = lagrange.torque_model(s)
        dyn = ", ".join(f"${tex(p.symbol)}$ ({p.unit}, default {p.default}: {p.doc})" for p in s.dynamic_params)
        lines += [f"Torque-level model (derive/models/lagrange.py, eqs 12-24 generalised): torques "
                  f"$[{tl(s.torques)}]^T$, state $[{tl(tm.state)}]^T$; parameters {dyn}.", "",
                  block("T", s.kinetic_energy), block("P", sp.expand(s.actuator_power)),
                  block("M(q)", lagrange.mass_matrix(s)), block("E(q)", lagrange.input_matrix(s)),
                  block("\\bar{M}", tm.mass), block("\\bar{V}", tm.velocity_terms), block("\\bar{E}", tm.input_matrix)]
    numbers: dict[str, tuple[int, ...]] = {}
    k = first
    for sp_ in specs:
        for o in sp_.outs:
            lines += _display(LHS.get(o.name, o.name), o.exprs, k)
            lines.append(f"*`{sp_.name}` (output `{o.name}`): {sp_.summary} {op_count(sp_).total} operations "
                         "after CSE.*\n")
            numbers[sp_.name] = (*numbers.get(sp_.name, ()), k)
            k += 1
    lines += [f"Relative degree $r = {d.relative_degree}$. Proved identically zero before emission:", ""]
    lines += [f"- {p}" for p in d.proofs]
    if s.has_torque_model:
        lines += [f"- {p}" for p in lagrange.torque_model(s).proofs]
    lines += ["", "| function | computes | operations after CSE |", "|---|---|---|"]
    lines += [f"| `{sp_.name}` | {sp_.summary} | {op_count(sp_).text()} |" for sp_ in specs]
    return "\n".join(lines) + "\n", numbers
