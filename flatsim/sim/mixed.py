"""Tracking for every model and mixed teams (issue 16, item 3).

- :func:`gains_from_poles`: the gains ``k_0 .. k_(r-1)`` whose error dynamics
  ``e^(r) + k_(r-1) e^(r-1) + ... + k_0 e = 0`` have the given poles (eqs 53-56 for ``r = 2``).
- :func:`tracking_inputs`: the flatness tracking controller of any model through its
  decoupling map: ``w = F_ref^(r) + sum_k k_k (F_ref^(k) - F^(k))`` per flat coordinate, with
  ``F^(k)`` from ``Model.state_to_jet``, and ``inputs = Model.decouple(state, w)``, so that
  ``F^(r) = w`` (the NumPy twin of ``<model>_tracking`` in :mod:`flatsim.export_c`).
- :func:`track`: one robot of any model on a flat reference, RK4 (:mod:`flatsim.integrate`).
- :func:`simulate_team`: a differential-drive leader on its plan (the flatness law of
  :mod:`flatsim.control`, eqs 49-56, on the extended kinematic model of eq 37) and
  followers of any model, each tracking the formation reference of eqs 28-30 built from the
  leader's broadcast (:func:`flatsim.control.broadcast`, eqs 57-66) with its ``(l, phi)``.
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from flatsim import control, model
from flatsim.backend import NumpyBackend
from flatsim.integrate import rk4, rk4_stages
from flatsim.model import FloatArray
from flatsim.planning.models import Model, resolve
from flatsim.sim.closed_loop import RK4_STABLE, RUNAWAY, DivergenceError

if TYPE_CHECKING:
    from flatsim.planning import FlatTrajectory
    from flatsim.scenarios import Scenario
    from flatsim.sim.runner import Result


def gains_from_poles(poles: Sequence[float]) -> FloatArray:
    """``[k_0, .., k_(r-1)]`` with ``s^r + k_(r-1) s^(r-1) + ... + k_0 = prod (s - p)``.

    Poles must be real and negative (a stable, non-oscillating error). ``(-2, -3)`` gives
    ``[6, 5]``: ``rho0 = 6``, ``rho1 = 5`` of eqs 51-52.
    """
    p = np.asarray(poles, dtype=float)
    if p.ndim != 1 or len(p) == 0 or not np.all(np.isfinite(p)) or np.any(p >= 0):
        raise ValueError(f"poles: expected real negative numbers, got {poles!r}")
    out: FloatArray = np.real(np.poly(p))[::-1][:-1].copy()
    return out


def tracking_inputs(m: str | Model, state: npt.ArrayLike, ref: npt.ArrayLike, gains: npt.ArrayLike,
                    params: Any = None, epsilon: float = 0.0) -> FloatArray:
    """Inputs ``(..., m)`` of the flatness tracking controller of model ``m``.

    Parameters
    ----------
    state : (..., n) measured state in ``Model.state_names`` order.
    ref : (..., r + 1, 2) rows ``F_ref .. F_ref^(r)`` of the reference flat output
        (more rows are ignored), ``r = Model.relative_degree``.
    gains : (..., 2, r) or (..., 2 r) ``k_0 .. k_(r-1)`` for x, then for y (the layout of
        :data:`flatsim.control.FLAT_GAINS` for ``r = 2``).
    epsilon : the rest regularisation of ``Model.decouple`` (m/s; where the model's decouple
        takes one: ``1/speed`` replaced by ``speed / (speed^2 + epsilon^2)``).

    ``state`` is the model's *tracking state* (``tracking_state_names``: the state and its
    dynamic extension) where it has one; the result its tracking inputs.
    """
    mod = resolve(m)
    r = mod.relative_degree
    x = np.asarray(state, dtype=float)
    R = np.asarray(ref, dtype=float)
    if R.ndim < 2 or R.shape[-1] != 2 or R.shape[-2] < r + 1:
        raise ValueError(f"ref: expected shape (..., {r + 1}, 2) (rows F_ref .. F_ref^({r})), got {R.shape}")
    K = np.asarray(gains, dtype=float)
    if K.shape[-1] == 2 * r:
        K = K.reshape(K.shape[:-1] + (2, r))
    if K.shape[-2:] != (2, r):
        raise ValueError(f"gains: expected shape (..., 2, {r}) or (..., {2 * r}), got {K.shape}")
    return _decoupled(mod, x, R, K, params, epsilon, np.asarray(mod.state_to_jet(x, params), dtype=float))


def _decoupled(mod: Model, x: FloatArray, R: FloatArray, K: FloatArray, params: Any, epsilon: float,
               jet: FloatArray) -> FloatArray:
    """:func:`tracking_inputs` given the robot's flat rows ``jet = Model.state_to_jet(x)`` (``(..., r, 2)``)."""
    r = mod.relative_degree
    w = R[..., r, :] + np.einsum("...ik,...ki->...i", K, R[..., :r, :] - jet)
    if _takes_epsilon(getattr(mod.decouple, "__func__", mod.decouple)):
        return np.asarray(mod.decouple(x, w, params, epsilon=epsilon), dtype=float)
    return np.asarray(mod.decouple(x, w, params), dtype=float)


