"""The runtime for any model (issue 16, item 3): model-aware planning, limits, time scaling, tracking.

The machinery (:mod:`flatsim.planning.models`, :mod:`flatsim.sim.mixed`) only sees the
``Model`` interface, so it is held here against a kinematic car written out by hand below
(an independent implementation of the bicycle: the flatness formulas are derived in its
docstrings, not generated), with facts that do not come from the code: the rest poses of
the plan, the exact minimum durations of a straight rest-to-rest move (``max sigma' = 15/8``,
``max sigma'' = 10/sqrt 3`` of the quintic time law), the Hermite path's curvature at its
ends, and the analytic solution of the linear error dynamics the poles define.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from scipy.linalg import expm

from flatsim.planning.models import (
    check_model_limits,
    min_duration_model,
    model_states,
    plan_rest_to_rest,
)
from flatsim.sim.mixed import gains_from_poles, track, tracking_inputs


@dataclass(frozen=True)
class HandCar:
    """Kinematic bicycle with the rear-axle midpoint as flat output, extended by ``a = v'``.

    State ``[x, y, theta, v, a, delta]``, inputs ``[j, delta_dot]`` (``j = a'``), so both flat
    coordinates have relative degree 3. With ``h = (cos theta, sin theta)``, ``n`` its normal,
    ``k = tan(delta) / L``: ``F' = v h``, ``F'' = a h + v^2 k n``, ``F''' = (j - v^3 k^2) h
    + (3 v a k + v^2 delta_dot / (L cos^2 delta)) n``.
    """

    name: str = "hand_car"
    L: float = 0.5
    state_names: tuple[str, ...] = ("x", "y", "theta", "v", "a", "delta")
    input_names: tuple[str, ...] = ("j", "delta_dot")
    flat_order: int = 3
    relative_degree: int = 3
    limits: dict[str, float] = field(default_factory=lambda: {"delta": 0.7})
    param_names: tuple[str, ...] = ("L",)
    default_params: dict[str, float] = field(default_factory=lambda: {"L": 0.5})

    def casadi_functions(self):
        """``flat_to_state`` and ``flat_to_input`` as CasADi Functions (the formulas of the NumPy maps)."""
        import casadi as ca

        jet, p = ca.SX.sym("flat", 4, 2), ca.SX.sym("params", 1)
        f1, f2, f3 = jet[1, :], jet[2, :], jet[3, :]
        v = ca.sqrt(f1[0] ** 2 + f1[1] ** 2)
        c12, c13 = f1[0] * f2[1] - f1[1] * f2[0], f1[0] * f3[1] - f1[1] * f3[0]
        d12 = f1[0] * f2[0] + f1[1] * f2[1]
        kappa, kappa_dot = c12 / v**3, c13 / v**3 - 3 * c12 * d12 / v**5
        state = ca.vertcat(jet[0, 0], jet[0, 1], ca.atan2(f1[1], f1[0]), v, d12 / v, ca.atan(p[0] * kappa))
        jerk = (f2[0] ** 2 + f2[1] ** 2 + f1[0] * f3[0] + f1[1] * f3[1]) / v - d12**2 / v**3
        inputs = ca.vertcat(jerk, p[0] * kappa_dot / (1 + (p[0] * kappa) ** 2))
        x, u, w = ca.SX.sym("state", 6), ca.SX.sym("inputs", 2), ca.SX.sym("w", 2)
        th, sp, a, d = x[2], x[3], x[4], x[5]
        k = ca.tan(d) / p[0]
        h, n = ca.vertcat(ca.cos(th), ca.sin(th)), ca.vertcat(-ca.sin(th), ca.cos(th))
        jet_x = ca.horzcat(x[:2], sp * h, a * h + sp**2 * k * n).T
        rates = ca.vertcat(sp * ca.cos(th), sp * ca.sin(th), sp * k, a, u[0], u[1])
        dec = ca.vertcat(ca.dot(h, w) + sp**3 * k**2, (ca.dot(n, w) - 3 * sp * a * k) * p[0] * ca.cos(d) ** 2 / sp**2)
        fns = [("flat_to_state", [jet, p], state), ("flat_to_input", [jet, p], inputs),
               ("dynamics", [x, u, p], rates), ("state_to_jet", [x, p], jet_x), ("decouple", [x, w, p], dec)]
        return {f"hand_car_{name}": ca.Function(f"hand_car_{name}", args, [out]) for name, args, out in fns}

    def dynamics(self, s, u, params=None):
        s, u = np.asarray(s, float), np.asarray(u, float)
        th, v, a, d = s[..., 2], s[..., 3], s[..., 4], s[..., 5]
        return np.stack([v * np.cos(th), v * np.sin(th), v * np.tan(d) / self.L, a, u[..., 0], u[..., 1]], -1)

    def _geometry(self, jet):
        f1, f2, f3 = jet[..., 1, :], jet[..., 2, :], jet[..., 3, :]
        v = np.linalg.norm(f1, axis=-1)
        cross12 = f1[..., 0] * f2[..., 1] - f1[..., 1] * f2[..., 0]
        cross13 = f1[..., 0] * f3[..., 1] - f1[..., 1] * f3[..., 0]
        dot12 = np.sum(f1 * f2, -1)
        kappa = cross12 / v**3
        kappa_dot = cross13 / v**3 - 3 * cross12 * dot12 / v**5
        return v, dot12, kappa, kappa_dot, f2, f3, f1

    def flat_to_state(self, jet, params=None):
        jet = np.asarray(jet, float)
        v, dot12, kappa, _, _, _, f1 = self._geometry(jet)
        th = np.arctan2(f1[..., 1], f1[..., 0])
        return np.stack([jet[..., 0, 0], jet[..., 0, 1], th, v, dot12 / v, np.arctan(self.L * kappa)], -1)

    def flat_to_input(self, jet, params=None):
        jet = np.asarray(jet, float)
        v, dot12, kappa, kappa_dot, f2, f3, f1 = self._geometry(jet)
        j = (np.sum(f2 * f2, -1) + np.sum(f1 * f3, -1)) / v - dot12**2 / v**3
        return np.stack([j, self.L * kappa_dot / (1 + (self.L * kappa) ** 2)], -1)

    def state_to_flat(self, s, params=None):
        return np.asarray(s, float)[..., :2]

    def limit_values(self, jet, params=None):
        return {"delta": np.abs(self.flat_to_state(jet)[..., 5])}

    def state_to_jet(self, s, params=None):
        s = np.asarray(s, float)
        th, v, a, d = s[..., 2], s[..., 3], s[..., 4], s[..., 5]
        h = np.stack([np.cos(th), np.sin(th)], -1)
        n = np.stack([-np.sin(th), np.cos(th)], -1)
        k = (np.tan(d) / self.L)[..., None]
        return np.stack([s[..., :2], v[..., None] * h, a[..., None] * h + (v**2)[..., None] * k * n], -2)

    def decouple(self, s, w, params=None):
        s, w = np.asarray(s, float), np.asarray(w, float)
        th, v, a, d = s[..., 2], s[..., 3], s[..., 4], s[..., 5]
        h_w = np.cos(th) * w[..., 0] + np.sin(th) * w[..., 1]
        n_w = -np.sin(th) * w[..., 0] + np.cos(th) * w[..., 1]
        k = np.tan(d) / self.L
        return np.stack([h_w + v**3 * k**2, (n_w - 3 * v * a * k) * self.L * np.cos(d) ** 2 / v**2], -1)


CAR = HandCar()


def test_hand_car_parametrisation_is_consistent() -> None:
    """The hand model's own identities (so the facts below test the runtime, not a typo):
    flat -> state -> jet reproduces F, F', F'' and the flat inputs realise F''' = decouple^-1."""
    rng = np.random.default_rng(3)
    jet = rng.uniform(-1, 1, (50, 4, 2))
    jet[:, 1] += np.array([1.5, 0.0])
    state = CAR.flat_to_state(jet)
    assert np.allclose(CAR.state_to_jet(state), jet[:, :3], atol=1e-12)
    assert np.allclose(CAR.decouple(state, jet[:, 3]), CAR.flat_to_input(jet), atol=1e-10)


def test_rest_to_rest_car_plan_starts_and_ends_at_rest_with_the_headings() -> None:
    start, goal, T = (0.0, 0.0, 0.0), (2.0, 1.0, math.pi / 2), 10.0
    traj = plan_rest_to_rest(CAR, start, goal, T)
    state, inputs = model_states(CAR, traj, [0.0, T])
    assert state[:, :2] == pytest.approx(np.array([start[:2], goal[:2]]), abs=1e-12)
    assert state[:, 2] == pytest.approx([0.0, math.pi / 2], abs=1e-9)
    assert state[:, 3] == pytest.approx([0.0, 0.0], abs=1e-9)  # v
    assert state[:, 4] == pytest.approx([0.0, 0.0], abs=1e-9)  # a
    # steering at rest = atan(L kappa) of the Hermite path p(sigma) at its ends, from its definition:
    # p'(0) = m0, p''(0) = 2 (3 d - 2 m0 - m1); p'(1) = m1, p''(1) = 2 (-3 d + m0 + 2 m1), |m| = |d|
    d = np.array(goal[:2]) - np.array(start[:2])
    m0, m1 = np.linalg.norm(d) * np.array([1.0, 0.0]), np.linalg.norm(d) * np.array([0.0, 1.0])
    ends = [(m0, 2 * (3 * d - 2 * m0 - m1)), (m1, 2 * (-3 * d + m0 + 2 * m1))]
    kappa = [(p1[0] * p2[1] - p1[1] * p2[0]) / np.linalg.norm(p1) ** 3 for p1, p2 in ends]
    assert state[:, 5] == pytest.approx(np.arctan(CAR.L * np.array(kappa)), abs=1e-7)
    # jerk at rest: j = v'' = |p'| sigma''' / T^3, sigma'''(0) = sigma'''(1) = 60; delta_dot = 0 (a factor sigma')
    assert inputs[:, 0] == pytest.approx(np.linalg.norm(d) * 60 / T**3, rel=1e-7)
    assert inputs[:, 1] == pytest.approx([0.0, 0.0], abs=1e-7)
    mid = model_states(CAR, traj, [T / 2])[0][0]
    assert mid[3] > 0


def test_min_duration_meets_the_binding_limit_exactly() -> None:
    """A straight move of length 2 (headings along it) is F = p0 + d sigma(t / T): v peaks at
    2 * 15/8 / T and a at 2 * (10 / sqrt 3) / T^2 (the quintic time law's maxima)."""
    traj = plan_rest_to_rest(CAR, (0, 0, 0), (2, 0, 0), 1.0)
    assert min_duration_model(CAR, traj, limits={"v": 0.3}) == pytest.approx(2 * 15 / 8 / 0.3, rel=1e-9)
    T_a = math.sqrt(2 * 10 / math.sqrt(3) / 0.05)
    assert min_duration_model(CAR, traj, limits={"a": 0.05}) == pytest.approx(T_a, rel=1e-9)
    T = min_duration_model(CAR, traj, limits={"v": 0.3, "a": 0.05})
    assert T == pytest.approx(max(12.5, T_a), rel=1e-9)
    report = check_model_limits(CAR, traj.scaled(T), limits={"v": 0.3, "a": 0.05})
    assert report.peaks["a"].value == pytest.approx(0.05, rel=1e-9) and report.peaks["v"].value < 0.3
    assert report.ok
    shorter = check_model_limits(CAR, traj.scaled(0.99 * T), limits={"v": 0.3, "a": 0.05})
    assert not shorter.ok


def test_a_violated_geometric_limit_is_not_a_duration_s_to_fix() -> None:
    traj = plan_rest_to_rest(CAR, (0, 0, 0), (1, 1, math.pi / 2), 5.0)
    # steering at the start: atan(L kappa), kappa = |m0 x p''(0)| / |m0|^3 with m0 = sqrt 2 (1, 0) and
    # p''(0) = 2 (3 (1, 1) - 2 m0 - sqrt 2 (0, 1)) (the Hermite path of the plan)
    m0 = math.sqrt(2) * np.array([1.0, 0.0])
    p2 = 2 * (3 * np.array([1.0, 1.0]) - 2 * m0 - math.sqrt(2) * np.array([0.0, 1.0]))
    delta0 = math.atan(CAR.L * (m0[0] * p2[1]) / math.sqrt(2) ** 3)
    peak = check_model_limits(CAR, traj).peaks["delta"]
    assert peak.limit == 0.7 and peak.value == pytest.approx(delta0, rel=1e-6) and peak.time < 1e-3
    with pytest.raises(ValueError, match=r"limits\.delta: .* whatever the duration"):
        min_duration_model(CAR, traj, limits={"v": 0.3, "delta": 0.6})
    assert min_duration_model(CAR, traj, limits={"v": 0.3, "delta": 0.7}) > 0
    with pytest.raises(ValueError, match=r"limits\.wheel: unknown limit"):
        check_model_limits(CAR, traj, limits={"wheel": 1.0})


def test_gains_from_poles() -> None:
    assert gains_from_poles([-2, -3]) == pytest.approx([6, 5])  # rho0, rho1 of eqs 51-52
    assert gains_from_poles([-1, -2, -3]) == pytest.approx([6, 11, 6])
    with pytest.raises(ValueError, match="poles"):
        gains_from_poles([-1, 0.5])


def test_tracking_started_off_the_reference_decays_at_the_poles() -> None:
    """Reference F = (0.5 t, 0.1 sin(0.4 t)); the car starts 10 cm aside, 5 deg off, with a
    speed error. With exact decoupling each coordinate's error solves e''' + 6 e'' + 11 e' + 6 e = 0
    (poles -1, -2, -3): compared to the matrix-exponential solution from the initial error."""
    def ref(t: float) -> np.ndarray:
        return np.array([[0.5 * t, 0.1 * math.sin(0.4 * t)], [0.5, 0.04 * math.cos(0.4 * t)],
                         [0.0, -0.016 * math.sin(0.4 * t)], [0.0, -0.0064 * math.cos(0.4 * t)]])

    x0 = [0.0, -0.1, math.radians(5), 0.45, 0.0, 0.0]
    run = track(CAR, ref, x0, (-1, -2, -3), duration=8.0, dt=0.005)
    companion = np.array([[0, 1, 0], [0, 0, 1], [-6, -11, -6]], dtype=float)
    for i in range(2):
        e0 = run.error[0, :, i]
        want = np.array([expm(companion * t) @ e0 for t in run.time])[:, 0]
        assert np.max(np.abs(run.error[:, 0, i] - want)) < 1e-7
    assert abs(run.error[0, 0, 1]) == pytest.approx(0.04 * 0 + 0.1, abs=1e-12)
    assert np.max(np.abs(run.error[-1, 0])) < 0.1 * math.exp(-8) * 20  # slowest pole: e^-t


def test_tracking_inputs_shapes_and_errors() -> None:
    state = np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
    ref = np.zeros((1, 4, 2))
    ref[:, 1, 0] = 1.0
    assert tracking_inputs(CAR, state, ref, np.ones(6)) == pytest.approx(np.zeros((1, 2)), abs=1e-15)
    with pytest.raises(ValueError, match="ref: expected shape"):
        tracking_inputs(CAR, state, ref[:, :3], np.ones(6))
    with pytest.raises(ValueError, match="gains: expected shape"):
        tracking_inputs(CAR, state, ref, np.ones(5))


def test_python_control_plans_on_any_model() -> None:
    """python-control's own point_to_point on the hand car's FlatSystem reaches the boundary
    states it was given (moving at 0.5 m/s, away from rest) and its plan obeys the car's dynamics."""
    from control import flatsys

    from flatsim.interop import model_flatsys

    sys = model_flatsys(CAR)
    x0 = np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    xf = np.array([3.0, 1.0, 0.2, 0.5, 0.0, 0.1])
    flag = sys.forward(xf, np.array([0.0, 0.0]))
    state, inputs = sys.reverse(flag)
    assert state == pytest.approx(xf, abs=1e-12) and inputs == pytest.approx([0.0, 0.0], abs=1e-12)
    plan = flatsys.point_to_point(sys, 6.0, x0, np.zeros(2), xf, np.zeros(2), basis=flatsys.PolyFamily(10))
    t = np.linspace(0, 6.0, 301)
    x, u = plan.eval(t)
    assert x[:, 0] == pytest.approx(x0, abs=1e-8) and x[:, -1] == pytest.approx(xf, abs=1e-8)
    rate = np.gradient(x, t, axis=1)
    want = CAR.dynamics(x.T, u.T).T
    assert np.max(np.abs(rate[:, 5:-5] - want[:, 5:-5])) < 1e-3  # finite differences of 0.02 s


def test_optimal_plan_of_any_model_meets_its_limits_and_the_rest_poses() -> None:
    """A jerk-optimal car move of 3.16 m in 10 s peaks near 1.875 * 3.16 / 10 = 0.59 m/s unconstrained,
    so a 0.45 m/s bound is active: the optimal plan peaks just below it, starting and ending at rest
    with the requested headings."""
    from flatsim.planning.optimal_models import plan_model

    traj = plan_model(CAR, (0, 0, 0), (3, 1, 0), 10.0, limits={"v": 0.45})
    state, _ = model_states(CAR, traj, [0.0, 10.0])
    assert state[:, :3] == pytest.approx(np.array([[0, 0, 0], [3, 1, 0]]), abs=1e-9)
    assert state[:, 3] == pytest.approx([0, 0], abs=1e-9)
    report = check_model_limits(CAR, traj, limits={"v": 0.45})
    assert 0.44 < report.peaks["v"].value <= 0.45 and report.ok


def test_generic_export_compiles_and_matches_the_python_maps(tmp_path) -> None:
    """export-c's path for any model: the hand car's maps and its tracking controller, compiled
    with the system compiler, against its NumPy maps and :func:`tracking_inputs` to 1e-12."""
    import subprocess

    import casadi as ca

    from flatsim.export_c import export_model

    written = export_model(CAR, tmp_path / "c")
    assert sorted(p.name for p in written) == ["README.md", "example.c", "hand_car.c", "hand_car.h"]
    lib = tmp_path / "libhand_car.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", str(tmp_path / "c" / "hand_car.c"), "-o", str(lib), "-lm"],
                   check=True, timeout=300)
    rng = np.random.default_rng(7)
    n = 30
    jet = rng.uniform(-1, 1, (n, 4, 2))
    jet[:, 1] += np.array([1.5, 0.0])
    state = CAR.flat_to_state(jet)
    w = rng.uniform(-1, 1, (n, 2))
    ref = rng.uniform(-1, 1, (n, 4, 2))
    gains = rng.uniform(0.5, 10, (n, 6))
    L = np.array([CAR.L])
    u = rng.uniform(-1, 1, (n, 2))
    want = {"hand_car_flat_to_state": (CAR.flat_to_state(jet), lambda k: (jet[k], L)),
            "hand_car_flat_to_input": (CAR.flat_to_input(jet), lambda k: (jet[k], L)),
            "hand_car_dynamics": (CAR.dynamics(state, u), lambda k: (state[k], u[k], L)),
            "hand_car_state_to_jet": (CAR.state_to_jet(state), lambda k: (state[k], L)),
            "hand_car_decouple": (CAR.decouple(state, w), lambda k: (state[k], w[k], L)),
            "hand_car_tracking": (tracking_inputs(CAR, state, ref, gains), lambda k: (state[k], ref[k], gains[k], L))}
    for name, (values, args) in want.items():
        f = ca.external(name, str(lib))
        for k in range(n):
            got = np.asarray(f(*args(k))).reshape(values[k].shape)
            assert np.max(np.abs(got - values[k])) <= 1e-12 * max(1.0, float(np.max(np.abs(values[k])))), name
    done = subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", str(tmp_path / "c" / "example.c"),
                           str(tmp_path / "c" / "hand_car.c"), "-o", str(tmp_path / "ex"), "-lm"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out = subprocess.run([str(tmp_path / "ex")], capture_output=True, text=True, timeout=60, check=True).stdout
    # the example: at the origin heading x at v = 0.5, reference 5 cm ahead, 2 cm aside, F_ref' = (0.5, 0),
    # F_ref'' = (0, 0.05), F_ref^(3) = 0; gains of (s+2)(s+3)(s+4) = s^3 + 9 s^2 + 26 s + 24 per axis:
    # w = (24 * 0.05, 24 * 0.02 + 9 * 0.05) = (1.2, 0.93); j = w_x, delta_dot = w_y L / v^2 (delta = a = 0)
    j, delta_dot = (float(v) for v in out.split())
    assert j == pytest.approx(1.2, rel=1e-14)
    assert delta_dot == pytest.approx((24 * 0.02 + 9 * 0.05) * CAR.L / 0.25, rel=1e-14)


