"""A fused-step baseline in NumPy: the fused kernel's own per-robot RK4 step, evaluated over arrays.

The kernel's step (:func:`flatsim.sim.kernel.robot_step`, the whole RK4 step of one robot with its
trig shared) is replayed instruction by instruction from CasADi's instruction list, each
instruction one NumPy operation over a whole group of robots: the same arithmetic as the C
kernel, in NumPy's vectorised loops instead of compiled scalar code, so the row measures what
NumPy gives for the same fused step (numba and JAX are not installed). Supports what the
benchmark's formation needs: leaders on the plan and their followers (one tree level), without
perturbations or open-loop robots.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


def numpy_function(f: Any) -> Callable[[list[np.ndarray]], list[np.ndarray]]:
    """``f`` (a CasADi SX Function of vector inputs) as a function of NumPy arrays ``(n, size_in)``
    returning arrays ``(n, size_out)``: one NumPy operation per CasADi instruction."""
    import casadi as ca

    unary: dict[int, Callable[[Any], Any]] = {ca.OP_SIN: np.sin, ca.OP_COS: np.cos, ca.OP_SQ: lambda a: a * a,
                                              ca.OP_TWICE: lambda a: 2 * a, ca.OP_NEG: np.negative,
                                              ca.OP_SQRT: np.sqrt}
    binary: dict[int, Callable[[Any, Any], Any]] = {ca.OP_ADD: np.add, ca.OP_SUB: np.subtract,
                                                    ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide}
    program = [(f.instruction_id(k), f.instruction_input(k), f.instruction_output(k),
                f.instruction_constant(k) if f.instruction_id(k) == ca.OP_CONST else None)
               for k in range(f.n_instructions())]
    for op, *_ in program:
        if op not in unary and op not in binary and op not in (ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST):
            raise NotImplementedError(f"numpy_function: CasADi operation {op} is not mapped")
    sizes = [f.nnz_out(i) for i in range(f.n_out())]
    sz_w = f.sz_w()

    def run(ins: list[np.ndarray]) -> list[np.ndarray]:
        n = len(ins[0])
        outs = [np.empty((n, s)) for s in sizes]
        w: list[Any] = [None] * sz_w
        for op, args, res, const in program:
            if op == ca.OP_INPUT:
                w[res[0]] = ins[args[0]][:, args[1]]
            elif op == ca.OP_OUTPUT:
                outs[res[0]][:, res[1]] = w[args[0]]
            elif op == ca.OP_CONST:
                w[res[0]] = const
            elif op in unary:
                w[res[0]] = unary[op](w[args[0]])
            else:
                w[res[0]] = binary[op](w[args[0]], w[args[1]])
        return outs

    return run


def integrate_numpy_fused(loop: Any, X0: np.ndarray, plan_jets: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """The final state ``(n, len(STATE))`` of ``loop`` stepped with the fused step in NumPy.

    ``plan_jets`` ``(2 n_steps + 1, 4, 2)`` and ``nominal`` as :func:`flatsim.simulate.run` builds
    them. Leaders first at each step, writing their four stage broadcasts, then their followers.
    """
    from flatsim.sim import kernel as K
    from flatsim.sim.layout import EXO, NOMINAL, N, P

    team = loop.team
    if loop.perturbations.random or len(team.open_loop) or max(g.level for g in team.groups) > 1:
        raise ValueError("numpy_fused: only one tree level, no perturbations, no open-loop robots")
    steps = {(g.level > 0, g.has_children): numpy_function(K.robot_step(loop, g.level > 0, g.has_children))
             for g in team.groups}
    Pm = team.param_matrix()
    phi = Pm[:, P.l_phi.start + 1]
    params = np.column_stack([Pm, np.cos(phi), np.sin(phi)])
    plan = np.concatenate([plan_jets.reshape(len(plan_jets), 8), nominal[:, 0, N.plan_snap]], axis=1)
    X = np.array(X0, dtype=float)
    zeros_nom = {g.robots.start: np.zeros((g.robots.stop - g.robots.start, len(NOMINAL))) for g in team.groups}
    zeros_exo = {g.robots.start: np.zeros((g.robots.stop - g.robots.start, len(EXO))) for g in team.groups}
    for k in range(loop.n_steps):
        bc: np.ndarray | None = None
        bc_start = 0
        for g in team.groups:
            s = g.robots
            n_s = s.stop - s.start
            if g.level == 0:
                sources = [np.broadcast_to(plan[2 * k + i], (n_s, plan.shape[1])) for i in range(3)]
            else:
                assert bc is not None
                sources = [bc[team.parent[s] - bc_start]]
            nom, exo = zeros_nom[s.start], zeros_exo[s.start]
            outs = steps[(g.level > 0, g.has_children)]([X[s], *sources, nom, nom, nom, exo, exo, exo, params[s]])
            if g.has_children:
                bc, bc_start = outs[2], s.start
            X[s] = outs[0]
    return X