@functools.cache
def _takes_epsilon(decouple: Callable[..., Any]) -> bool:
    """Whether a model's ``decouple`` (the function of the bound method) takes ``epsilon``, read once."""
    return "epsilon" in inspect.signature(decouple).parameters


def tracking_rate(mod: Model, x: FloatArray, u: FloatArray, params: Any) -> FloatArray:
    """Derivative of the tracking state under the tracking inputs (``Model.tracking_dynamics``;
    ``Model.dynamics`` for a model whose tracking state is its state)."""
    f = getattr(mod, "tracking_dynamics", None) or mod.dynamics
    return np.asarray(f(x, u, params), dtype=float)


def plant_inputs(mod: Model, x: FloatArray, u: FloatArray, params: Any) -> FloatArray:
    """The model's own inputs from the tracking state and inputs (``Model.plant_input``, else ``u``)."""
    f = getattr(mod, "plant_input", None)
    return np.asarray(u if f is None else f(x, u, params), dtype=float)


def _tracking_state(mod: Model, jet: FloatArray, params: Any) -> FloatArray:
    """The tracking state at flat rows ``jet`` (``flat_to_tracking_state``, else ``flat_to_state``)."""
    f = getattr(mod, "flat_to_tracking_state", None)
    if f is not None:
        return np.asarray(f(jet[..., : mod.relative_degree, :], params), dtype=float)
    return np.asarray(mod.flat_to_state(jet, params), dtype=float)


def _position(mod: Model, x: FloatArray, params: Any) -> FloatArray:
    """The flat output from the tracking state (its leading entries are the model state)."""
    return np.asarray(mod.state_to_flat(x[..., : len(mod.state_names)], params), dtype=float)


@dataclass
class Tracked:
    """A tracking run: ``time`` ``(n,)``, ``state`` ``(n, n_x)``, flat-output ``error`` ``(n, r, 2)``
    (reference minus robot, derivatives 0..r-1)."""

    time: FloatArray
    state: FloatArray
    error: FloatArray


def track(m: str | Model, reference: Callable[[float], FloatArray] | FlatTrajectory, x0: npt.ArrayLike,
          poles: Sequence[float], duration: float, dt: float = 0.01, params: Any = None,
          epsilon: float = 0.0) -> Tracked:
    """Simulate one robot of model ``m`` from ``x0`` tracking ``reference`` (RK4, step ``dt``).

    ``reference`` is a :class:`~flatsim.planning.FlatTrajectory` or ``t -> rows (r + 1, 2)``;
    ``poles`` (``r`` of them) set the gains of both flat coordinates (:func:`gains_from_poles`).
    Wherever the decoupling map is regular the error obeys the linear ODE of those poles.
    """
    mod = resolve(m)
    r = mod.relative_degree
    if len(poles) != r:
        raise ValueError(f"poles: model {mod.name} has relative degree {r}, so {r} poles, got {len(poles)}")
    k = gains_from_poles(poles)
    gains = np.stack([k, k])
    if callable(reference):
        ref_at = reference
    else:
        traj = reference

        def ref_at(t: float) -> FloatArray:
            rows: FloatArray = traj.eval([min(t, traj.duration)], order=r)[0]
            return rows

    def rate(t: float, x: FloatArray) -> FloatArray:
        return tracking_rate(mod, x, tracking_inputs(mod, x, ref_at(t), gains, params, epsilon), params)

    times = np.arange(0.0, duration + dt / 2, dt)
    states = rk4(rate, np.asarray(x0, dtype=float), times)
    jets = np.asarray(mod.state_to_jet(states, params), dtype=float)  # states: tracking states
    refs = np.stack([ref_at(float(t))[:r] for t in times])
    return Tracked(times, states, refs - jets)