@pytest.mark.parametrize("name", ["car", "trailer"])
def test_generated_models_plan_rest_to_rest_with_their_limits(name: str) -> None:
    """The generated car and trailer (flatsim.models): the plan of (0, 0, 0) -> (2, 1, pi/2) in
    10 s starts and ends at rest (speed and inputs 0) with the requested headings of the body
    carrying the flat output; a straight 2 m move under a 0.3 m/s speed bound takes exactly
    2 * 15/8 / 0.3 = 12.5 s; a geometric bound (steering, jack-knife) is no duration's to fix."""
    from flatsim import models

    m = models.get(name)
    traj = plan_rest_to_rest(name, (0, 0, 0), (2, 1, math.pi / 2), 10.0)
    state, inputs = model_states(m, traj, [0.0, 10.0])
    assert state[:, :3] == pytest.approx(np.array([[0, 0, 0], [2, 1, math.pi / 2]]), abs=1e-9)
    assert inputs == pytest.approx(np.zeros((2, 2)), abs=1e-7)
    if name == "car":
        assert state[:, 3] == pytest.approx([0, 0], abs=1e-9)
        # steering at the start: atan(L kappa), kappa = m0 x p''(0) / |m0|^3 of the Hermite path (see above)
        d, m0, m1 = np.array([2.0, 1.0]), math.sqrt(5) * np.array([1.0, 0.0]), math.sqrt(5) * np.array([0.0, 1.0])
        p2 = 2 * (3 * d - 2 * m0 - m1)
        assert state[0, 4] == pytest.approx(math.atan(m.default_params["L"] * m0[0] * p2[1] / math.sqrt(5) ** 3),
                                            abs=1e-7)
    speed = "v"  # the car's state v; the trailer's input v (the tractor's speed)
    straight = plan_rest_to_rest(m, (0, 0, 0), (2, 0, 0), 1.0)
    assert min_duration_model(m, straight, limits={speed: 0.3}) == pytest.approx(12.5, rel=1e-9)
    geometric = next(iter(m.limits))
    peak = check_model_limits(m, traj).peaks[geometric]
    assert peak.limit == m.limits[geometric] and peak.value > 0
    with pytest.raises(ValueError, match=rf"limits\.{geometric}: .* whatever the duration"):
        min_duration_model(m, traj, limits={speed: 0.3, geometric: 0.5 * peak.value})


