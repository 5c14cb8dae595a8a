"""Torque-level flatness control on the full reduced dynamic model (beyond the dissertation).

Plant: the reduced torque model of eqs 20-24 as derived (generated ``dynamics``), state
``[x, y, theta, v, omega]``, inputs the wheel torques ``[tau_r, tau_l]``.

Why a dynamic extension
-----------------------
With the flat output ``F = (x, y)``:

- ``F' = v h`` with ``h = (cos theta, sin theta)``: no input;
- ``F'' = v_dot h + v omega n`` (``n = (-sin theta, cos theta)``): the torques enter only
  through ``v_dot``; ``omega_dot`` does not appear, so the 2 x 2 decoupling matrix at
  this order is singular (rank 1);
- ``F''' = (a_dot - v omega^2) h + (2 a omega + v omega_dot) n`` with ``a = v_dot``.

So ``a = v_dot`` is made a controller state (one integrator on the longitudinal
channel, the torque-level analogue of eq 37's ``v``). On the extended state
``[x, y, theta, v, omega, a]`` with inputs ``[a_dot, omega_dot]`` the flat output has
relative degree (3, 3) = 6 = the extended dimension, and
``F''' = R(theta) diag(1, v) [a_dot, omega_dot] + (-v omega^2, 2 a omega)`` is invertible
wherever ``v != 0``: that inverse is the generated ``torque_decouple``. The wheel torques
that realise ``v_dot = a`` and ``omega_dot`` are the generated ``inverse_dynamics``
(eq 19); the flatness map is used through the third derivative.

Control law
-----------
``e = F - F_ref`` (note: the dissertation's eqs 49-50 use the opposite sign),
``F, F', F''`` from the measured state and ``a`` (generated ``kin_state_to_flat``),

    mu = F_ref''' - k2 e'' - k1 e' - k0 e        (per flat axis)

so that, where the decoupling is exact, ``e''' + k2 e'' + k1 e' + k0 e = 0`` with the
characteristic polynomial ``prod (s - p_i)`` of the requested error-dynamics poles.

At rest (``v -> 0``) ``1/v`` is regularised as a Tikhonov-regularised solve of
``v omega_dot = num`` about the reference's own yaw acceleration:
``omega_dot = (v num + eps^2 omega_dot_ref) / (v^2 + eps^2)``. It equals the exact law
for ``|v| >> eps`` and returns exactly ``omega_dot_ref`` on the reference, so a robot
started on a rest-to-rest plan follows it to integration accuracy through the rest
instants (the generated ``torque_decouple`` supplies ``v num / (v^2 + eps^2)``; the
``eps^2`` term is added here).

Saturation: wheel torques are clipped per wheel to ``+-torque_limit``. The extension
state is then back-calculated towards the acceleration actually realised,
``a_dot += (v_dot_applied - a) / t_aw`` (anti-windup; exactly zero when unsaturated,
since ``inverse_dynamics`` then realises ``v_dot = a``).

Baseline: :func:`simulate_cascade` drives the same torque plant with the dissertation's
kinematic design (eqs 49-56, :func:`flatsim.control.flatness_law`, which commands
``u_bar = v_dot`` and ``omega``) through an inner loop
``omega_dot = omega_dot_c + k_omega (omega_c - omega)``, torques from ``inverse_dynamics``.

Everything is pure NumPy over a leading robot axis and uses only generated maps.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
import numpy.typing as npt

from flatsim import control, model
from flatsim.angles import wrap_angle
from flatsim.backend import NumpyBackend
from flatsim.control import FLAT_GAINS
from flatsim.integrate import rk4_stages
from flatsim.params import RobotParams
from flatsim.planning import FlatTrajectory
from flatsim.sim.plant import inner_loop_torques
from flatsim.thesis import FLATNESS_GAINS

if TYPE_CHECKING:
    from flatsim.model import FloatArray, ParamsLike

#: one reference per robot: a trajectory, or a sequence of them
Trajectories: TypeAlias = "FlatTrajectory | Sequence[FlatTrajectory]"

#: the dissertation's leader gains (section 4.4) in :data:`flatsim.control.FLAT_GAINS` order
THESIS_GAINS = tuple(FLATNESS_GAINS["leader"][k] for k in FLAT_GAINS)


def gains_from_poles(poles: npt.ArrayLike) -> FloatArray:
    """Gains ``[k0, k1, k2]`` per flat axis, shape ``(2, 3)``, from error-dynamics poles.

    ``s^3 + k2 s^2 + k1 s + k0 = prod_i (s - p_i)``.

    Parameters
    ----------
    poles : array_like, shape (3,) or (2, 3)
        Three poles (complex allowed, in conjugate pairs) for both axes, or one row per
        axis (``x``, ``y``). All must have negative real parts.
    """
    arr = np.asarray(poles, dtype=complex)
    if arr.shape == (3,):
        arr = np.stack([arr, arr])
    if arr.shape != (2, 3) or not np.all(np.isfinite(arr)):
        raise ValueError(f"poles: expected 3 finite poles, or 2 rows of 3, got shape {arr.shape}")
    if np.any(arr.real >= 0):
        raise ValueError(f"poles: every pole must have a negative real part, got {arr.tolist()}")
    out = np.empty((2, 3))
    for i, row in enumerate(arr):
        c = np.poly(row)  # [1, k2, k1, k0]
        if np.max(np.abs(c.imag)) > 1e-9 * max(1.0, np.max(np.abs(c))):
            raise ValueError(f"poles: complex poles must come in conjugate pairs, got {row.tolist()}")
        out[i] = c.real[::-1][:3]
    return out


# ---------------------------------------------------------------------------------------
# references


@dataclass(frozen=True)
class ReferenceSamples:
    """A batch of references sampled on a time grid.

    ``flat`` ``(n_t, n, 4, 2)`` rows ``F..F'''``; ``state`` ``(n_t, n, 5)`` and ``torque``
    ``(n_t, n, 2)`` through the generated maps (exact rest limits); ``rates`` ``(n_t, n, 2)``
    ``[v_dot, omega_dot]``. After a trajectory's end the robot's reference rests at its goal.
    """

    flat: FloatArray
    state: FloatArray
    torque: FloatArray
    rates: FloatArray


def _trajectories(trajs: Trajectories) -> list[FlatTrajectory]:
    if isinstance(trajs, FlatTrajectory):
        return [trajs]
    out = list(trajs)
    if not out or not all(isinstance(t, FlatTrajectory) for t in out):
        raise ValueError("trajs: expected a FlatTrajectory or a non-empty sequence of them")
    return out


def _params(params: ParamsLike | None, n: int) -> FloatArray:
    p = model.params_array(params)
    p = np.broadcast_to(p, (n, 5)) if p.ndim == 1 else p
    if p.shape != (n, 5):
        raise ValueError(f"params: expected one RobotParams, shape (5,) or ({n}, 5), got {p.shape}")
    return np.ascontiguousarray(p)


def sample_references(trajs: Trajectories, times: npt.ArrayLike, params: ParamsLike | None = None,
                      side: str = "left") -> ReferenceSamples:
    """Sample references (one trajectory per robot) at ``times`` (see :class:`ReferenceSamples`).

    At a trajectory's final time the jerk of a rest-to-rest plan jumps to the held rest's
    zero: ``side="left"`` samples the plan there, ``"right"`` the rest (an integrator step
    that starts at the end must see the right limit, one that ends there the left one).
    """
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    trajs = _trajectories(trajs)
    p = _params(params, len(trajs))
    times = np.asarray(times, dtype=float)
    n_t, n = len(times), len(trajs)
    flat = np.zeros((n_t, n, 4, 2))
    state = np.zeros((n_t, n, 5))
    torque = np.zeros((n_t, n, 2))
    for i, tr in enumerate(trajs):
        tc = np.minimum(times, tr.duration)
        end = np.abs(times - tr.duration) <= 1e-12 * tr.duration  # grid rounding at the end
        after = (times > tr.duration) & ~end if side == "left" else (times > tr.duration) | end
        flat[:, i] = tr.eval(tc, order=3)
        flat[after, i, 1:] = 0.0  # resting at the goal
        state[:, i], torque[:, i] = tr.states(tc, p[i])
        state[after, i, 3:] = 0.0
        torque[after, i] = model.inverse_dynamics(state[after, i], np.zeros(2), p[i])
    rates = model.dynamics(state, torque, p[None])[..., 3:5]
    return ReferenceSamples(flat, state, torque, rates)


# ---------------------------------------------------------------------------------------
# control laws


def torque_law(state: npt.ArrayLike, a: npt.ArrayLike, ref_flat: FloatArray, ref_omega_dot: FloatArray,
               gains: npt.ArrayLike, epsilon: float, params: ParamsLike | None = None) -> tuple[FloatArray, FloatArray]:
    """Torque-level flatness law: commanded torques and the extension rate ``a_dot``.

    Parameters
    ----------
    state : ndarray, shape (n, 5)
        Measured ``[x, y, theta, v, omega]``.
    a : ndarray, shape (n,)
        Extension state (commanded ``v_dot``).
    ref_flat : ndarray, shape (n, 4, 2)
        Reference rows ``F_ref..F_ref'''``.
    ref_omega_dot : ndarray, shape (n,)
        Reference yaw acceleration (for the rest regularisation).
    gains : ndarray, shape (2, 3) or (n, 2, 3)
        ``[k0, k1, k2]`` per axis (:func:`gains_from_poles`).
    epsilon : float
        Regularisation speed (m/s, >= 0; 0 gives the exact law, singular at rest).
    params : RobotParams or array, optional

    Returns
    -------
    torque : ndarray, shape (n, 2)
    a_dot : ndarray, shape (n,)
    """
    state = np.asarray(state, dtype=float)
    a = np.asarray(a, dtype=float)
    p = model.params_array(params)
    flat = model.kin_state_to_flat(state[..., :4], np.stack([a, state[..., 4]], axis=-1))  # F, F', F''
    e = flat - ref_flat[..., :3, :]  # (n, 3, 2): e, e', e''
    k = np.asarray(gains, dtype=float)
    mu = ref_flat[..., 3, :] - np.einsum("...ij,...ji->...i", k, e)
    rates = model.torque_decouple(state, a, mu, epsilon)
    v = state[..., 3]
    eps2 = float(epsilon) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        blend = np.where(eps2 > 0, eps2 / (eps2 + v**2), 0.0)
    omega_dot = rates[..., 1] + blend * ref_omega_dot
    torque = model.inverse_dynamics(state, np.stack([a, omega_dot], axis=-1), p)
    return torque, rates[..., 0]


def cascade_law(state: npt.ArrayLike, ref_flat: FloatArray, gains: Sequence[npt.ArrayLike], epsilon: float,
                k_omega: float, params: ParamsLike | None = None) -> FloatArray:
    """The dissertation's kinematic flatness design on the torque plant, through an inner loop.

    Outer loop: :func:`flatsim.control.flatness_law` (eqs 49-52 with the eq 38 inverse)
    on the measured pose and speed, giving ``u_bar`` (= commanded ``v_dot``), ``omega_c``
    and its rate. Inner loop: ``omega_dot = omega_dot_c + k_omega (omega_c - omega)``;
    torques from ``inverse_dynamics(state, [u_bar, omega_dot])``.

    ``gains`` is ``[rho0_x, rho1_x, rho0_y, rho1_y]`` (scalars or ``(n,)`` columns).
    """
    state = np.asarray(state, dtype=float)
    n = state.shape[0]
    B = NumpyBackend()
    ref = [[ref_flat[:, r, 0], ref_flat[:, r, 1]] for r in range(4)]
    cols = {k: np.broadcast_to(np.asarray(g, dtype=float), (n,)) for k, g in zip(FLAT_GAINS, gains, strict=True)}
    measured = [state[:, i] for i in range(5)]
    out = control.flatness_law(B, measured[:3], measured[3], ref, cols, np.full(n, float(epsilon)))
    p = np.broadcast_to(model.params_array(params), (n, 5))
    # the speed command is the measured speed: the inner loop adds no speed feedback (k_v unused)
    torque = inner_loop_torques(B, [p[:, k] for k in range(5)], measured, measured[3], out.omega, out.u_bar,
                                out.omega_dot, (0.0, k_omega))
    return np.stack(torque, axis=-1)


# ---------------------------------------------------------------------------------------
# closed-loop simulation on the torque plant


@dataclass(frozen=True)
class TorqueRun:
    """A closed-loop run on the torque plant, batched over robots.

    Arrays have leading axes ``(n_t, n)``: ``state`` ``[x, y, theta, v, omega]``,
    ``extension`` the controller states (``a`` for the torque law; empty for the cascade),
    ``torque`` the applied (saturated) torques, ``torque_cmd`` the commanded ones,
    ``reference`` the reference states, ``saturated`` whether any wheel was clipped.
    """

    controller: str
    time: FloatArray
    state: FloatArray
    extension: FloatArray
    torque: FloatArray
    torque_cmd: FloatArray
    reference: FloatArray
    reference_flat: FloatArray
    saturated: npt.NDArray[np.bool_]
    torque_limit: float | None

    @property
    def position_error(self) -> FloatArray:
        """``|F - F_ref|`` ``(n_t, n)``."""
        err: FloatArray = np.linalg.norm(self.state[..., :2] - self.reference[..., :2], axis=-1)
        return err

    @property
    def heading_error(self) -> FloatArray:
        """``theta - theta_ref`` wrapped, ``(n_t, n)``."""
        err: FloatArray = wrap_angle(self.state[..., 2] - self.reference[..., 2])
        return err

    @property
    def saturation_time(self) -> FloatArray:
        """Seconds with at least one wheel torque clipped, per robot (left Riemann sum)."""
        dt = np.diff(self.time)
        seconds: FloatArray = np.sum(self.saturated[:-1] * dt[:, None], axis=0)
        return seconds

    def summary(self) -> dict[str, Any]:
        """JSON-ready per-robot metrics (lists over robots)."""
        pe = self.position_error
        return {
            "controller": self.controller,
            "max_position_error_m": pe.max(axis=0).tolist(),
            "rms_position_error_m": np.sqrt(np.mean(pe**2, axis=0)).tolist(),
            "final_position_error_m": pe[-1].tolist(),
            "max_heading_error_rad": np.abs(self.heading_error).max(axis=0).tolist(),
            "final_heading_error_rad": np.abs(self.heading_error[-1]).tolist(),
            "max_abs_torque_Nm": np.abs(self.torque).max(axis=(0, 2)).tolist(),
            "saturation_time_s": self.saturation_time.tolist(),
            "torque_limit_Nm": self.torque_limit,
        }


#: the controller-state rate for the applied torques
ZRate: TypeAlias = "Callable[[FloatArray], FloatArray]"
#: ``law(ref, j, X, Z) -> (torque_cmd, Z_dot_fn)`` (see :func:`_integrate`)
Law: TypeAlias = "Callable[[ReferenceSamples, int, FloatArray, FloatArray], tuple[FloatArray, ZRate]]"


SATURATION_MODES = ("clip", "scale")


def saturate(torque: npt.ArrayLike, limit: float | None, mode: str = "clip") -> FloatArray:
    """Wheel torques within ``+-limit``: ``"clip"`` each wheel, or ``"scale"`` both by the
    same factor (keeps the ratio of the wheel torques, so the commanded curvature of the
    acceleration, at the price of the other wheel's authority)."""
    tau: FloatArray = np.asarray(torque, dtype=float)
    if limit is None:
        return tau
    if mode == "clip":
        return np.clip(tau, -limit, limit)
    peak: FloatArray = np.max(np.abs(tau), axis=-1, keepdims=True)
    return tau * np.minimum(1.0, limit / np.maximum(peak, 1e-300))


def _integrate(law: Law, refs: tuple[ReferenceSamples, ReferenceSamples], X0: FloatArray, Z0: FloatArray,
               p: FloatArray, n_steps: int, h: float, torque_limit: float | None, mode: str = "clip"
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """RK4 over the plant and controller states; ``law(ref, j, X, Z) -> (torque_cmd, Z_dot_fn)``.

    ``j`` indexes the half-step reference grid; ``refs`` = (right limits, left limits):
    each step's first stage uses the right limit, its last the left one. ``Z_dot_fn(tau)``
    gives the controller-state rate for the applied torque (anti-windup sees it).
    """
    n, nz = X0.shape[0], Z0.shape[1]
    right, left = refs

    def rate(Y: FloatArray, stage: tuple[int, ReferenceSamples]) -> tuple[FloatArray, FloatArray, FloatArray]:
        j, ref = stage
        X, Z = Y[:, :5], Y[:, 5:]
        cmd, zdot = law(ref, j, X, Z)
        tau = saturate(cmd, torque_limit, mode)
        return np.concatenate([model.dynamics(X, tau, p), zdot(tau)], axis=1), cmd, tau

    Y = np.concatenate([X0, Z0], axis=1)
    hist = np.empty((n_steps + 1, n, 5 + nz))
    cmds = np.empty((n_steps + 1, n, 2))
    taus = np.empty((n_steps + 1, n, 2))
    for k in range(n_steps + 1):
        hist[k] = Y
        if k == n_steps:
            _, cmds[k], taus[k] = rate(Y, (2 * k, right))
            break
        Y, (_, cmds[k], taus[k]) = rk4_stages(rate, Y, h, (2 * k, right), (2 * k + 1, right), (2 * k + 2, left))
        if not np.all(np.isfinite(Y)):
            raise FloatingPointError(f"simulation diverged at t = {(k + 1) * h:.4g} s")
    return hist, cmds, taus


def _setup(trajs: Trajectories, params: ParamsLike | None, dt: float, t_end: float | None, x0: npt.ArrayLike | None,
           torque_limit: float | None, mode: str = "clip"
           ) -> tuple[list[FlatTrajectory], int, FloatArray, int, float, FloatArray,
                      tuple[ReferenceSamples, ReferenceSamples], FloatArray]:
    trajs = _trajectories(trajs)
    n = len(trajs)
    p = _params(params, n)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite positive number, got {dt!r}")
    t_end = max(t.duration for t in trajs) if t_end is None else float(t_end)
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be a finite positive number, got {t_end!r}")
    if torque_limit is not None and not (np.isfinite(torque_limit) and torque_limit > 0):
        raise ValueError(f"torque_limit must be a finite positive number or None, got {torque_limit!r}")
    if mode not in SATURATION_MODES:
        raise ValueError(f"saturation must be one of {SATURATION_MODES}, got {mode!r}")
    n_steps = max(1, int(np.ceil(t_end / dt - 1e-9)))
    h = t_end / n_steps
    half = np.linspace(0.0, t_end, 2 * n_steps + 1)
    ref = (sample_references(trajs, half, p, "right"), sample_references(trajs, half, p, "left"))
    X0: FloatArray | None
    if x0 is None:
        X0 = ref[0].state[0].copy()
    else:
        X0 = np.array(x0, dtype=float).reshape(n, 5) if np.size(x0) == 5 * n else None
        if X0 is None or not np.all(np.isfinite(X0)):
            raise ValueError(f"x0: expected finite initial states of shape ({n}, 5)")
    return trajs, n, p, n_steps, h, half, ref, X0


def _run(name: str, hist: FloatArray, cmds: FloatArray, taus: FloatArray, half: FloatArray,
         refs: tuple[ReferenceSamples, ReferenceSamples], torque_limit: float | None) -> TorqueRun:
    time = half[::2]
    ref = refs[0]
    sat = np.zeros(cmds.shape[:2], dtype=bool) if torque_limit is None else np.any(
        np.abs(cmds) > torque_limit * (1 + 1e-12), axis=-1)
    return TorqueRun(name, time, hist[..., :5], hist[..., 5:], taus, cmds, ref.state[::2], ref.flat[::2], sat,
                     torque_limit)


def simulate(
    trajs: Trajectories,
    params: RobotParams | npt.ArrayLike | None = None,
    *,
    poles: npt.ArrayLike = (-2.0, -2.5, -3.0),
    dt: float = 0.01,
    t_end: float | None = None,
    x0: npt.ArrayLike | None = None,
    a0: npt.ArrayLike | None = None,
    epsilon: float = 0.01,
    torque_limit: float | None = None,
    saturation: str = "clip",
    anti_windup: float = 0.05,
) -> TorqueRun:
    """Closed loop of the torque-level flatness law on the torque plant (classical RK4).

    Parameters
    ----------
    trajs : FlatTrajectory or sequence
        One reference per robot (after its end the reference rests at its goal).
    params : RobotParams, array (5,) or (n, 5), optional
        Plant and controller parameters (default Table 3).
    poles : array_like, shape (3,) or (2, 3)
        Error-dynamics poles (see :func:`gains_from_poles`).
    dt : float
        RK4 step (the controller is evaluated at every stage: continuous-time control).
    t_end : float, optional
        Horizon; default the longest trajectory's duration.
    x0 : array_like, shape (n, 5), optional
        Initial plant states; default exactly the references' initial states.
    a0 : array_like, shape (n,), optional
        Initial extension state; default the references' initial ``v_dot``.
    epsilon : float
        Rest regularisation speed, m/s (>= 0).
    torque_limit : float, optional
        Per-wheel saturation ``|tau| <= torque_limit`` (N m).
    saturation : {"clip", "scale"}
        How commanded torques are brought within the limit (see :func:`saturate`).
    anti_windup : float
        Back-calculation time constant (s) of the extension state under saturation.
    """
    if not (np.isfinite(epsilon) and epsilon >= 0):
        raise ValueError(f"epsilon must be a finite number >= 0, got {epsilon!r}")
    if not (np.isfinite(anti_windup) and anti_windup > 0):
        raise ValueError(f"anti_windup must be a finite positive number, got {anti_windup!r}")
    gains = gains_from_poles(poles)
    trajs, n, p, n_steps, h, half, ref, X0 = _setup(trajs, params, dt, t_end, x0, torque_limit, saturation)
    if a0 is None:
        A0 = ref[0].rates[0, :, 0].copy()
    else:
        A0 = np.broadcast_to(np.asarray(a0, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(A0)):
            raise ValueError(f"a0: expected finite initial accelerations of shape ({n},)")

    def law(r: ReferenceSamples, j: int, X: FloatArray, Z: FloatArray) -> tuple[FloatArray, ZRate]:
        a = Z[:, 0]
        cmd, a_dot = torque_law(X, a, r.flat[j], r.rates[j, :, 1], gains, epsilon, p)

        def zdot(tau: FloatArray) -> FloatArray:
            if torque_limit is None:
                return a_dot[:, None]
            v_dot = model.dynamics(X, tau, p)[:, 3]
            return (a_dot + (v_dot - a) / anti_windup)[:, None]

        return cmd, zdot

    hist, cmds, taus = _integrate(law, ref, X0, A0[:, None], p, n_steps, h, torque_limit, saturation)
    return _run("torque_flatness", hist, cmds, taus, half, ref, torque_limit)


def simulate_cascade(
    trajs: Trajectories,
    params: RobotParams | npt.ArrayLike | None = None,
    *,
    gains: Sequence[float] = THESIS_GAINS,
    k_omega: float = 20.0,
    dt: float = 0.01,
    t_end: float | None = None,
    x0: npt.ArrayLike | None = None,
    epsilon: float = 0.01,
    torque_limit: float | None = None,
    saturation: str = "clip",
) -> TorqueRun:
    """The dissertation's kinematic flatness design driving the torque plant (see :func:`cascade_law`).

    ``gains`` ``[rho0_x, rho1_x, rho0_y, rho1_y]`` (default section 4.4); ``k_omega`` the
    inner yaw-rate loop gain, 1/s. Other arguments as :func:`simulate`.
    """
    if len(gains) != 4:
        raise ValueError(f"gains: expected [rho0_x, rho1_x, rho0_y, rho1_y], got {gains!r}")
    if not (np.isfinite(k_omega) and k_omega > 0):
        raise ValueError(f"k_omega must be a finite positive number, got {k_omega!r}")
    if not (np.isfinite(epsilon) and epsilon > 0):
        raise ValueError(f"epsilon must be a finite positive number, got {epsilon!r}")
    trajs, n, p, n_steps, h, half, ref, X0 = _setup(trajs, params, dt, t_end, x0, torque_limit, saturation)
    empty = np.zeros((n, 0))

    def law(r: ReferenceSamples, j: int, X: FloatArray, Z: FloatArray) -> tuple[FloatArray, ZRate]:
        cmd = cascade_law(X, r.flat[j], gains, epsilon, k_omega, p)
        return cmd, lambda tau: empty

    hist, cmds, taus = _integrate(law, ref, X0, empty, p, n_steps, h, torque_limit, saturation)
    return _run("kinematic_cascade", hist, cmds, taus, half, ref, torque_limit)