@dataclass
class TeamRun:
    """A mixed-team run: ``time`` ``(n,)``; per robot its ``model`` name, ``state`` ``(n, n_x)``,
    flat output ``position`` ``(n, 2)``, ``reference`` position ``(n, 2)``; the leader's pose
    ``(n, 3)``; per follower the measured ``l_phi`` ``(n, 2)`` to its parent (eq 27 as the
    toolkit measures it, ``flatsim.model.formation_measure``, on the parent's flat output and
    ``theta``)."""

    time: FloatArray
    models: dict[str, str]
    states: dict[str, FloatArray]
    positions: dict[str, FloatArray]
    references: dict[str, FloatArray]
    leader_pose: FloatArray
    l_phi: dict[str, FloatArray]
    #: applied inputs: the leader's ``[v, omega]``, each follower's model inputs
    inputs: dict[str, FloatArray]


@dataclass(frozen=True)
class Follower:
    """A follower of a mixed team: name, model, desired ``(l, phi)`` to its ``parent`` (the leader or
    an earlier follower), poles, initial state."""

    name: str
    model: str | Model
    l_phi: tuple[float, float]
    poles: tuple[float, ...]
    x0: tuple[float, ...] | None = None
    parent: str = "leader"


#: the highest derivative of the leader's plan a mixed team may use (each level of a chain needs one more)
MAX_JET_ORDER = 12


def _plan_rows_at_stages(plan: FlatTrajectory, times: FloatArray, order: int) -> dict[float, FloatArray]:
    """``{t: plan rows 0..order}`` at every RK4 stage time ``t_k``, ``t_k + h/2``, ``t_k + h`` of ``times``
    (formed as :func:`simulate_team` does), in one ``plan.eval``, held after the plan's end."""
    t0 = times[:-1]
    h = times[1:] - t0
    stage = np.unique(np.concatenate([times, t0 + h / 2, t0 + h]))
    rows = plan.eval(np.minimum(stage, plan.duration), order=order)
    return dict(zip(stage.tolist(), rows, strict=True))


def formation_rows(flat: FloatArray, heading: FloatArray, l_phi: FloatArray, k: int) -> FloatArray:
    """Rows ``0..k-1`` ``(k, 2)`` of the formation reference (eqs 28-30) ``p_ref = p - l e^(i (phi + theta))``
    from a parent's flat rows and heading rows ``0..k-1`` (``k >= 3``).

    Rows 0-3 are the generated eqs 28-30 (:func:`flatsim.model.formation_reference`); rows 4 and
    above differentiate ``u = e^(i (phi + theta))`` by Leibniz' rule on ``u' = i theta' u``:
    ``u^(m+1) = sum_j C(m, j) i theta^(j+1) u^(m-j)``.
    """
    head = model.formation_reference(flat[:min(k, 4)], heading[:min(k, 4)], l_phi)
    if k <= 4:
        return head
    u = [np.exp(1j * (l_phi[1] + heading[0]))]
    for m in range(k - 1):
        u.append(sum(math.comb(m, j) * 1j * heading[j + 1] * u[m - j] for j in range(m + 1)))
    p = flat[4:k, 0] + 1j * flat[4:k, 1] - l_phi[0] * np.array(u[4:])
    return np.concatenate([head, np.column_stack([p.real, p.imag])])


def heading_rows(flat: FloatArray, theta: float, k: int, epsilon: float) -> FloatArray:
    """``[theta, theta', .., theta^(k-1)]`` of a path with flat rows ``F..F^(k)`` (the direction of ``F'``).

    With ``z = F'`` in the complex plane, ``q = z'/z`` has ``Im q = theta'`` (and ``Re q = |z|'/|z|``);
    ``z q = z'`` differentiated by Leibniz' rule gives ``q^(m) = (z^(m+1) - sum_(j<m) C(m, j) z^(m-j)
    q^(j)) / z``, so ``theta^(m+1) = Im q^(m)``. ``1/z`` is ``conj(z) / (|z|^2 + epsilon^2)``, the rest
    regularisation of eq 38 (exact for ``|F'| >> epsilon``). Row 0 is ``theta``, the heading of the
    body carrying the flat output (its ``theta`` state), which ``F'`` does not give at rest.
    """
    z = flat[1:k + 1, 0] + 1j * flat[1:k + 1, 1]
    inv = np.conj(z[0]) / (abs(z[0]) ** 2 + epsilon**2)
    q: list[complex] = []
    for m in range(k - 1):
        q.append((z[m + 1] - sum(math.comb(m, j) * z[m - j] * q[j] for j in range(m))) * inv)
    return np.array([theta, *(v.imag for v in q)])