@pytest.mark.parametrize("name", ["car", "trailer", "diffdrive"])
def test_generated_models_track_with_the_error_of_their_poles(name: str) -> None:
    """Started off the reference (5 cm aside, 0.05 m/s slow, a lateral velocity error), the
    flat-output error of each generated model under the decoupling controller is the
    matrix-exponential solution of the linear dynamics its poles define."""
    from flatsim import models

    m = models.get(name)
    r = m.relative_degree

    def ref(t: float) -> np.ndarray:
        return np.array([[0.5 * t, 0.1 * math.sin(0.4 * t)], [0.5, 0.04 * math.cos(0.4 * t)],
                         [0.0, -0.016 * math.sin(0.4 * t)], [0.0, -0.0064 * math.cos(0.4 * t)]])

    start = ref(0.0)[:r] + np.array([[0.0, -0.05], [-0.05, 0.02], [0.0, 0.0]])[:r]
    poles = (-1.0, -2.0, -3.0)[:r]
    run = track(m, ref, m.flat_to_tracking_state(start), poles, duration=6.0, dt=0.005)
    coeffs = gains_from_poles(poles)
    companion = np.eye(r, k=1)
    companion[-1] = -coeffs
    for i in range(2):
        e0 = run.error[0, :, i]
        assert np.max(np.abs(e0)) > 0.01
        want = np.array([expm(companion * t) @ e0 for t in run.time])[:, 0]
        assert np.max(np.abs(run.error[:, 0, i] - want)) < 1e-7


