"""Integrating a :class:`~flatsim.sim.closed_loop.ClosedLoop` over its horizon with RK4.

Two backends run the same laws and the same RK4 (:mod:`flatsim.integrate`): NumPy (the
reference, stepping in Python) and CasADi. With a C compiler CasADi's path is the fused
per-robot kernel of :mod:`flatsim.sim.kernel` (every core); without one (or with
``compiled=False``) it is ``mapaccum`` blocks of the team's step in CasADi's virtual machine
(:func:`integrate_mapaccum`). All record every ``every``-th step into a :class:`Recording`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from flatsim import compiled as cc
from flatsim.integrate import casadi_blocks, casadi_rk4_step, rk4_stages
from flatsim.sim.casadi_graph import casadi_rate
from flatsim.sim.closed_loop import ClosedLoop, numpy_rate
from flatsim.sim.exogenous import Exogenous
from flatsim.sim.kernel import integrate_kernel, kernel_for
from flatsim.sim.layout import AUX, STATE

if TYPE_CHECKING:
    import casadi as ca

    from flatsim.model import FloatArray

#: steps per ``mapaccum`` call (building one grows faster than linearly with its length)
CHUNK = 500


class Recording:
    """Every ``every``-th step (and the last) of the state and the :data:`AUX` outputs."""

    def __init__(self, n_steps: int, every: int, n: int):
        self.every = every
        self.steps = np.arange(0, n_steps + 1, every)
        if self.steps[-1] != n_steps:
            self.steps = np.append(self.steps, n_steps)
        self.X = np.empty((len(self.steps), n, len(STATE)))
        self.aux = np.empty((len(self.steps), n, len(AUX)))
        self.slot = {int(k): i for i, k in enumerate(self.steps)}


def integrate_numpy(loop: ClosedLoop, X0: FloatArray, plan_jets: FloatArray, nominal: FloatArray,
                    delayed: FloatArray | None = None, every: int | None = None) -> Recording:
    """RK4 over NumPy arrays. ``plan_jets`` ``(2 n_steps + 1, 4, 2)`` and ``nominal`` (and
    ``delayed``) on the half-step grid; returns the recording."""
    rate = numpy_rate(loop)
    n_steps, h = loop.n_steps, loop.h
    exo = Exogenous(loop.perturbations, h, loop.team.n)
    rec = Recording(n_steps, every or loop.record_every, loop.team.n)

    def f(X: FloatArray, stage: tuple[int, FloatArray]) -> tuple[FloatArray, FloatArray]:
        """The rate at half-step ``j`` with that stage's exogenous columns."""
        j, e = stage
        return rate(X, plan_jets[j], nominal[j], e, None if delayed is None else delayed[j])

    X = X0
    for k in range(n_steps + 1):
        e0, eh, e1 = (a[0] for a in exo.stages(k, 1))
        if k == n_steps:
            rec.X[-1], rec.aux[-1] = X, f(X, (2 * k, e0))[1]
            break
        X_next, (_, aux) = rk4_stages(f, X, h, (2 * k, e0), (2 * k + 1, eh), (2 * k + 2, e1))
        if k in rec.slot:
            rec.X[rec.slot[k]], rec.aux[rec.slot[k]] = X, aux
        X = X_next
    return rec


def integrate_casadi(loop: ClosedLoop, X0: FloatArray, plan_jets: FloatArray, nominal: FloatArray,
                     compiled: bool | None, delayed: FloatArray | None = None, every: int | None = None) -> Recording:
    """The compiled backend: the fused kernel when C can be compiled (``compiled`` True or
    None), else :func:`integrate_mapaccum` (CasADi's virtual machine, or its error when
    ``compiled=True`` finds no compiler)."""
    kernel = None if compiled is False or cc.compiler() is None else kernel_for(loop)
    if kernel is None:
        return integrate_mapaccum(loop, X0, plan_jets, nominal, compiled, delayed, every)
    rec = Recording(loop.n_steps, every or loop.record_every, loop.team.n)
    integrate_kernel(kernel, loop, X0, plan_jets, nominal, rec.X, rec.aux, rec.steps, delayed)
    return rec