def _error_rows(e: list[FloatArray], gains: FloatArray, rows: int) -> list[FloatArray]:
    """Error rows ``e^(0..rows-1)``: the given ones, then the poles' ODE ``e^(n) = -sum_k k_k e^(n-r+k)``
    (``gains`` ``(2, r)``, ``k_0 .. k_(r-1)`` per flat coordinate)."""
    r = gains.shape[1]
    for n in range(len(e), rows):
        e.append(-sum(gains[:, k] * e[n - r + k] for k in range(r)))
    return e


def tracked_flat_rows(mod: Model, x: FloatArray, R: FloatArray, gains: FloatArray, params: Any,
                      rows: int, jet: FloatArray | None = None) -> FloatArray:
    """Flat rows ``F..F^(rows-1)`` of a robot in tracking state ``x`` on reference rows ``R`` (at least ``rows``).

    Rows ``0..r-1`` are ``Model.state_to_jet``; above, the error ``e = F_ref - F`` of the decoupled
    loop obeys ``e^(r) = -sum_k k_k e^(k)`` (the poles' ODE), hence so does each derivative of it:
    ``e^(n) = -sum_k k_k e^(n-r+k)`` for ``n >= r``, and ``F^(n) = F_ref^(n) - e^(n)``. Row ``r`` is
    the ``w`` :func:`tracking_inputs` applies; the rows are exact where ``F^(r) = w`` is (decoupling
    away from rest, ``|speed| >> epsilon``). ``jet``: rows ``0..r-1`` if already computed.
    """
    r = mod.relative_degree
    jet = np.asarray(mod.state_to_jet(x, params), dtype=float) if jet is None else jet
    out: FloatArray = R[:rows] - np.array(_error_rows(list(R[:r] - jet), gains, rows)[:rows])
    return out


def _leader_jets(jet: FloatArray, hj: FloatArray, plan_rows: FloatArray, gains: Mapping[str, float], order: int,
                 epsilon: float) -> tuple[FloatArray, FloatArray]:
    """The leader's broadcast (flat and heading rows 0-3) extended to flat rows ``0..order + 1`` and
    heading rows ``0..order``: its error ``e = P - F`` on the plan ``P`` obeys eqs 55-56,
    ``e'' = -rho1 e' - rho0 e`` per axis, so ``e^(n) = -rho1 e^(n-1) - rho0 e^(n-2)`` from the
    broadcast's rows 2 and 3 on; heading rows 4 and above from :func:`heading_rows`."""
    K = np.array([[gains["rho0_x"], gains["rho1_x"]], [gains["rho0_y"], gains["rho1_y"]]])
    flat = plan_rows[:order + 2] - np.array(_error_rows(list(plan_rows[:4] - jet), K, order + 2))
    return flat, np.concatenate([hj, heading_rows(flat, float(hj[0]), order + 1, epsilon)[4:]])


def _orders(followers: Sequence[Follower], mods: Sequence[Model]) -> tuple[list[int], int]:
    """``N_i`` (follower ``i``'s reference needs rows ``0..N_i``) and the leader's ``M`` (its children's
    largest ``N``). A child's reference rows ``0..N_c`` take its parent's flat and heading rows
    ``0..N_c``; heading row ``N_c`` takes flat row ``N_c + 1``, so ``N_p = max(r_p, 1 + max_c N_c)``."""
    need = [mod.relative_degree for mod in mods]
    index = {f.name: i for i, f in enumerate(followers)}
    lead = 0
    for i in reversed(range(len(followers))):  # children come after their parents
        if followers[i].parent == "leader":
            lead = max(lead, need[i])
        else:
            j = index[followers[i].parent]
            need[j] = max(need[j], need[i] + 1)
    return need, lead


def _check_parents(followers: Sequence[Follower], mods: Sequence[Model]) -> dict[str, int]:
    """Each robot's depth in the tree (the leader 0), checking that each parent is the leader or an
    earlier follower and that the leader's plan rows a chain needs are within :data:`MAX_JET_ORDER`
    (a follower of relative degree ``r`` at depth ``d`` needs rows up to ``r + d``)."""
    depth = {"leader": 0}
    for f, mod in zip(followers, mods, strict=True):
        if f.parent not in depth:
            raise ValueError(f"followers.{f.name}.parent: {f.parent!r} is not the leader or an earlier follower")
        depth[f.name] = d = depth[f.parent] + 1
        if mod.relative_degree + d > MAX_JET_ORDER:
            raise ValueError(f"followers.{f.name}.parent: at depth {d} a model of relative degree "
                             f"{mod.relative_degree} needs the leader plan's derivatives up to order "
                             f"{mod.relative_degree + d} > {MAX_JET_ORDER}; follow a robot nearer the leader")
    return depth