@pytest.mark.parametrize("name", ["car", "trailer", "diffdrive"])
def test_python_control_plans_on_the_generated_models(name: str) -> None:
    """python-control's point_to_point on each generated model's FlatSystem (its tracking state)
    reaches the boundary states it was given, and the plan obeys the model's tracking dynamics."""
    from control import flatsys

    from flatsim import models
    from flatsim.interop import model_flatsys

    m = models.get(name)
    sys = model_flatsys(m)
    r = m.relative_degree
    x0 = m.flat_to_tracking_state(np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.0]])[:r])
    xf = m.flat_to_tracking_state(np.array([[3.0, 1.0], [0.45, 0.1], [0.0, 0.02]])[:r])
    flag = sys.forward(xf, np.array([0.1, -0.2]))
    back, u = sys.reverse(flag)
    assert back == pytest.approx(xf, abs=1e-12) and u == pytest.approx([0.1, -0.2], abs=1e-12)
    plan = flatsys.point_to_point(sys, 6.0, x0, np.zeros(2), xf, np.zeros(2), basis=flatsys.PolyFamily(2 * r + 4))
    t = np.linspace(0, 6.0, 601)
    x, u = plan.eval(t)
    assert x[:, 0] == pytest.approx(x0, abs=1e-8) and x[:, -1] == pytest.approx(xf, abs=1e-8)
    rate = np.gradient(x, t, axis=1)
    want = np.array([m.tracking_dynamics(x[:, k], u[:, k]) for k in range(len(t))]).T
    assert np.max(np.abs(rate[:, 5:-5] - want[:, 5:-5])) < 1e-3


@pytest.mark.parametrize("name", ["car", "trailer", "diffdrive"])
def test_optimal_plans_of_the_generated_models(name: str) -> None:
    """The optimal planner on each generated model: rest and headings at both ends, every limit of
    the model met (its own steering/jack-knife bounds and a 0.45 m/s speed bound); for the
    differential drive, which has no other bound, the speed bound is active (the unconstrained
    jerk optimum peaks near 1.875 * 3.16 / 10 = 0.59 m/s)."""
    from flatsim import models
    from flatsim.planning.optimal_models import plan_model

    m = models.get(name)
    traj = plan_model(name, (0, 0, 0), (3, 1, 0), 10.0, limits={"v": 0.45})
    state, _ = model_states(m, traj, [0.0, 10.0])
    assert state[:, :3] == pytest.approx(np.array([[0, 0, 0], [3, 1, 0]]), abs=1e-9)
    report = check_model_limits(m, traj, limits={"v": 0.45})
    assert report.ok and report.peaks["v"].value <= 0.45
    if name == "diffdrive":
        assert report.peaks["v"].value > 0.44
