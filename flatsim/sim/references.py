"""What each robot tracks: the leader's plan and the formation references (eqs 28-30, 39).

- :func:`plan_for`: the leader's plan from the scenario (planner registry of
  :mod:`flatsim.planning`).
- :func:`follower_reference`: a follower's reference rows from its parent's broadcast.
- :func:`open_loop_signals`: nominal inputs of the open-loop robots (no feedback).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from flatsim import model
from flatsim.planning import FlatTrajectory, plan_between
from flatsim.scenarios import Scenario
from flatsim.sim.layout import BC, NOMINAL, N
from flatsim.sim.team import Team

if TYPE_CHECKING:
    from flatsim.backend import Backend, Col, Cols, Rows
    from flatsim.model import FloatArray
    from flatsim.params import RobotParams

#: speed below which a reference is treated as at rest, relative to its top speed
REST_SPEED = 1e-9
#: m/s, speed below which a reference is treated as at rest in any case: there eq 39's
#: ``omega = (F' x F'') / |F'|^2`` is rounding noise (a formation reference leaving rest
#: gave 517 rad/s at t = 0.25 ms), so the heading rate is continued from the first
#: instant above it (an implementation choice)
REST_SPEED_ABS = 1e-6


def plan_for(scenario: Scenario) -> FlatTrajectory:
    """The leader's plan from the Table 4 start and goal by ``scenario.leader.planner``:
    eqs 43-47 (``"quintic"``) or the heading-aware rest-to-rest plan (``"rest_to_rest"``)."""
    lead = scenario.leader
    return plan_between(lead.planner, lead.start, lead.goal, scenario.duration, lead.plan_start)


def heading_jet(state: FloatArray, rate: FloatArray) -> FloatArray:
    """``[theta, omega, omega_dot, 0]`` of a plan from its states and state rates.

    From ``FlatTrajectory.states`` (exact, rest limits included) and the model's rate at
    them; the third derivative is not needed by any reference row used here and is 0.
    """
    return np.column_stack([state[:, 2], state[:, 4], rate[:, 4], np.zeros(len(state))])


def _fill_rest(values: FloatArray, moving: npt.NDArray[np.bool_]) -> FloatArray:
    """Continue ``values`` from the nearest moving instant where the reference rests."""
    if moving.all():
        return values
    if not moving.any():
        return np.zeros_like(values)
    idx = np.flatnonzero(moving)
    here = np.arange(len(values))
    pos = np.searchsorted(idx, here)
    after = idx[np.clip(pos, 0, len(idx) - 1)]
    before = idx[np.clip(pos - 1, 0, len(idx) - 1)]
    nearest = np.where(np.abs(before - here) < np.abs(after - here), before, after)
    return np.where(moving, values, values[nearest])


def nominal_inputs(rows: FloatArray) -> FloatArray:
    """``[v, omega, u_bar, omega_dot]`` along a reference jet ``(n_t, 4, 2)`` (eq 39).

    Forward branch ``v = |F'|``; at rest instants the heading rate is continued from the
    nearest moving instant and ``v = 0`` (the map of eq 39 is 0/0 there).
    """
    speed = np.linalg.norm(rows[:, 1], axis=-1)
    moving = speed > max(REST_SPEED * max(1.0, float(speed.max(initial=0.0))), REST_SPEED_ABS)
    with np.errstate(invalid="ignore", divide="ignore"):
        u_bar, omega = model.kin_flat_to_state(rows[:, :3])[1].T
        cross_dot = rows[:, 1, 0] * rows[:, 3, 1] - rows[:, 1, 1] * rows[:, 3, 0]
        dot12 = np.sum(rows[:, 1] * rows[:, 2], axis=-1)
        omega_dot = cross_dot / speed**2 - 2 * omega * dot12 / speed**2
    return np.column_stack(
        [speed, _fill_rest(omega, moving), _fill_rest(u_bar, moving), _fill_rest(omega_dot, moving)]
    )


def open_loop_signals(team: Team, traj: FlatTrajectory, t: FloatArray, params: RobotParams) -> FloatArray:
    """Nominal signals ``(len(t), n_open_loop, len(NOMINAL))`` for the open-loop robots
    (``team.open_loop``), columns :data:`flatsim.sim.layout.NOMINAL`.

    Leaders: the plan's own inputs (rest limits exact). Followers: the inputs along their
    reference built by eqs 28-30 on the *planned* leader motion (no robot measures
    anything in open loop). Every row also holds the plan's snap (:data:`NOMINAL`).
    """
    out = np.zeros((len(t), max(1, len(team.open_loop)), len(NOMINAL)))
    state, torque = traj.states(t, params)
    rate = model.dynamics(state, torque, params)
    leader_nominal = np.column_stack([state[:, 3], state[:, 4], rate[:, 3], rate[:, 4]])
    rows = traj.eval(t, order=4)
    out[:, :, N.plan_snap] = rows[:, None, 4]
    rows = rows[:, :4]
    heading = heading_jet(state, rate)
    for j, i in enumerate(team.open_loop):
        if team.parent[i] < 0:
            out[:, j, :4] = leader_nominal
            out[:, j, 4:6] = rows[:, 0]
        else:
            ref = model.formation_reference(rows, heading, team.l_phi[i])
            out[:, j, :4] = nominal_inputs(ref)
            out[:, j, 4:6] = ref[:, 0]
    return out


def follower_reference(B: Backend, parent_bc: Cols, l: Col, phi: Col, follow_reference: Col  # noqa: E741
                       ) -> tuple[Rows, Cols]:
    """Reference rows ``F_ref..F_ref'''`` of followers from their parents' broadcasts (eqs 28-30),
    and the heading jet of the frame they are built in.

    ``follow_reference`` (column of 0/1) selects what the reference rests on: 0, the parent's
    own motion (its flat jet and heading jet: the dissertation's leader-follower scheme); 1,
    the parent's broadcast *reference* and frame heading (:data:`BC` ``ref_flat``,
    ``ref_heading``), so that down a chain every reference is the leader's measured pose
    plus the composed offsets, rotated with the leader's heading.
    """
    m = follow_reference
    own, relayed = parent_bc[BC.flat], parent_bc[BC.ref_flat]
    flat = [m * relayed[k] + (1 - m) * own[k] for k in range(len(own))]
    frame = [m * r + (1 - m) * o for r, o in zip(parent_bc[BC.ref_heading], parent_bc[BC.heading], strict=True)]
    rows = [[flat[2 * r], flat[2 * r + 1]] for r in range(4)]
    ref: Rows = B.call("formation_reference", rows, frame, [l, phi])
    return ref, frame
