"""Deployable C: ``flatsim export-c --model NAME --out DIR`` (issue 16, item 4).

Writes self-contained C99 from CasADi's code generator (``casadi.CodeGenerator`` with
``with_header=True``, ``casadi_real`` = ``double``, no ``main``): one ``NAME.c`` and its
header ``NAME.h`` holding

- every generated map of the model (``NAME_dynamics``, ``NAME_flat_to_state``, ...: the C
  function names are the generated map names of :func:`model_functions`), and
- ``NAME_tracking``, the closed-loop flatness tracking controller of one robot (measured
  state, reference flat jet and gains in, commands out; :func:`tracking_function`),

with ``example.c`` (one call of the controller, printing the commands) and a generated
``README.md`` giving the calling convention. The code includes ``<math.h>`` only and links
against libm only. ``DIR`` is replaced as a whole (:func:`flatsim.io.staged_directory` with
the export's own file names), so a reader sees the old export or the new one, never a mix.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flatsim import io

if TYPE_CHECKING:
    import casadi as ca

    from flatsim.planning.models import Model

#: files an export directory may hold (what :func:`export_c` writes); anything else is the user's
EXPORT_FILES = re.compile(r"[A-Za-z0-9_]+\.(c|h)|README\.md")
#: regularisation speed of ``1/v`` in the example call (m/s, the default ``control.epsilon``)
EXAMPLE_EPSILON = 0.01


def known_models() -> list[str]:
    """The models that can be exported (:func:`flatsim.models.names`, imported on use: the CLI
    starts without NumPy)."""
    from flatsim import models

    return models.names()


def resolve(model: str | Model) -> Model:
    """:func:`flatsim.planning.models.resolve`, imported on use."""
    from flatsim.planning.models import resolve as find

    return find(model)


def _check_model(name: object) -> str:
    known = known_models()
    if not isinstance(name, str) or name not in known:
        raise ValueError(f"--model: unknown {name!r}; known: {', '.join(known)}")
    return name


def model_functions(model: str | Model) -> dict[str, ca.Function]:
    """``{C name: casadi.Function}`` of every generated map of ``model``, named ``"<model>_<map>"``.

    From ``flatsim.models.get(model).casadi_functions()``.

    Raises
    ------
    ValueError
        For an unknown model (one line naming ``--model`` and the known models).
    """
    found = model if not isinstance(model, str) else resolve(_check_model(model))
    return {f.name(): f for f in found.casadi_functions().values()}


def _diffdrive_tracking(ca_mod: Any) -> ca.Function:
    """The flatness law of :func:`flatsim.control.flatness_law` (eqs 49-52 with the eq 38
    inverse, as corrected there) for one robot, as an SX Function."""
    from flatsim.backend import CasadiBackend
    from flatsim.control import FLAT_GAINS, flatness_law

    state = ca_mod.SX.sym("state", 4)
    ref = ca_mod.SX.sym("ref", 3, 2)
    gains = ca_mod.SX.sym("gains", len(FLAT_GAINS))
    eps = ca_mod.SX.sym("epsilon", 1)
    rows = [[ref[k, 0], ref[k, 1]] for k in range(3)] + [[ca_mod.SX(0), ca_mod.SX(0)]]  # F_ref''' feeds rates only
    out = flatness_law(CasadiBackend(), [state[0], state[1], state[2]], state[3], rows,
                       {g: gains[i] for i, g in enumerate(FLAT_GAINS)}, eps)
    commands = ca_mod.vertcat(out.u_bar, out.omega)
    return ca_mod.Function("diffdrive_tracking", [state, ref, gains, eps], [commands],
                           ["state", "ref", "gains", "epsilon"], ["commands"])


def _generic_tracking(ca_mod: Any, m: Model, funcs: dict[str, ca.Function]) -> ca.Function:
    """``commands = decouple(state, w)`` with ``w = F_ref^(r) + sum_k K_k (F_ref^(k) - F^(k))``
    (the gain structure of eqs 51-52 extended to relative degree ``r``), as an SX Function.

    ``state`` is what ``<model>_state_to_jet`` takes (the tracking state: the model state and
    its dynamic extension); an ``epsilon`` input appears where ``<model>_decouple`` has one (the
    rest regularisation); a second output ``inputs`` (the model's own inputs) where the model
    has ``<model>_plant_input``.
    """
    model = m.name
    missing = [k for k in (f"{model}_state_to_jet", f"{model}_decouple") if k not in funcs]
    if missing:
        raise ValueError(f"--model: {model} has no generated {' or '.join(missing)}, which its tracking controller "
                         "needs")
    r = m.relative_degree
    to_jet, decouple = funcs[f"{model}_state_to_jet"], funcs[f"{model}_decouple"]
    state = ca_mod.SX.sym("state", to_jet.size_in(0)[0])
    ref = ca_mod.SX.sym("ref", r + 1, 2)
    gains = ca_mod.SX.sym("gains", 2 * r)
    eps = ca_mod.SX.sym("epsilon", 1)
    params = ca_mod.SX.sym("params", to_jet.size_in(1)[0])
    jet = to_jet(state, params)
    w = ca_mod.vertcat(*[ref[r, i] + sum(gains[i * r + k] * (ref[k, i] - jet[k, i]) for k in range(r))
                         for i in range(2)])
    with_eps = decouple.n_in() == 4
    commands = decouple(state, w, eps, params) if with_eps else decouple(state, w, params)
    ins, in_names = ([state, ref, gains, eps, params], ["state", "ref", "gains", "epsilon", "params"]) if with_eps \
        else ([state, ref, gains, params], ["state", "ref", "gains", "params"])
    outs, out_names = [commands], ["commands"]
    if f"{model}_plant_input" in funcs:
        outs.append(funcs[f"{model}_plant_input"](state, commands, params))
        out_names.append("inputs")
    return ca_mod.Function(f"{model}_tracking", ins, outs, in_names, out_names)


def tracking_function(model: str | Model) -> ca.Function:
    """``<model>_tracking``: the closed-loop flatness tracking controller of one robot.

    - ``diffdrive``: ``(state[4] = [x, y, theta, v], ref[3x2] = F_ref, F_ref', F_ref'',
      gains[4] = [rho0_x, rho1_x, rho0_y, rho1_y], epsilon[1]) -> commands[2] = [u_bar,
      omega]``: :func:`flatsim.control.flatness_law` (eqs 49-52, the eq 38 inverse with
      ``1/v`` regularised by ``epsilon``); ``u_bar`` is ``v'`` of the compensator (eq 37).
    - other models: ``(state[n], ref[(r+1)x2] = F_ref..F_ref^(r), gains[2r] = [k0_x ..
      k(r-1)_x, k0_y .. k(r-1)_y], params[p]) -> commands[m]`` through ``Model.decouple``
      with ``w = F_ref^(r) + sum_k k_k (F_ref^(k) - F^(k))``, ``F^(k)`` from
      ``Model.state_to_jet``: each flat coordinate's error obeys ``e^(r) + k_(r-1) e^(r-1)
      + ... + k_0 e = 0`` (eqs 55-56 for ``r = 2``).
    """
    import casadi as ca_mod

    if isinstance(model, str):
        if _check_model(model) == "diffdrive":
            return _diffdrive_tracking(ca_mod)
        model = resolve(model)
    return _generic_tracking(ca_mod, model, model_functions(model))


def _shape(f: ca.Function, i: int, out: bool = False) -> str:
    rows, cols = f.size_out(i) if out else f.size_in(i)
    return f"{rows}" if cols == 1 else f"{rows}x{cols} (column-major: {rows} x-rows, then {rows} y-rows)"


def _c_array(values: Sequence[float]) -> str:
    return "{" + ", ".join(repr(float(v)) for v in values) + "}"


def example_inputs(model: str | Model, f: ca.Function) -> list[list[float]]:
    """The inputs of the example call of ``<model>_tracking``, flattened column-major.

    A robot 5 cm behind and 2 cm beside a reference that moves at 0.5 m/s along x with a
    small lateral acceleration; gains of eqs 51-52 (section 4.4: poles -2 and -3 per axis)
    or their extension ``(s + 2)(s + 3)...`` to relative degree ``r``; default parameters.
    """
    import numpy as np

    n_ref = f.size_in(1)[0]
    ref = np.zeros((n_ref, 2))
    ref[0] = [0.05, 0.02]
    ref[1] = [0.5, 0.0]
    if n_ref > 2:
        ref[2] = [0.0, 0.05]
    r = n_ref - 1
    poly = np.poly(-np.arange(2.0, 2.0 + r))[::-1][:r]  # k_0 .. k_(r-1) of prod (s + 2 + j)
    gains = np.concatenate([poly, poly])
    state = np.zeros(f.size_in(0)[0])
    m = None if model == "diffdrive" and f.name_in(f.n_in() - 1) == "epsilon" else resolve(model)
    names = ["x", "y", "theta", "v"] if m is None else list(getattr(m, "tracking_state_names", m.state_names))
    for i, key in enumerate(names):
        if key in ("v", "v1"):
            state[i] = 0.5  # moving at the reference speed
    values = {"state": list(state), "ref": list(ref.T.reshape(-1)), "gains": list(gains), "epsilon": [EXAMPLE_EPSILON],
              "params": [] if m is None else [float(m.default_params[k]) for k in m.param_names]}
    return [values[f.name_in(i)] for i in range(f.n_in())]


def example_source(m: str | Model, f: ca.Function) -> str:
    """``example.c``: one call of ``<model>_tracking`` through the documented convention."""
    model = m if isinstance(m, str) else m.name
    name = f.name()
    ins = example_inputs(m, f)
    decl = "\n".join(f"  const casadi_real {f.name_in(i)}[{max(len(v), 1)}] = {_c_array(v or [0.0])};"
                     for i, v in enumerate(ins))
    args = ", ".join(f.name_in(i) for i in range(f.n_in()))
    outs = [(f.name_out(j), f.size_out(j)[0]) for j in range(f.n_out())]
    out_decl = "\n".join(f"  casadi_real {o}[{n}];" for o, n in outs)
    out_args = ", ".join(o for o, _ in outs)
    prints = "\n".join(f"  for (int i = 0; i < {n}; ++i) printf(\"%.17g\\n\", {o}[i]);" for o, n in outs)
    return f"""/* example.c: one call of {name} (written by `flatsim export-c`).
 * cc -std=c99 -O2 example.c {model}.c -o example -lm && ./example */
#include <stdio.h>
#include "{model}.h"

int main(void) {{
{decl}
{out_decl}
  const casadi_real* arg[{name}_SZ_ARG] = {{{args}}};
  casadi_real* res[{name}_SZ_RES] = {{{out_args}}};
  casadi_int iw[{name}_SZ_IW + 1]; /* + 1: C has no arrays of size 0 */
  casadi_real w[{name}_SZ_W + 1];
  int mem = {name}_checkout();
  int flag = {name}(arg, res, iw, w, mem);
  {name}_release(mem);
  if (flag) return 1;
{prints}
  return 0;
}}
"""


def _tracking_text(model: str, f: ca.Function) -> str:
    """The README paragraph on ``<model>_tracking``: its law and the meaning of each argument."""
    if model == "diffdrive":
        return ("The flatness tracking law of the dissertation (eqs 49-52, with the eq 38 inverse as corrected "
                "in `flatsim/control.py`): `delta = F_ref'' + rho1 (F_ref' - F') + rho0 (F_ref - F)` per flat "
                "coordinate, `F' = v (cos theta, sin theta)`, then `[u_bar, omega]` realising `F'' = delta`, "
                "with `1/v` replaced by `v / (v^2 + epsilon^2)` (bounded at rest). Inputs: `state` = "
                "`[x, y, theta, v]` (measured pose and the compensator speed `v` of eq 37), `ref` = rows "
                "`F_ref, F_ref', F_ref''`, `gains` = `[rho0_x, rho1_x, rho0_y, rho1_y]`, `epsilon` (m/s, "
                "0.01 in flatsim). Outputs: `commands` = `[u_bar, omega]`: integrate `v' = u_bar` and send "
                "`(v, omega)` to the unicycle (eq 9); the position error then obeys `e'' + rho1 e' + rho0 e = 0` "
                "(eqs 55-56) wherever `|v| >> epsilon`.")
    r = f.size_in(1)[0] - 1
    text = (f"Flatness tracking through the model's decoupling map (relative degree r = {r}): "
            f"`w = F_ref^({r}) + sum_k k_k (F_ref^(k) - F^(k))`, k = 0..{r - 1}, per flat coordinate, with "
            f"`F^(k)` from the measured state (`{model}_state_to_jet`), then `commands = {model}_decouple(state, "
            f"w, ...)`, so that `F^({r}) = w` and each coordinate's error obeys `e^({r}) + k_{r - 1} "
            f"e^({r - 1}) + ... + k_0 e = 0` (eqs 55-56 generalised). Inputs: `state` "
            f"{f.size_in(0)[0]} (the tracking state: the model state, then its dynamic extension), `ref` = rows "
            f"`F_ref .. F_ref^({r})`, `gains` = `[k_0 .. k_{r - 1}` for x, then for y`]`")
    names = [f.name_in(i) for i in range(f.n_in())]
    if "epsilon" in names:
        text += ", `epsilon` (m/s: `1/speed` replaced by `speed / (speed^2 + epsilon^2)`, bounded at rest)"
    text += ", `params` in the model's parameter order. Outputs: `commands` (the tracking inputs"
    if f.n_out() > 1:
        text += "; integrate the extension states with them) and `inputs` (the model's own inputs, "
        text += f"`{model}_plant_input`)."
    else:
        text += ")."
    return text


def _params_text(m: Any) -> list[str]:
    """The order, units and defaults of ``params``: the model's, and its torque model's if it has one."""
    def listed(names: Sequence[str], units: Mapping[str, str], defaults: Mapping[str, float]) -> str:
        return "[" + ", ".join(f"{k} ({units.get(k, '?')}, default {defaults[k]:g})" for k in names) + "]"

    out = ["`params` of every map above except the torque-level ones: "
           + (listed(m.param_names, getattr(m, "param_units", {}), m.default_params) if m.param_names
              else "[] (none)") + "."]
    if getattr(m, "has_torque_model", False):
        out[0] += (f" The torque-level maps (`{m.name}_torque_dynamics`, `_inverse_dynamics`, `_constraint_forces`, "
                   f"`_kinetic_energy`, `_flat_to_torque_state`, `_flat_to_torque`) take "
                   f"{listed(m.torque_param_names, m.torque_param_units, m.torque_default_params)}; their "
                   f"`state` is `[{', '.join(m.torque_state_names)}]`.")
    return out


def readme(model: str | Model, functions: Sequence[ca.Function], example: str) -> str:
    """The generated ``README.md``: calling convention, argument order and sizes, work arrays.

    ``model`` is a model name or a ``Model`` (its parameter order and units are listed)."""
    m = resolve(model)
    model = m.name
    lines = [
        f"# `{model}`: generated C (flatsim export-c)",
        "",
        f"`{model}.c` and `{model}.h` are written by `flatsim export-c --model {model}` from CasADi's code "
        "generator: C99, `casadi_real` is `double`, `casadi_int` is `long long int` (both overridable "
        "with `-D` before including the header), no `main`, no dependency beyond `<math.h>` (link with "
        "`-lm`). Do not edit them: re-export instead.",
        "",
        "```sh",
        f"cc -std=c99 -O2 -c {model}.c                 # or: cc -shared -fPIC -O2 {model}.c -o lib{model}.so -lm",
        f"cc -std=c99 -O2 example.c {model}.c -o example -lm && ./example",
        "```",
        "",
        "## Calling convention",
        "",
        "Every function `F` has the CasADi signature",
        "",
        "```c",
        "int F(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);",
        "```",
        "",
        "- `arg[i]` points to input `i` (order below), `res[j]` to the buffer of output `j`; a matrix "
        "(a flat jet, rows `F, F', F'', ...` of the flat output `(x, y)`) is stored **column-major**: "
        "all x-derivatives, then all y-derivatives. A null `res[j]` skips that output.",
        "- `arg` and `res` must have room for `F_SZ_ARG` and `F_SZ_RES` pointers, `iw` and `w` for "
        "`F_SZ_IW` integers and `F_SZ_W` reals (work arrays; the sizes are macros of the header, and "
        "`F_work` returns them). Declare them with `+ 1` where a size is 0.",
        "- `mem = F_checkout()` before and `F_release(mem)` after (thread safety; the functions hold no "
        "other state). The return value is 0 on success.",
        "",
        "| function | inputs (order, size) | outputs (size) | SZ_ARG, SZ_RES, SZ_IW, SZ_W |",
        "|---|---|---|---|",
    ]
    for f in functions:
        ins = "; ".join(f"`{f.name_in(i)}` {_shape(f, i)}" for i in range(f.n_in()))
        outs = "; ".join(f"`{f.name_out(i)}` {_shape(f, i, out=True)}" for i in range(f.n_out()))
        lines.append(f"| `{f.name()}` | {ins} | {outs} | {f.sz_arg()}, {f.sz_res()}, {f.sz_iw()}, {f.sz_w()} |")
    lines += ["", *_params_text(m)]
    tracking = functions[-1]
    lines += [
        "",
        f"## The tracking controller `{tracking.name()}`",
        "",
        _tracking_text(model, tracking),
        "",
        "Gains are per flat coordinate, lowest derivative first. Call it at every control step with the "
        "measured state and the reference jet at that instant.",
        "",
        "## Example call (`example.c`)",
        "",
        "```c",
        example.rstrip(),
        "```",
        "",
    ]
    return "\n".join(lines)


def _write(m: str | Model, stage: Path) -> list[str]:
    import casadi as ca_mod

    model = m if isinstance(m, str) else m.name
    functions = [*model_functions(m).values(), tracking_function(m)]
    gen = ca_mod.CodeGenerator(f"{model}.c", {"with_header": True, "casadi_real": "double", "main": False})
    for f in functions:
        gen.add(f)
    gen.generate(str(stage) + "/")
    example = example_source(m, functions[-1])
    (stage / "example.c").write_text(example, encoding="utf-8")
    (stage / "README.md").write_text(readme(m, functions, example), encoding="utf-8")
    return [f"{model}.c", f"{model}.h", "example.c", "README.md"]


def export_c(model: str, out: str | Path) -> list[Path]:
    """Write the C export of the model named ``model`` into directory ``out``; see :func:`export_model`."""
    return export_model(_check_model(model), out)


def export_model(model: str | Model, out: str | Path) -> list[Path]:
    """Write the C export of ``model`` into directory ``out`` (replaced as a whole); the written paths.

    Parameters
    ----------
    model : str or Model
        A name of :func:`known_models` (``"diffdrive"``, ...), or a model object with the
        interface of :class:`flatsim.planning.models.Model` (``casadi_functions`` with
        ``<name>_state_to_jet`` and ``<name>_decouple``).
    out : str or Path
        The export directory: new, or one holding only files of an earlier export.

    Raises
    ------
    ValueError
        One line naming ``--model`` (unknown model) or ``--out`` (unusable directory).
    """
    if isinstance(model, str):
        _check_model(model)
    with io.staged_directory(out, "--out", allowed=EXPORT_FILES, writer="flatsim export-c") as stage:
        names = _write(model, stage)
    return [Path(out).expanduser().resolve() / n for n in names]


def _cli(args: argparse.Namespace) -> int:
    paths = export_c(args.model, args.out)
    print(f"wrote {args.out}: " + ", ".join(p.name for p in paths))
    return 0


def register(subparsers: Any, formatter_class: Callable[..., Any] = argparse.ArgumentDefaultsHelpFormatter
             ) -> None:
    """Add the ``export-c`` subcommand to ``flatsim``'s subparsers (``build_parser``)."""
    p = subparsers.add_parser("export-c", help="write deployable C for a model's maps and tracking controller",
                              formatter_class=formatter_class,
                              description="Write self-contained C (CasADi code generation) for the model maps and "
                                          "the closed-loop tracking controller of one robot, with a README.")
    p.add_argument("--model", required=True, help="model name: diffdrive, car, trailer, ... (flatsim.models.names())")
    p.add_argument("--out", required=True, help="output folder, new or written by export-c (replaced as a whole)")
    p.set_defaults(func=_cli)
