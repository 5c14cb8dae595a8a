"""Generated NumPy and CasADi code agree with the live SymPy expressions and each other."""

from __future__ import annotations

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
        f = sp.lambdify(symbols, list(out.exprs), modules="numpy")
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
