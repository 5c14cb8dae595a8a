"""Heading-aware rest-to-rest planning: a cubic Hermite path along the headings, quintic time law.

The dissertation's eq 47 plan between two rest poses is a straight line, so the heading at
rest is the line's direction, not Table 4's. :func:`rest_to_rest` meets the requested
headings exactly, and :func:`chain` joins such segments (e.g. forward then reverse for a
parallel-parking move).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.polynomial import polynomial as P
from numpy.typing import ArrayLike

from flatsim.angles import wrap_angle
from flatsim.model import ParamsLike
from flatsim.planning._common import FloatArray, as_pose, check_duration, to_time
from flatsim.planning.limits import LimitsLike, min_duration
from flatsim.planning.trajectory import FlatTrajectory, taylor_shift

#: a rest-to-rest path whose tangent shrinks below this fraction of the chord is refused as a
#: (near-)cusp: the robot would all but stop and swing its heading by ~pi there, a turn on
#: the spot in disguise (curvature ~ 1/(CUSP_TOL^2 L)). With 0.05 this happens only when
#: both headings are within ~10 degrees of the start-goal line and the turn reverses.
CUSP_TOL = 0.05

#: rest-to-rest time law sigma(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, lowest order first
TIME_LAW = np.array([0.0, 0.0, 0.0, 10.0, -15.0, 6.0])


def _hermite_path(p0: FloatArray, p1: FloatArray, th0: float, th1: float, m: float) -> FloatArray:
    """Cubic Hermite path ``p(sigma)`` (coefficients ``(4, 2)`` lowest first) with end
    tangents ``m (cos th, sin th)``."""
    m0 = m * np.array([np.cos(th0), np.sin(th0)])
    m1 = m * np.array([np.cos(th1), np.sin(th1)])
    return np.stack([p0, m0, 3 * (p1 - p0) - 2 * m0 - m1, 2 * (p0 - p1) + m0 + m1])


def _min_tangent(path: FloatArray) -> float:
    """``min |p'(sigma)|`` over ``[0, 1]`` for a cubic path (exact: roots of the quartic's derivative)."""
    d = P.polyder(path, axis=0)  # (3, 2)
    sq = np.convolve(d[:, 0], d[:, 0]) + np.convolve(d[:, 1], d[:, 1])  # |p'|^2, quartic
    dsq = P.polyder(sq)
    crit = P.polyroots(dsq) if np.any(dsq) else np.array([])
    cand = [0.0, 1.0] + [r.real for r in np.atleast_1d(crit) if abs(r.imag) < 1e-9 and 0 < r.real < 1]
    return float(np.sqrt(max(0.0, min(P.polyval(np.array(cand), sq)))))


def _arc_length(path: FloatArray) -> float:
    x, w = np.polynomial.legendre.leggauss(32)
    s = (x + 1) / 2
    d = P.polyval(s, P.polyder(path, axis=0)).T  # (32, 2)
    return float(np.sum(w / 2 * np.linalg.norm(d, axis=-1)))


def _compose(path: FloatArray, law: FloatArray) -> FloatArray:
    """Coefficients (lowest first, ``(deg+1, 2)``) of ``path(law(tau))``."""
    out = np.zeros(((len(path) - 1) * (len(law) - 1) + 1, 2))
    power = np.array([1.0])
    for k in range(len(path)):
        out[: len(power)] += power[:, None] * path[k][None, :]
        power = np.convolve(power, law)
    return out


def rest_to_rest(
    start: ArrayLike,
    goal: ArrayLike,
    duration: float | None,
    params: ParamsLike | None = None,
    *,
    limits: LimitsLike = None,
    direction: str = "auto",
    tangent_scale: float = 1.0,
) -> FlatTrajectory:
    """Rest-to-rest plan that starts and ends with exactly the requested headings.

    Construction: a cubic Hermite path ``p(sigma)``, ``sigma in [0, 1]``, from the start to
    the goal position whose end tangents are ``g L k (cos theta, sin theta)`` (``L`` the
    chord length, ``k = tangent_scale``, ``g = +1`` forward, ``-1`` reverse), traversed
    with the rest-to-rest time law ``sigma = 10 tau^3 - 15 tau^4 + 6 tau^5``,
    ``tau = t / T``. So ``F(t) = p(sigma(t / T))``, a single polynomial of degree 15.

    Why: the heading along the plan is the tangent direction of the path, which is
    independent of the time law; ``sigma' = sigma'' = 0`` at both ends gives
    ``F' = F'' = 0`` there (``v = 0`` and ``v_dot = 0``: Table 4's rest conditions) while
    ``F''' = p'(sigma) sigma''' / T^3`` is along the requested heading (times the gear),
    and it is that first non-vanishing derivative that fixes the heading at rest. Omega
    and both torques are also zero at both ends (they carry a factor ``sigma'`` or
    ``sigma''``), so the torques start and end continuously at zero. The quintic law is
    the lowest-degree polynomial with these end conditions.

    Direction: ``"forward"``, ``"reverse"`` or ``"auto"`` (the shorter cusp-free path of
    the two; forward on a tie). A path whose tangent vanishes inside ``(0, 1)`` would
    make the robot stop and flip its heading: such a path is refused. Pure rotations
    (same position, different heading) are refused because the flat output (the axle
    midpoint) does not move and so does not determine the heading; an identical start
    and goal gives a trajectory that stands still with that heading. A U-turn along the
    start-goal line (opposite headings within ~10 degrees of that line) has no single-gear
    path without such a (near-)cusp (see ``CUSP_TOL``) and is refused: chain two segments
    through an off-line pose (:func:`chain`).

    Parameters
    ----------
    start, goal : array_like, shape (3,)
        Poses ``(x, y, theta)``.
    duration : float or None
        ``T > 0``; ``None`` for the shortest duration meeting ``limits`` (needs limits).
    params : RobotParams, optional
        For ``duration=None``: the robot whose limits apply (default Table 3).
    limits : Limits or mapping, optional
        For ``duration=None`` (see :func:`flatsim.planning.min_duration`).
    direction : {"auto", "forward", "reverse"}
    tangent_scale : float
        End tangent magnitude as a multiple of the chord length (> 0).

    Raises
    ------
    ValueError
        For a bad pose or duration (also one outside the range float64 represents for a
        degree-15 polynomial, about ``1e-20 < T < 1e20`` s), a pure rotation, or a goal
        that no cusp-free path of the requested direction reaches with the requested headings.
    """
    p0, p1 = as_pose("start", start), as_pose("goal", goal)
    if duration is not None:
        duration = check_duration(duration)
    elif limits is None:
        raise ValueError("duration: None needs limits to compute the minimum duration")
    if direction not in ("auto", "forward", "reverse"):
        raise ValueError(f"direction must be 'auto', 'forward' or 'reverse', got {direction!r}")
    if isinstance(tangent_scale, bool) or not isinstance(tangent_scale, (int, float, np.floating, np.integer)) \
            or not (np.isfinite(tangent_scale) and tangent_scale > 0):
        raise ValueError(f"tangent_scale must be a finite positive number, got {tangent_scale!r}")
    chord = float(np.linalg.norm(p1[:2] - p0[:2]))
    size = max(1.0, float(np.max(np.abs(p0[:2]))), float(np.max(np.abs(p1[:2]))))
    if chord <= 1e-12 * size:
        if abs(float(wrap_angle(p1[2] - p0[2]))) > 1e-12:
            raise ValueError(
                "goal: pure rotation (same position as start, different heading) cannot be planned in flat "
                "outputs: the axle midpoint F stays put, so F does not determine the heading; plan a "
                "manoeuvre through other poses instead"
            )
        if duration is None:
            raise ValueError("duration: a trajectory that stands still has no minimum duration")
        coeffs = np.zeros((1, 2, 6))
        coeffs[0, :, 0] = p0[:2]
        return FlatTrajectory(np.array([0.0, duration]), coeffs, rest_heading=float(wrap_angle(p0[2])))
    gears = {"auto": (1, -1), "forward": (1,), "reverse": (-1,)}[direction]
    best: tuple[float, int, FloatArray] | None = None
    for g in gears:
        path = _hermite_path(p0[:2], p1[:2], p0[2], p1[2], g * tangent_scale * chord)
        if _min_tangent(path) <= CUSP_TOL * chord:
            continue
        length = _arc_length(path)
        if best is None or length < best[0] * (1 - 1e-9):
            best = (length, g, path)
    if best is None:
        if direction == "auto":
            raise ValueError(
                "goal: start and goal headings (nearly) reverse along the line joining them (a U-turn on "
                "a line); every single-gear path has a (near-)cusp, where the heading would swing by ~pi at "
                "almost zero speed: chain two rest_to_rest segments through an off-line pose"
            )
        raise ValueError(
            f"goal: the {direction} path to it with these headings has a (near-)cusp (the robot would all "
            f"but stop and flip its heading); use direction='auto' or the other direction, or chain two segments"
        )
    _, g, path = best
    c_tau = _compose(path, TIME_LAW)  # (16, 2), in tau = t / T
    # about the end: tau = 1 - u, sigma(1 - u) = 1 - sigma(u), so F = q(sigma(u)) with q(rho) = p(1 - rho)
    c_u = _compose(taylor_shift(path.T, 1.0).T * (-1.0) ** np.arange(4)[:, None], TIME_LAW)
    T = 1.0 if duration is None else duration
    traj = FlatTrajectory(np.array([0.0, T]), to_time(c_tau, T).T[None], np.array([float(g)]),
                          right_coeffs=to_time(c_u, T, sign=-1.0).T[None])
    if duration is None:
        traj = traj.scaled(min_duration(traj, params, limits))
    return traj


def chain(segments: Iterable[FlatTrajectory]) -> FlatTrajectory:
    """Concatenate trajectories end to start into one (e.g. forward then reverse).

    Each segment must start where the previous one ends and neither may stand still
    (a constant segment has no heading of its own). Rest-to-rest segments joined this
    way keep their headings at the joints; a gear change happens at rest.
    """
    segs = list(segments)
    if not segs or not all(isinstance(s, FlatTrajectory) for s in segs):
        raise ValueError("segments: expected a non-empty sequence of FlatTrajectory")
    deg = max(s.degree for s in segs)
    breaks, coeffs, gear = [0.0], [], []
    for i, s in enumerate(segs):
        if np.all(s.coeffs[..., 1:] == 0):
            raise ValueError(f"segments[{i}]: a segment that stands still cannot be chained")
        if i:
            end = segs[i - 1].eval([segs[i - 1].duration], 0)[0, 0]
            here = s.eval([0.0], 0)[0, 0]
            if np.linalg.norm(end - here) > 1e-9 * max(1.0, float(np.max(np.abs(end)))):
                raise ValueError(f"segments[{i}]: starts at {here}, not where segment {i - 1} ends ({end})")
        c = np.zeros((2, len(s.breaks) - 1, 2, deg + 1))
        c[0, ..., : s.degree + 1] = s.coeffs
        c[1, ..., : s.degree + 1] = s.right_coeffs
        coeffs.append(c)
        breaks.extend(breaks[-1] + s.breaks[1:])
        gear.append(s.gear)
    both = np.concatenate(coeffs, axis=1)
    return FlatTrajectory(np.array(breaks), both[0], np.concatenate(gear), right_coeffs=both[1])
