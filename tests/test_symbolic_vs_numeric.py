"""Generated NumPy and CasADi code agree with the live SymPy expressions and each other."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import sympy as sp

from derive.catalog import specs
from derive.errata import printed_models
from flatsim import model
from flatsim._generated import numpy_model, printed_model

from conftest import random_flat, random_params, random_states

SPECS = {s.name: s for s in specs()}
PRINTED_SPECS = {s.name: s for s in printed_models.specs()}
N = 64


def draw(arg, rng: np.random.Generator) -> np.ndarray:
    """Random inputs for one argument, away from the maps' singularities."""
    rows, cols = arg.symbols.shape
    if arg.name == "params":
        return random_params(rng, N)
    if arg.name == "state" and rows == 5:
        return random_states(rng, N)
    if arg.name == "state" and rows == 4:
        return random_states(rng, N)[:, :4]
    if cols == 2:  # flat jets
        return random_flat(rng, N, rows)
    if arg.name == "epsilon":
        return rng.uniform(1e-3, 0.1, (N, 1))
    if arg.name == "l_phi":
        return np.column_stack([rng.uniform(0.2, 2, N), rng.uniform(-1.2, 1.2, N)])
    return rng.uniform(-2, 2, (N, rows))


def symbolic(spec, inputs):
    """Evaluate the SymPy outputs by lambdify, one array per output."""
    symbols = [s for a in spec.args for s in a.symbols]
    values = [col for x in inputs for col in x.reshape(N, -1).T]
    results = []
    for out in spec.outs:
        f = sp.lambdify(symbols, list(spec.expanded(out)), modules="numpy")
        cols = [np.broadcast_to(np.asarray(c, float), (N,)) for c in f(*values)]
        rows, width = out.exprs.shape
        results.append(np.stack(cols, axis=-1).reshape((N, rows) if width == 1 else (N, rows, width)))
    return results


def close(a, b, what):
    scale = max(1.0, float(np.max(np.abs(b))))
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale, err_msg=what)


@pytest.mark.parametrize("name", list(SPECS))
def test_numpy_matches_sympy(name, rng):
    spec = SPECS[name]
    inputs = [draw(a, rng) for a in spec.args]
    got = getattr(numpy_model, name)(*inputs)
    got = got if isinstance(got, tuple) else (got,)
    for g, want, out in zip(got, symbolic(spec, inputs), spec.outs, strict=True):
        close(g, want, f"{name}.{out.name}")


@pytest.mark.parametrize("name", list(SPECS))
def test_casadi_matches_numpy(name, rng):
    spec = SPECS[name]
    f = model.casadi_functions()[name]
    assert f.n_in() == len(spec.args) and f.n_out() == len(spec.outs)
    assert [f.name_in(i) for i in range(f.n_in())] == [a.name for a in spec.args]
    inputs = [draw(a, rng) for a in spec.args]
    want = getattr(numpy_model, name)(*inputs)
    want = want if isinstance(want, tuple) else (want,)
    for k in range(8):
        res = f(*[x[k] for x in inputs])
        res = res if isinstance(res, tuple) else (res,)
        for got, w in zip(res, want, strict=True):
            close(np.array(got).reshape(w[k].shape), w[k], f"{name} sample {k}")


def test_numpy_functions_broadcast_over_batch_axes(rng):
    states = random_states(rng, 12).reshape(3, 4, 5)
    torque = rng.uniform(-1, 1, (3, 4, 2))
    params = random_params(rng, 1)[0]  # one parameter vector for all robots
    out = model.dynamics(states, torque, params)
    assert out.shape == (3, 4, 5)
    one = model.dynamics(states[1, 2], torque[1, 2], params)
    np.testing.assert_array_equal(out[1, 2], one)


