"""The ``scipy.integrate.solve_ivp`` baseline of section 3: the team as a user would write it.

RK45 per robot: the leader first (with dense output), then each follower against the
leader's dense output, with the same control laws as flatsim (flatness law eqs 49-52 with
the eq 38 inverse, the leader's broadcast, the formation reference of eqs 28-30).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from flatsim import control, model, planning
from flatsim.backend import NumpyBackend

if TYPE_CHECKING:
    from flatsim.scenarios import Scenario

#: the gains of ``flatsim.control.flatness_law`` (x: eq 51, y: eq 52)
GAIN_NAMES = control.FLAT_GAINS


def _one(value: float) -> np.ndarray:
    return np.array([value], dtype=float)


def robot_closed_loop(z: np.ndarray, ref: np.ndarray, gains: dict[str, float], epsilon: float,
                      broadcast: bool = False) -> tuple[list[float], np.ndarray | None, np.ndarray | None]:
    """One flatness-controlled robot's closed-loop rate, and optionally its broadcast.

    Parameters
    ----------
    z : array (4,)
        ``[x, y, theta, v]``, ``v`` the compensator state (eq 37).
    ref : array (4, 2)
        Reference rows ``F_ref .. F_ref'''``.
    gains : dict
        ``rho0_x, rho1_x, rho0_y, rho1_y`` (eqs 51-52).
    epsilon : float
        Regularisation speed of ``1/v`` in the decoupling (eq 38).
    broadcast : bool
        Also return the robot's flat jet ``(1, 4, 2)`` and heading jet ``(1, 4)`` (what a
        leader sends its followers); otherwise both are None.

    Returns
    -------
    rate : list of float
        ``[x', y', theta', v']`` = ``[v cos theta, v sin theta, omega, u_bar]``.
    jet, heading : ndarray or None
    """
    # the control law over NumPy columns, so the baseline runs exactly flatsim's law
    B = NumpyBackend()
    pose, v = [_one(z[0]), _one(z[1]), _one(z[2])], _one(z[3])
    rows = [[_one(ref[k, 0]), _one(ref[k, 1])] for k in range(4)]
    fo = control.flatness_law(B, pose, v, rows, {k: _one(gains[k]) for k in GAIN_NAMES}, _one(epsilon))
    rate = [z[3] * math.cos(z[2]), z[3] * math.sin(z[2]), fo.omega[0], fo.u_bar[0]]
    if not broadcast:
        return rate, None, None
    jet_rows, head = control.broadcast(B, pose, v, fo.u_bar, fo.omega, fo.u_bar_dot, fo.omega_dot)
    jet = np.stack([np.stack(row, -1) for row in jet_rows], -2)
    return rate, jet, np.stack(head, -1)


def ivp_team(sc: Scenario, t_eval: np.ndarray, rtol: float,
             atol: float) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The scenario with ``scipy.integrate.solve_ivp`` (RK45) per robot, as a user would
    write it: the leader first (dense output), then each follower against it.

    Each robot's right-hand side is flatsim's closed-loop law (:func:`robot_closed_loop`);
    the followers' references come from the public :func:`flatsim.model.formation_reference`
    (eqs 28-30). Returns ``({robot: (n_t, 4)}, info)``.
    """
    from scipy.integrate import solve_ivp

    lead_sc = sc.leader
    plan = planning.plan_between(lead_sc.planner, lead_sc.start, lead_sc.goal, sc.duration, lead_sc.plan_start)

    def plan_ref(t: float) -> np.ndarray:
        return plan.eval(t, order=3)[0]

    def leader_rate(t: float, z: np.ndarray) -> list[float]:
        return robot_closed_loop(z, plan_ref(t), lead_sc.flatness, sc.epsilon)[0]

    T = sc.duration
    lead = solve_ivp(leader_rate, (0.0, T), [*lead_sc.start, 0.0], rtol=rtol, atol=atol, t_eval=t_eval,
                     dense_output=True)
    states = {"leader": lead.y.T}
    nfev = lead.nfev
    for f in sc.followers:
        if f.parent != "leader":
            raise ValueError(f"followers: ivp_team supports followers of the leader only, {f.name} follows {f.parent}")
        l_phi = np.array([[f.l, f.phi]])

        def rate(t: float, z: np.ndarray, f=f, l_phi=l_phi) -> list[float]:
            _, jet, heading = robot_closed_loop(lead.sol(t), plan_ref(t), lead_sc.flatness, sc.epsilon, True)
            ref = model.formation_reference(jet, heading, l_phi)[0]
            return robot_closed_loop(z, ref, f.flatness, sc.epsilon)[0]

        sol = solve_ivp(rate, (0.0, T), [*f.start, 0.0], rtol=rtol, atol=atol, t_eval=t_eval)
        states[f.name] = sol.y.T
        nfev += sol.nfev
    return states, {"nfev": int(nfev), "rtol": rtol, "atol": atol, "method": "RK45"}