def simulate_team(plan: FlatTrajectory, followers: Sequence[Follower], *,
                  leader_gains: Mapping[str, float] | None = None, leader_x0: npt.ArrayLike | None = None,
                  duration: float | None = None, dt: float = 0.01, epsilon: float = 0.01,
                  params: Mapping[str, Any] | None = None, check_diverged: bool = True) -> TeamRun:
    """Simulate a differential-drive leader on ``plan`` and followers of any model (RK4, step ``dt``).

    The leader runs :func:`flatsim.control.flatness_law` (eqs 49-56, ``leader_gains`` by
    :data:`flatsim.control.FLAT_GAINS` name, default rho0 = 6, rho1 = 5) on the extended
    kinematic model (eq 37), state ``[x, y, theta, v]``. Each follower tracks the formation
    reference (eqs 28-30, :func:`formation_rows`) of its parent's broadcast with its ``(l, phi)``
    through :func:`tracking_inputs`: the leader's flat jet ``F..F'''`` and heading jet
    (:func:`flatsim.control.broadcast`), a follower's flat rows (:func:`tracked_flat_rows`) and
    heading rows (:func:`heading_rows`). A child of relative degree ``r`` needs its parent's rows
    ``0..r``, so the parent's reference to one order more: each level of a chain adds one, down
    to the leader (rows above 3 from its error ODE, :func:`_leader_jets`), at most
    :data:`MAX_JET_ORDER`.
    A follower without ``x0`` starts on its reference at rest (nudged to leave the rest).
    ``params`` maps follower names to their model parameters (defaults otherwise);
    ``TeamRun.l_phi`` is measured to each follower's parent (its flat output and ``theta``).

    Raises ``ValueError`` naming ``followers.NAME.poles`` or ``followers.NAME.parent`` (not the
    leader or an earlier follower; a chain too deep for :data:`MAX_JET_ORDER`), and
    :class:`~flatsim.sim.closed_loop.DivergenceError` at the first step where a state is
    non-finite or a position beyond :data:`~flatsim.sim.closed_loop.RUNAWAY` (one line naming the
    robot, the time and the likely cause); ``check_diverged=False`` integrates on regardless.
    """
    B = NumpyBackend()
    gains = dict(leader_gains or {"rho0_x": 6.0, "rho1_x": 5.0, "rho0_y": 6.0, "rho1_y": 5.0})
    T = plan.duration if duration is None else float(duration)
    mods = [resolve(f.model) for f in followers]
    for f, mod in zip(followers, mods, strict=True):
        if len(f.poles) != mod.relative_degree:
            raise ValueError(f"followers.{f.name}.poles: model {mod.name} needs {mod.relative_degree} poles")
    _check_parents(followers, mods)
    need, lead = _orders(followers, mods)
    parents = {f.parent for f in followers}
    fgains = [np.stack([gains_from_poles(f.poles)] * 2) for f in followers]
    fparams = [(params or {}).get(f.name) for f in followers]
    lphis = [np.asarray(f.l_phi, dtype=float) for f in followers]
    # reference rows: a leader's child takes the broadcast's four, a follower's child N + 1
    rows = [max(4, need[i] + 1) if f.parent == "leader" else need[i] + 1 for i, f in enumerate(followers)]
    sizes = [len(getattr(mod, "tracking_state_names", mod.state_names)) for mod in mods]
    offsets = np.concatenate([[4], 4 + np.cumsum(sizes)]).astype(int)
    g, eps = {k: np.array([v]) for k, v in gains.items()}, np.array([epsilon])

    times = np.arange(0.0, T + dt / 2, dt)
    plan_at = _plan_rows_at_stages(plan, times, max(4, lead + 1))

    def leader(t: float, xl: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        plan_rows = plan_at[t]
        ref = [[plan_rows[k, :1], plan_rows[k, 1:]] for k in range(5)]
        pose = [xl[:1], xl[1:2], xl[2:3]]
        out = control.flatness_law(B, pose, xl[3:4], ref, g, eps)
        flat, heading = control.broadcast(B, pose, xl[3:4], out.u_bar, out.omega, out.u_bar_dot, out.omega_dot,
                                          out.omega_ddot)
        jet = np.array([[float(a[0]), float(b[0])] for a, b in flat])
        hj = np.array([float(h[0]) for h in heading])
        if lead > 3:
            jet, hj = _leader_jets(jet, hj, plan_rows, gains, lead, epsilon)
        rate = model.kin_dynamics(xl, [float(out.u_bar[0]), float(out.omega[0])])  # eq 37, generated
        return rate, jet, hj

    def rate(X: FloatArray, t: float, start: Callable[[int, FloatArray], FloatArray] | None = None
             ) -> tuple[FloatArray, list[FloatArray], list[FloatArray]]:
        """The team's rate, with what is recorded at ``t``: each follower's reference position and
        every robot's applied inputs (the leader's ``[v, omega]``, each follower's model inputs).
        ``start(i, reference)`` sets follower ``i``'s state first (the initial state, parents first)."""
        lrate, jet, hj = leader(t, X[:4])
        flats, heads = {"leader": jet}, {"leader": hj}
        out, ref_pos, applied = [lrate], [], [np.array([X[3], lrate[2]])]
        for i, (f, mod) in enumerate(zip(followers, mods, strict=True)):  # parents first
            R = formation_rows(flats[f.parent], heads[f.parent], lphis[i], rows[i])
            if start is not None:
                X[offsets[i]:offsets[i + 1]] = start(i, R)
            x = X[offsets[i]:offsets[i + 1]]
            jet_i = np.asarray(mod.state_to_jet(x, fparams[i]), dtype=float)  # once, for the law and the children
            u = _decoupled(mod, x, R, fgains[i], fparams[i], epsilon, jet_i)
            if f.name in parents:
                flats[f.name] = F = tracked_flat_rows(mod, x, R, fgains[i], fparams[i], need[i] + 1, jet_i)
                th = x[mod.state_names.index("theta")] if "theta" in mod.state_names else \
                    math.atan2(F[1, 1], F[1, 0])  # the heading of the body carrying the flat output
                heads[f.name] = heading_rows(F, float(th), need[i], epsilon)
            out.append(tracking_rate(mod, x, u, fparams[i]))
            ref_pos.append(R[0])
            applied.append(plant_inputs(mod, x, u, fparams[i]))
        return np.concatenate(out), ref_pos, applied

    if leader_x0 is None:
        xl0 = np.array([*plan_at[0.0][0], plan.states([0.0])[0][0, 2], 0.0])
    else:
        xl0 = np.asarray(leader_x0, dtype=float)

    def start(i: int, R: FloatArray) -> FloatArray:
        x0 = followers[i].x0
        return _start_on_reference(mods[i], R, fparams[i]) if x0 is None else np.asarray(x0, dtype=float)

    hist = np.empty((len(times), int(offsets[-1])))
    hist[0, :4] = xl0
    rate(hist[0], 0.0, start)
    xy = np.concatenate([[0, 1], *[[o, o + 1] for o in offsets[:-1]]]).astype(int)  # every robot's x, y
    recorded = []  # RK4's first stage at each step: the rate at (t_k, x_k) and its records
    with np.errstate(all="ignore"):  # a step that goes non-finite is reported below, by robot and time
        for k in range(len(times) - 1):
            h = float(times[k + 1] - times[k])
            t_k = float(times[k])
            hist[k + 1], (_, *rec) = rk4_stages(rate, hist[k], h, t_k, t_k + h / 2, t_k + h)
            recorded.append(rec)
            if check_diverged and not (np.isfinite(hist[k + 1]).all() and (np.abs(hist[k + 1, xy]) <= RUNAWAY).all()):
                _diverged(hist[k + 1], offsets, followers, float(times[k + 1]), dt, gains)
    recorded.append(list(rate(hist[-1], float(times[-1])))[1:])
    ref_hist = [[r[0][i] for r in recorded] for i in range(len(followers))]
    in_hist = [[r[1][i] for r in recorded] for i in range(len(followers) + 1)]
    states, positions, poses = {"leader": hist[:, :4]}, {"leader": hist[:, :2]}, {"leader": hist[:, :3]}
    references = {"leader": plan.eval(np.minimum(times, plan.duration), order=0)[:, 0]}
    names, inputs, l_phi = {"leader": "diffdrive"}, {"leader": np.array(in_hist[0])}, {}
    for i, (f, mod) in enumerate(zip(followers, mods, strict=True)):
        xs = hist[:, offsets[i]:offsets[i + 1]]
        states[f.name] = xs
        positions[f.name] = _position(mod, xs, fparams[i])
        references[f.name] = np.array(ref_hist[i])
        inputs[f.name] = np.array(in_hist[i + 1])
        names[f.name] = mod.name
        l_phi[f.name] = model.formation_measure(poses[f.parent], positions[f.name])
        if f.name in parents:
            poses[f.name] = np.column_stack([positions[f.name], _heading_speed(mod, xs, positions[f.name], dt)[:, 0]])
    return TeamRun(times, names, states, positions, references, hist[:, :3].copy(), l_phi, inputs)


def _diverged(X: FloatArray, offsets: npt.NDArray[np.int_], followers: Sequence[Follower], t: float, dt: float,
              leader_gains: Mapping[str, float]) -> None:
    """Raise :class:`~flatsim.sim.closed_loop.DivergenceError` naming the first robot whose state at
    ``t`` is non-finite or beyond :data:`~flatsim.sim.closed_loop.RUNAWAY` (the message of
    :func:`flatsim.sim.closed_loop.check_divergence`, with the team's fastest pole: the leader's
    ``s^2 + rho1 s + rho0`` (eqs 55-56) per axis and every follower's ``poles``)."""
    roots = [np.roots([1.0, leader_gains[f"rho1_{a}"], leader_gains[f"rho0_{a}"]]) for a in "xy"]
    pole = float(max(np.max(np.abs(np.concatenate(roots))), *(abs(p) for f in followers for p in f.poles)))
    names = ["leader", *[f.name for f in followers]]
    bad = [(name, X[offsets[i - 1] if i else 0:offsets[i]]) for i, name in enumerate(names)]
    name, x = next((n, x) for n, x in bad if not (np.isfinite(x).all() and (np.abs(x[:2]) <= RUNAWAY).all()))
    what = "non-finite state" if not np.isfinite(x).all() else f"position beyond {RUNAWAY:g} m"
    dt_max = RK4_STABLE / pole
    cause = (f"the step dt = {dt:g} s exceeds RK4's stable limit {dt_max:.3g} s for the fastest pole (about "
             f"{pole:.3g} 1/s): lower dt") if dt > dt_max else \
        f"a step too coarse for the decoupling near rest, or an unstable closed loop (dt = {dt:g} s): lower dt"
    raise DivergenceError(f"run diverged: flatness/{name} has a {what} at t = {t:.4g} s; likely cause: {cause}")


def _start_on_reference(mod: Model, R: FloatArray, params: Any) -> FloatArray:
    """A state on the reference position with the reference's direction, at (almost) rest.

    A reference at rest gives no heading through ``flat_to_state``; the jet is nudged to a
    small speed along the direction of the reference's first non-zero derivative, or along
    ``+x`` if none.
    """
    K = mod.flat_order
    jet = np.zeros((K + 1, 2))
    jet[: min(K + 1, len(R))] = R[: K + 1]
    direction = next((R[k] for k in range(1, len(R)) if np.linalg.norm(R[k]) > 1e-12), np.array([1.0, 0.0]))
    direction = direction / np.linalg.norm(direction)
    if np.linalg.norm(jet[1]) < 1e-9:
        jet[1] = 1e-6 * direction
        jet[2:] = 0.0
    return _tracking_state(mod, jet, params)


def default_poles(relative_degree: int) -> tuple[float, ...]:
    """Poles of a mixed-team follower that gives none: ``-1, -1.5, -2, ...`` (1/s), one per order."""
    return tuple(-1.0 - 0.5 * k for k in range(relative_degree))


def _start_at_pose(mod: Model, pose: npt.ArrayLike, params: Any) -> FloatArray:
    """The model's state at (almost) rest with its flat output at ``pose[:2]`` heading ``pose[2]``."""
    x, y, th = (float(v) for v in np.asarray(pose, dtype=float))
    jet = np.zeros((mod.flat_order + 1, 2))
    jet[0] = [x, y]
    jet[1] = 1e-6 * np.array([np.cos(th), np.sin(th)])
    return _tracking_state(mod, jet, params)


def _heading_speed(mod: Model, states: FloatArray, positions: FloatArray, dt: float) -> FloatArray:
    """``[theta, v]`` columns for the result layout: the state's ``theta`` and ``v`` where it has them
    (else the direction and speed of the flat output, by finite differences)."""
    names = list(mod.state_names)
    vel = np.gradient(positions, dt, axis=0)
    theta = states[:, names.index("theta")] if "theta" in names else np.arctan2(vel[:, 1], vel[:, 0])
    v = states[:, names.index("v")] if "v" in names else np.linalg.norm(vel, axis=1)
    return np.column_stack([theta, v])


def run_scenario(sc: Scenario, check_diverged: bool = True) -> Result:
    """A scenario with robots other than the differential drive, as a runner ``Result``.

    Called by :func:`flatsim.sim.run` when any follower's ``model`` is not ``"diffdrive"``:
    the leader (a differential drive) on ``sc.leader``'s plan with its flatness gains, every
    follower on its ``parent`` (the leader or a follower; ``follow = "pose"`` under a follower)
    with its ``(l, phi)``, model, ``params``, ``poles`` (:func:`default_poles` when empty) and
    start pose, through :func:`simulate_team` at the scenario's ``dt``. Only the ``flatness``
    controller and the kinematic plant apply. The result's ``states[robot]`` are ``[x, y,
    theta, v]`` of each flat output (the axle midpoint of the body that carries it), so
    :mod:`flatsim.metrics`, the report and the figures read a mixed team as any other; each
    robot's model and parameters are in ``result.metrics["mixed"]``. :func:`flatsim.sim.run`
    adds the chain and step-size warnings (``run_scenario`` alone does not).
    """
    from flatsim.metrics import team_metrics
    from flatsim.sim.references import plan_for
    from flatsim.sim.runner import Result as RunnerResult

    bad = [c for c in sc.controllers if c != "flatness"]
    if bad:
        raise ValueError(f"scenario.controllers: a mixed team (a robot model other than diffdrive) runs the "
                         f"flatness controller only; remove {bad}")
    if sc.plant != "kinematic":
        raise ValueError("scenario.plant: a mixed team runs on the kinematic plant only")
    followers, mods = [], {}
    for f in sc.followers:
        if f.parent != "leader" and f.follow != "pose":
            raise ValueError(f"scenario.followers.{f.name}.follow: a mixed-team follower of a follower builds its "
                             f"reference on its parent's pose (follow = \"pose\"), got {f.follow!r}")
        mods[f.name] = mod = resolve(f.model)
        followers.append(Follower(f.name, f.model, (f.l, f.phi), f.poles or default_poles(mod.relative_degree),
                                  tuple(_start_at_pose(mod, f.start, f.params)), f.parent))
    plan = plan_for(sc)
    x0 = [*sc.leader.start, 0.0]
    params = {f.name: f.params for f in sc.followers}
    team = simulate_team(plan, followers, leader_gains=sc.leader.flatness or None, leader_x0=x0,
                         duration=sc.duration, dt=sc.dt, epsilon=sc.epsilon, params=params,
                         check_diverged=check_diverged)
    every = sc.record_every
    t = team.time[::every]
    states: dict[str, Any] = {"flatness": {}}
    for name, xs in team.states.items():
        if name == "leader":
            states["flatness"][name] = xs[::every]
            continue
        cols = _heading_speed(mods[name], xs, team.positions[name], sc.dt)
        states["flatness"][name] = np.column_stack([team.positions[name], cols])[::every]
    refs = {"flatness": {k: v[::every] for k, v in team.references.items()}}
    inputs = {"flatness": {k: v[::every] for k, v in team.inputs.items()}}
    result = RunnerResult(sc, t, states, refs, inputs, plan)
    for robot, arr in states["flatness"].items():
        states.setdefault(robot, arr)
    result.metrics = team_metrics(result)
    result.metrics["mixed"] = {"models": team.models,
                               "params": {f.name: {**getattr(mods[f.name], "default_params", {}), **f.params}
                                          for f in sc.followers}}
    result.metrics["warnings"] = []
    return result


def report_lines(metrics: Mapping[str, Any]) -> list[str]:
    """The REPORT.md section of a mixed team (empty for any other run): each robot's model and
    its final formation errors (:mod:`flatsim.metrics`: measured minus desired, eq 27)."""
    mixed_info = metrics.get("mixed")
    if not mixed_info:
        return []
    robots = metrics.get("controllers", {}).get("flatness", {})
    lines = ["## Mixed team", "",
             "Each robot tracks with its own model's decoupling map (`flatsim/sim/mixed.py`, docs/SCENARIOS.md).", "",
             "| robot | model | parameters | final distance error (m) | final bearing error (rad) |",
             "|---|---|---|---|---|"]
    params = mixed_info.get("params", {})
    for name, kind in mixed_info["models"].items():
        entry = robots.get(name, {})
        dist = entry.get("distance_error", {}).get("final")
        bear = entry.get("bearing_error", {}).get("final")
        cells = ["-" if v is None else f"{v:.3g}" for v in (dist, bear)]
        given = ", ".join(f"{k} = {v:g}" for k, v in params.get(name, {}).items()) or "-"
        lines.append(f"| {name} | {kind} | {given} | {cells[0]} | {cells[1]} |")
    return [*lines, ""]