@pytest.mark.parametrize("name", list(PRINTED_SPECS))
def test_printed_model_matches_the_transcription(name, rng):
    """generated/printed_model.py is the normalised transcription of eqs 23-24, evaluated by lambdify."""
    spec = PRINTED_SPECS[name]
    inputs = [draw(a, rng) for a in spec.args]
    got = getattr(printed_model, name)(*inputs)
    (want,) = symbolic(spec, inputs)
    close(got, want, name)


# ------------------------------------------------------------------ compact forms and the review surface
NAMED = ["flat_to_state", "kin_flat_to_state", "state_to_flat", "kin_state_to_flat", "kin_decouple",
         "kin_decouple_rate", "torque_decouple", "formation_reference", "formation_reference_flat", "formation_measure"]


@functools.cache
def _full_forms() -> dict[str, list[sp.Matrix]]:
    """The derivation's own results in the inputs only (derive.flatness, derive.formation)."""
    from derive import flatness as fl
    from derive import formation as fm

    s5, tau5 = fl.flat_to_state()
    ks, ki = fl.kinematic_flat_to_state()
    return {"flat_to_state": [s5, tau5], "kin_flat_to_state": [ks, ki], "state_to_flat": [fl.state_to_flat()],
            "kin_state_to_flat": [fl.kinematic_state_to_flat()], "kin_decouple": [fl.decouple_inverse()],
            "kin_decouple_rate": [fl.decouple_inverse_rate()], "torque_decouple": [fl.torque_decouple()],
            "formation_reference": [fm.reference_from_heading()],
            "formation_reference_flat": [fm.reference_from_flat()], "formation_measure": [fm.measure()]}


@pytest.mark.parametrize("name", NAMED)
def test_named_forms_equal_the_full_derivation(name, rng):
    """The code written in named quantities evaluates the derivation's full expressions."""
    spec = SPECS[name]
    inputs = [draw(a, rng) for a in spec.args]
    got = getattr(numpy_model, name)(*inputs)
    got = got if isinstance(got, tuple) else (got,)
    symbols = [s for a in spec.args for s in a.symbols]
    values = [col for x in inputs for col in x.reshape(N, -1).T]
    for g, full in zip(got, _full_forms()[name], strict=True):
        f = sp.lambdify(symbols, list(full), modules="numpy")
        want = np.stack([np.broadcast_to(np.asarray(c, float), (N,)) for c in f(*values)], axis=-1)
        if name == "formation_measure":  # atan2(sin, cos) wraps the bearing: compare modulo 2 pi
            want[:, 1] = np.angle(np.exp(1j * want[:, 1]))
        close(g.reshape(N, -1), want.reshape(N, -1), name)


def test_operation_counts_by_hand():
    from derive.opcount import count

    a, b, c, x, y, z = sp.symbols("a b c x y z")
    assert count([a * b + c]).text() == "1 additions, 1 multiplications, 0 divisions, 0 function calls"
    op = count([x / (y * z), sp.sin(x) ** 2, sp.sqrt(x), 3 * a - b])
    assert (op.additions, op.multiplications, op.divisions) == (1, 3, 1)  # y*z, sin^2, 3*a; x / (...)
    assert dict(op.calls) == {"sin": 1, "sqrt": 1}


def test_formulas_and_functions_name_each_other():
    """EQUATIONS.md names the function of each formula; each function names its formulas and named quantities."""
    import inspect

    from derive.build import ROOT
    from derive.document import numbers_by_function

    text = (ROOT / "generated" / "EQUATIONS.md").read_text()
    for name, numbers in numbers_by_function().items():
        doc = inspect.getdoc(getattr(numpy_model, name))
        assert "(" + ", ".join(f"G{n}" for n in numbers) + ") in generated/EQUATIONS.md" in doc, name
        assert "Operations after CSE:" in doc and f"`numpy_model.{name}`" in text, name
        source = inspect.getsource(getattr(numpy_model, name))
        for item in SPECS[name].where:
            assert f"\n    {item.symbol.name} = " in source, (name, item.symbol.name)
    assert set(numbers_by_function()) == set(SPECS)  # every emitted function has a displayed formula
