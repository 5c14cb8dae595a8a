"""The team's closed-loop rate as one CasADi Function (the compiled backend's right-hand side).

One robot's laws are built once as an SX Function (a leader's and a follower's, each with
and without a broadcast) and mapped over the robots of each tree-level group, so the graph
and the generated C grow with the depth of the tree, not with the number of robots.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flatsim.backend import CasadiBackend, CasadiExpr
from flatsim.sim.closed_loop import ClosedLoop, follower_inputs, robot_rates
from flatsim.sim.layout import BC, EXO, NOMINAL, STATE, N, P

if TYPE_CHECKING:
    import casadi as ca

    from flatsim.backend import Rows


def casadi_rate(loop: ClosedLoop) -> ca.Function:
    """``closed_loop_rate(X (n_state, n), plan (8, 1), nominal (6, n_ol), exo (6, n_exo)[,
    delayed (BC.size, n_lead)]) -> (X', aux)``, robots as columns."""
    import casadi as ca

    B = CasadiBackend()
    team, plant = loop.team, loop.plant
    laws = loop.laws
    x = ca.SX.sym("x", len(STATE))
    nom = ca.SX.sym("nominal", len(NOMINAL))
    exo = ca.SX.sym("exo", len(EXO))
    p = ca.SX.sym("p", P.size)
    pc: list[CasadiExpr] = [p[i] for i in range(P.size)]

    def robot_functions(name: str, source: CasadiExpr, ref: Rows, frame: list[CasadiExpr] | None,
                        lead_speed: CasadiExpr) -> dict[bool, ca.Function]:
        """``{has_children: Function}``: robots nobody follows need no broadcast, and CasADi
        drops what only the broadcast used (the input rates, the reference jerk)."""
        rates, aux, bc = robot_rates(B, [x[i] for i in range(len(STATE))], ref, frame, lead_speed,
                                     [nom[i] for i in range(len(NOMINAL))], [exo[i] for i in range(len(EXO))],
                                     pc, ca.SX(loop.epsilon), ca.SX(loop.pid_filter), laws, plant)
        # the inlined generated maps each build their own sin/cos of the same angles:
        # casadi.cse merges identical subexpressions (a follower's trig count halves)
        outs = ca.cse([ca.vertcat(*rates), ca.vertcat(*aux), ca.vertcat(*bc)])
        ins = [x, source, nom, exo, p]
        return {True: ca.Function(f"{name}_parent", ins, outs),
                False: ca.Function(f"{name}_leaf", ins, outs[:2])}

    plan = ca.SX.sym("plan", 10)  # rows F_d..F_d^(4) of the plan
    leader = robot_functions("leader_rates", plan, [[plan[2 * r], plan[2 * r + 1]] for r in range(5)],
                             None, ca.SX(0))
    parent_bc = ca.SX.sym("parent", BC.size)
    pbc: list[CasadiExpr] = [parent_bc[k] for k in range(BC.size)]
    follower = robot_functions("follower_rates", parent_bc, *follower_inputs(B, pbc, pc))

    n, n_ol = team.n, max(1, len(team.open_loop))
    n_exo = team.n if loop.perturbations.random else 1
    X = ca.MX.sym("X", len(STATE), n)
    PLAN = ca.MX.sym("plan", 8, 1)
    NOM = ca.MX.sym("nominal", len(NOMINAL), n_ol)
    EX = ca.MX.sym("exo", len(EXO), n_exo)
    n_lead = sum(g.robots.stop - g.robots.start for g in team.groups if g.level == 0)
    DELAY = ca.MX.sym("delayed", BC.size, n_lead) if loop.delayed else None
    nominal: CasadiExpr = ca.MX.zeros(len(NOMINAL), n)  # an MX (casadi's stub resolves it to Sparsity)
    if len(team.open_loop):
        nominal[:, [int(i) for i in team.open_loop]] = NOM
    PAR = ca.DM(team.param_matrix().T)
    rates: list[CasadiExpr] = []
    aux: list[CasadiExpr] = []
    bcs: list[CasadiExpr] = []
    for g in team.groups:
        s = g.robots
        n_s = s.stop - s.start
        if g.level == 0:
            plan_snap = NOM[N.plan_snap.start : N.plan_snap.stop, 0]
            fn, source = leader[g.has_children], ca.repmat(ca.vertcat(PLAN, plan_snap), 1, n_s)
        else:
            # an MX (for untyped arguments casadi's stub picks its Sparsity overload of horzcat)
            broadcasts: CasadiExpr = ca.horzcat(*bcs)
            fn, source = follower[g.has_children], broadcasts[:, [int(i) for i in team.parent[s]]]
        ex = EX[:, s] if n_exo == n else ca.repmat(EX, 1, n_s)
        out = fn.map(n_s)(X[:, s], source, nominal[:, s], ex, PAR[:, s])
        rates.append(out[0])
        aux.append(out[1])
        if g.has_children:
            bcs.append(DELAY[:, s] if DELAY is not None and g.level == 0 else out[2])
    ins = [X, PLAN, NOM, EX] + ([DELAY] if DELAY is not None else [])
    return ca.Function("closed_loop_rate", ins, [ca.horzcat(*rates), ca.horzcat(*aux)])
