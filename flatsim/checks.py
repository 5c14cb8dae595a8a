"""Run-time consistency checks of the generated code (no SymPy needed).

:func:`numpy_vs_casadi` evaluates every generated map through both emitted backends on
seeded random inputs away from the maps' singularities. The symbolic-versus-numeric check
against the live SymPy expressions lives in the test suite (it needs SymPy).
"""

from __future__ import annotations

import numpy as np

from flatsim import model


def random_input(name: str, shape: tuple[int, int], rng: np.random.Generator, n: int) -> np.ndarray:
    """Random draws ``(n, *shape)`` for a generated function's input called ``name``."""
    rows, cols = shape
    if name == "params":
        return np.column_stack([rng.uniform(1, 20, n), rng.uniform(0.05, 1, n), rng.uniform(0.05, 0.3, n),
                                rng.uniform(0, 0.1, n), rng.uniform(0.01, 0.1, n)])
    if name == "epsilon":
        return rng.uniform(1e-3, 0.1, (n, 1))
    if name == "l_phi":
        return np.column_stack([rng.uniform(0.2, 2, n), rng.uniform(-1.2, 1.2, n)])
    if cols == 2:  # flat jets: keep |F'| away from zero
        jet = rng.uniform(-2, 2, (n, rows, 2))
        ang, speed = rng.uniform(-np.pi, np.pi, n), rng.uniform(0.3, 2, n)
        jet[:, 1] = np.column_stack([speed * np.cos(ang), speed * np.sin(ang)])
        return jet
    x = rng.uniform(-2, 2, (n, rows))
    if name == "state" and rows >= 4:
        x[:, 3] = rng.uniform(0.2, 2, n)  # v away from zero
    return x


def numpy_vs_casadi(samples: int = 50, seed: int = 0) -> dict[str, float]:
    """Largest relative difference between the NumPy and CasADi twin of each map."""
    rng = np.random.default_rng(seed)
    worst = {}
    numpy_maps = model.numpy_functions()
    for name, f in model.casadi_functions().items():
        inputs = [random_input(f.name_in(i), f.size_in(i), rng, samples) for i in range(f.n_in())]
        for i, x in enumerate(inputs):  # vectors drawn as (n, rows) from (rows, 1)
            if f.size_in(i)[1] == 1:
                inputs[i] = x.reshape(samples, -1)
        want = numpy_maps[name](*inputs)
        want = want if isinstance(want, tuple) else (want,)
        err = 0.0
        for k in range(samples):
            got = f(*[x[k] for x in inputs])
            got = got if isinstance(got, tuple) else (got,)
            for g, w in zip(got, want, strict=True):
                w_k = w[k]
                scale = max(1.0, float(np.max(np.abs(w_k))))
                err = max(err, float(np.max(np.abs(np.array(g).reshape(w_k.shape) - w_k))) / scale)
        worst[name] = err
    return worst