def integrate_mapaccum(loop: ClosedLoop, X0: FloatArray, plan_jets: FloatArray, nominal: FloatArray,
                       compiled: bool | None, delayed: FloatArray | None = None, every: int | None = None
                       ) -> Recording:
    """Run the horizon in calls of about :data:`CHUNK` steps of the team's ``mapaccum``
    block (compiled to C with ``compiled``), recording every ``every``-th.

    Inputs and outputs go through CasADi buffers: a NumPy ``(n, k)`` C-ordered array is
    CasADi's ``(k, n)`` column-major matrix, so nothing is converted element by element.
    """
    f = casadi_rate(loop)
    step = casadi_rk4_step(f, loop.h)
    n, n_steps = loop.team.n, loop.n_steps
    every = every or loop.record_every
    n_blocks, tail = divmod(n_steps, every)
    per_call = max(1, CHUNK // every)
    block = casadi_blocks(step, every)
    calls = [(b0, min(per_call, n_blocks - b0)) for b0 in range(0, n_blocks, per_call)]
    functions = {("blocks", b): block.mapaccum(f"blocks_{b}", b) for b in sorted({b for _, b in calls})}
    if tail:
        functions[("tail", tail)] = casadi_blocks(step, tail)
    functions[("rate", 0)] = f
    runners = dict(zip(functions, cc.maybe_compile(list(functions.values()), compiled, team_size=n), strict=True))
    plan = np.ascontiguousarray(plan_jets.reshape(len(plan_jets), 8))  # rows F..F''' row-major
    exo = Exogenous(loop.perturbations, loop.h, n)

    rec = Recording(n_steps, every, n)
    X = np.ascontiguousarray(X0)
    rec.X[0] = X

    def evaluate(fn: ca.Function, k0: int, m: int, count: int) -> list[FloatArray]:
        """``fn`` over ``m`` steps from step ``k0``; returns (X (count, n, k), aux (count, n, 6))."""
        lo, hi = 2 * k0, 2 * (k0 + m)
        ins = [X, plan[lo:hi:2], plan[lo + 1 : hi : 2], plan[lo + 2 : hi + 1 : 2],
               nominal[lo:hi:2], nominal[lo + 1 : hi : 2], nominal[lo + 2 : hi + 1 : 2], *exo.stages(k0, m)]
        if delayed is not None:
            ins += [delayed[lo:hi:2], delayed[lo + 1 : hi : 2], delayed[lo + 2 : hi + 1 : 2]]
        ins = [np.ascontiguousarray(a) for a in ins]
        outs = [np.empty((count, n, len(STATE))), np.empty((count, n, len(AUX)))]
        buf, trigger = fn.buffer()
        # casadi's stub requires a ``size`` argument that the binding takes from the buffer, and
        # numpy's stubs declare ndarray.__buffer__ for Python >= 3.12 only (the target is 3.11)
        for i, a in enumerate(ins):
            buf.set_arg(i, memoryview(a))  # type: ignore[arg-type, call-arg]
        for i, a in enumerate(outs):
            buf.set_res(i, memoryview(a))  # type: ignore[arg-type, call-arg]
        trigger()
        return outs

    slot = 1
    for b0, b in calls:
        Xs, auxs = evaluate(runners[("blocks", b)], b0 * every, b * every, b)
        rec.X[slot : slot + b] = Xs
        rec.aux[slot - 1 : slot - 1 + b] = auxs
        slot += b
        X = np.ascontiguousarray(Xs[-1])
    if tail:
        Xs, auxs = evaluate(runners[("tail", tail)], n_blocks * every, tail, 1)
        rec.X[slot], rec.aux[slot - 1] = Xs[0], auxs[0]
        X = np.ascontiguousarray(Xs[0])
    e_end = exo.stages(n_steps, 1)[0][0]
    last = [X.T, plan[-1], nominal[-1].T, e_end.T] + ([delayed[-1].T] if delayed is not None else [])
    rec.aux[-1] = np.array(runners[("rate", 0)](*last)[1]).T
    return rec
