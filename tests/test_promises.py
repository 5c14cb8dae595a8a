"""One test per guarantee the README documents, each against a hand-computed value or an
analytic fact (issue 18), never against the code's own output.

Guarantees: the error summaries (min/max/rms/final, 2 % settling), bearings wrapped to
``(-pi, pi]`` (a follower at bearing pi measures 0, not 2 pi), atomic writes, RK4 of order 4,
seeded noise independent across blocks, robots and seeds with the stated variance, distinct
sweep seeds, no derivative kick at the PID start, float32 storage beyond 50 robots and a
non-finite run recorded as diverged in a sweep.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from flatsim import io, metrics, scenarios, simulate
from flatsim.angles import wrap_angle
from flatsim.integrate import rk4, rk4_step
from flatsim.scenarios import Perturbations
from flatsim.sim.exogenous import NOISE_BLOCK, Exogenous
from flatsim.sim.layout import EXO
from flatsim.sweep import expand, from_mapping, metric_rows, run_seed

# ---------------------------------------------------------------- summaries (metrics.json)

def test_summary_of_four_samples_by_hand() -> None:
    """e = [3, -1, 2, 0] at t = [0, .5, 1, 1.5]: min -1, max 3, rms sqrt(14/4), final 0;
    the 2 % band is 0.06, last sample outside it is index 2, so it settles at t = 1.5."""
    t = np.array([0.0, 0.5, 1.0, 1.5])
    e = np.array([3.0, -1.0, 2.0, 0.0])
    s = metrics.summary(t, e)
    assert s["min"] == -1.0
    assert s["max"] == 3.0
    assert s["rms"] == pytest.approx(math.sqrt(3.5), rel=1e-15)
    assert s["final"] == 0.0
    assert s["initial"] == 3.0
    assert s["settling_band"] == pytest.approx(0.06, rel=1e-15)
    assert s["settling_time"] == 1.5


def test_settling_with_a_floor_and_never_settled() -> None:
    t = np.array([0.0, 0.5, 1.0, 1.5])
    # floor 2.5 > 2 % of 3: only the first sample is outside, so it settles at t[1]
    assert metrics.summary(t, np.array([3.0, -1.0, 2.0, 0.0]), floor=2.5)["settling_time"] == 0.5
    # outside the band at the end: never settled
    assert metrics.settling_time(t, np.array([1.0, 0.0, 0.0, 0.5])) is None
    # never leaves the band: settled from the start
    assert metrics.settling_time(t, np.array([1.0, 1.0, -1.0, 1.0]), floor=1.0) == 0.0
    # the band scales with |initial| (2 % of |-50| = 1): 1.0 is inside, 1.01 outside
    assert metrics.settling_time(t, np.array([-50.0, 1.0, 1.0, 1.0])) == 0.5
    assert metrics.settling_time(t, np.array([-50.0, 1.0, 1.01, 1.0])) == 1.5


def test_torque_summary_by_hand() -> None:
    """Peak |torque| and time saturated: samples 1 and 2 at the limit, dt = 0.1 each."""
    t = np.array([0.0, 0.1, 0.2, 0.3])
    tq = np.array([[0.0, 0.001], [-0.01, 0.0], [0.004, 0.01], [0.002, 0.0]])
    s = metrics.torque_summary(t, tq, 0.01)
    assert s["max_abs"] == 0.01
    assert s["saturated_time"] == pytest.approx(0.2, rel=1e-12)
    assert metrics.torque_summary(t, tq, None)["saturated_time"] == 0.0


# ---------------------------------------------------------------- angles

@pytest.mark.parametrize(("a", "wrapped"), [
    (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi), (-3 * math.pi, math.pi),
    (2 * math.pi, 0.0), (7.0, 7.0 - 2 * math.pi), (-7.0, -7.0 + 2 * math.pi), (0.5, 0.5), (-0.5, -0.5),
])
def test_wrap_angle_by_hand(a: float, wrapped: float) -> None:
    assert float(wrap_angle(a)) == pytest.approx(wrapped, abs=1e-12)


def test_wrap_angle_edges_of_the_interval() -> None:
    """Just above pi the mod rounds to 2 pi: the result is pi, not -pi; angles already in
    (-pi, pi] come back bit for bit (1e-20 would become 0 through pi - (pi - a)); a float32
    or integer input gives float64, as documented."""
    above = np.nextafter(math.pi, 4.0)
    assert float(wrap_angle(above)) == math.pi
    assert float(wrap_angle(-math.pi)) == math.pi
    for a in (1e-20, -1e-20, 0.1, -3.0, math.pi, np.nextafter(-math.pi, 0.0)):
        assert float(wrap_angle(a)) == a
    assert wrap_angle(np.float32(0.5)).dtype == np.float64
    assert wrap_angle(np.array([1, 7], dtype=np.int64)).dtype == np.float64
    w = wrap_angle(np.linspace(-50.0, 50.0, 10001))
    assert np.all(w > -math.pi) and np.all(w <= math.pi)


@pytest.mark.parametrize("below", [0.0, 1e-12, -1e-12])
@pytest.mark.parametrize("phi_ref", [math.pi, -math.pi])
def test_follower_at_bearing_pi_measures_zero(below: float, phi_ref: float) -> None:
    """A follower 1 m ahead of its leader (bearing pi in eq 27's convention, measured as pi
    or as -pi depending on the sign of a rounding-size offset) has errors 0 and 0, not 2 pi."""
    dist, bear = metrics.formation_errors(np.array([[0.0, 0.0, 0.0]]), np.array([[1.0, below]]), (1.0, phi_ref))
    assert abs(dist[0]) < 1e-12
    assert abs(bear[0]) < 1e-9


def test_bearing_error_wrapped_with_turned_leader() -> None:
    """Leader heading 3 rad, follower placed by eq 28 at (l, phi) = (0.5, 2.5): the measured
    bearing phi = atan2(...) - theta_j is off by 2 pi before wrapping; the error is 0.
    Asking for phi_ref = 2.5 - 0.3 gives -0.3 exactly."""
    theta, l, phi = 3.0, 0.5, 2.5
    follower = np.array([[-l * math.cos(phi + theta), -l * math.sin(phi + theta)]])
    leader = np.array([[0.0, 0.0, theta]])
    dist, bear = metrics.formation_errors(leader, follower, (l, phi))
    assert abs(dist[0]) < 1e-12 and abs(bear[0]) < 1e-12
    _, bear = metrics.formation_errors(leader, follower, (l, phi - 0.3))
    assert bear[0] == pytest.approx(-0.3, abs=1e-12)


# ---------------------------------------------------------------- atomic writes

class _Interrupted(Exception):
    pass


@pytest.mark.parametrize("exc", [_Interrupted, KeyboardInterrupt])
def test_interrupted_atomic_write_keeps_old_content(tmp_path: Path, exc: type[BaseException]) -> None:
    """A writer that dies half way leaves the old file and no temporary file; while it
    writes, the target still holds the old content (the new bytes go elsewhere)."""
    target = tmp_path / "metrics.json"
    io.write_text(target, "old\n")
    seen = {}

    def writer(p: Path) -> None:
        p.write_text("half of the new")
        seen["during"] = target.read_text()
        seen["tmp"] = p
        raise exc("killed")

    with pytest.raises(exc):
        io.write_atomic(target, writer)
    assert seen["during"] == "old\n"
    assert seen["tmp"] != target and seen["tmp"].parent == target.parent
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]


def test_atomic_write_replaces_and_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "a.json"
    io.write_json(target, {"x": 1})
    io.write_json(target, {"x": 2})
    assert target.read_text() == '{\n  "x": 2\n}\n'
    assert [p.name for p in target.parent.iterdir()] == ["a.json"]
    assert target.stat().st_mode & 0o777 == 0o644
    with pytest.raises(ValueError):
        io.write_json(target, {"x": float("nan")})  # NaN is refused, the old file stays
    assert target.read_text() == '{\n  "x": 2\n}\n'
    assert [p.name for p in target.parent.iterdir()] == ["a.json"]


# ---------------------------------------------------------------- RK4

def test_rk4_one_step_is_the_fourth_order_taylor_polynomial() -> None:
    """On x' = x one classical RK4 step is exactly 1 + h + h^2/2 + h^3/6 + h^4/24."""
    for h in (0.1, 0.5, 1.0):
        x1 = rk4_step(lambda t, x: x, 0.0, np.array([1.0]), h)
        assert x1[0] == pytest.approx(1 + h + h**2 / 2 + h**3 / 6 + h**4 / 24, rel=1e-15)


def test_rk4_global_error_is_order_four() -> None:
    """x' = x on [0, 1]: halving h divides the error at t = 1 by 2^4 = 16."""
    errs = []
    for n in (10, 20, 40):
        x = rk4(lambda t, x: x, np.array([1.0]), np.linspace(0.0, 1.0, n + 1))
        errs.append(abs(x[-1, 0] - math.e))
    for coarse, fine in zip(errs, errs[1:], strict=False):
        assert 15.0 < coarse / fine < 16.5


# ---------------------------------------------------------------- noise

def _noise(seed: int, n: int, sd: tuple[float, float, float, float]) -> np.ndarray:
    p = Perturbations(noise_pose=sd[:3], noise_speed=sd[3], seed=seed)
    return Exogenous(p, 1e-3, n).stages(0, 4 * NOISE_BLOCK)[0]  # (steps, robots, 6)


def test_noise_variance_and_independence() -> None:
    """Four blocks, three robots, two seeds: each noise column has the stated standard
    deviation (sample sd within 5 sigma of its sampling error), and the draws of different
    blocks, robots and seeds are uncorrelated (|r| below 5 / sqrt(N))."""
    sd = (0.01, 0.02, 0.005, 0.1)
    a, b = _noise(3, 3, sd), _noise(4, 3, sd)
    cols = [EXO.index(c) for c in ("n_x", "n_y", "n_theta", "n_v")]
    assert np.all(a[..., [EXO.index("d_r"), EXO.index("d_l")]] == 0.0)
    n = a.shape[0] * a.shape[1]
    for c, s in zip(cols, sd, strict=True):
        sample = a[..., c].ravel()
        assert abs(sample.mean()) < 5 * s / math.sqrt(n)
        assert abs(sample.std() / s - 1) < 5 / math.sqrt(2 * n)
    z = a[..., cols] / np.array(sd)  # standardised
    limit = 5 / math.sqrt(NOISE_BLOCK * len(cols))

    def corr(u: np.ndarray, v: np.ndarray) -> float:
        return float(np.corrcoef(u.ravel(), v.ravel())[0, 1])

    blocks = [z[k * NOISE_BLOCK:(k + 1) * NOISE_BLOCK] for k in range(4)]
    for i in range(4):
        for j in range(i + 1, 4):
            assert abs(corr(blocks[i], blocks[j])) < limit, (i, j)
    for i in range(3):
        for j in range(i + 1, 3):
            assert abs(corr(z[:, i], z[:, j])) < limit, ("robots", i, j)
    assert abs(corr(z, b[..., cols] / np.array(sd))) < 5 / math.sqrt(z.size)
    # redrawn every step: consecutive steps uncorrelated too
    assert abs(corr(z[1:], z[:-1])) < 5 / math.sqrt(z[1:].size)


def test_noise_same_for_any_chunking_and_team_size() -> None:
    """Module promise: draws depend on (seed, step, robot) only, not on how steps are asked
    for nor on how many robots share the batch."""
    p = Perturbations(noise_pose=(0.01, 0.01, 0.01), noise_speed=0.01, seed=5)
    whole = Exogenous(p, 1e-3, 3).stages(0, 1200)[0]
    ex = Exogenous(p, 1e-3, 3)
    parts = np.concatenate([ex.stages(0, 300)[0], ex.stages(300, 450)[0], ex.stages(750, 450)[0]])
    assert np.array_equal(whole, parts)
    assert np.array_equal(Exogenous(p, 1e-3, 1).stages(0, 1200)[0][:, 0], whole[:, 0])
    # the three RK4 stages of a step see the same draw (piecewise constant per step)
    s0, s_half, s1 = Exogenous(p, 1e-3, 3).stages(0, 10)
    assert np.array_equal(s0, s_half) and np.array_equal(s0, s1)


# ---------------------------------------------------------------- sweep seeds

def test_run_seeds_distinct_over_studies_points_repeats() -> None:
    seeds = {run_seed(7, s, p, r) for s in range(6) for p in range(20) for r in range(4)}
    assert len(seeds) == 6 * 20 * 4
    assert run_seed(7, 0, 0, 0) != run_seed(8, 0, 0, 0)


def test_expanded_sweep_seeds_all_distinct() -> None:
    """Two studies with the same grid and repeats: every run of the sweep has its own seed,
    and the seed key of each scenario carries it."""
    study = {"vary": [{"name": "eps", "key": "control.epsilon", "values": [0.01, 0.02]}], "repeats": 3,
             "seed_keys": ["perturbations.seed"]}
    sweep = from_mapping({"name": "seeds", "scenario": "thesis", "seed": 11, "base": {"duration": 0.1},
                          "studies": [{"name": "a", **study}, {"name": "b", **copy.deepcopy(study)}]})
    runs = expand(sweep)
    assert len(runs) == 12
    assert len({r.seed for r in runs}) == 12
    assert all(r.mapping["perturbations"]["seed"] == r.seed for r in runs)


# ---------------------------------------------------------------- PID start, storage, divergence

def test_pid_has_no_derivative_kick() -> None:
    """At t = 0 the PID inputs equal those of the same run with every kd = 0 (the filtered
    derivative starts at zero output); later they differ, so the derivative is active."""
    base = scenarios.load("thesis")

    def with_kd(scale: float) -> scenarios.Scenario:
        fs = tuple(dataclasses.replace(f, pid={k: (v * scale if k.startswith("kd") else v) for k, v in f.pid.items()})
                   for f in base.followers)
        # a 0.2 s plan to a goal 2 cm away (duration is the plan's T): gentle, as at the thesis start
        return dataclasses.replace(base, followers=fs, duration=0.2, controllers=("pid", "pid_as_printed"),
                                   leader=dataclasses.replace(base.leader, goal=(0.02, 0.0, 0.0)))

    with_d, without = (simulate.run(with_kd(s), backend="numpy") for s in (1.0, 0.0))
    for ctrl in ("pid", "pid_as_printed"):
        for f in base.followers:
            u1, u0 = with_d.inputs[ctrl][f.name], without.inputs[ctrl][f.name]
            np.testing.assert_allclose(u1[0], u0[0], rtol=0, atol=1e-12)
            assert np.max(np.abs(u1[5] - u0[5])) > 1e-6, (ctrl, f.name)


@pytest.mark.parametrize(("followers", "dtype"), [(49, np.float64), (50, np.float32)])
def test_float32_storage_beyond_50_robots(tmp_path: Path, followers: int, dtype: type) -> None:
    """50 robots (leader + 49) are stored in float64, 51 in float32 (README: "float32
    beyond 50 robots"); time stays float64."""
    from flatsim import results

    sc = scenarios.formation(followers, shape="line", spacing=0.5, duration=0.01, record_dt=0.01)
    sc = dataclasses.replace(sc, leader=dataclasses.replace(sc.leader, goal=sc.leader.start))  # a plan at rest
    res = simulate.run(sc, backend="numpy", check_step=False)
    results.save_timeseries(res, tmp_path / "timeseries.npz")
    with np.load(tmp_path / "timeseries.npz") as z:
        assert z["flatness/leader/state"].dtype == dtype
        assert z[f"flatness/follower{followers}/inputs"].dtype == dtype
        assert z["time"].dtype == np.float64
        assert len(z["robots"]) == followers + 1


def test_non_finite_run_recorded_as_diverged() -> None:
    """A state that turns NaN at step k makes that controller's rows "diverged" with the
    time of step k; the other controller stays "ok"; a threshold below the measured
    position error makes it "diverged" by size, one above it "ok"."""
    base = scenarios.load("thesis")
    sc = dataclasses.replace(base, duration=0.2, controllers=("pid", "flatness"),
                             leader=dataclasses.replace(base.leader, goal=(0.02, 0.0, 0.0)))
    res = simulate.run(sc, backend="numpy", check_step=False, check_diverged=False)
    k = len(res.time) // 2
    res.states["pid"]["follower2"][k:, 0] = np.nan
    rows = metric_rows(res, diverged_above=1e6)
    status = {(r["controller"], r["robot"]): (r["status"], r["reason"]) for r in rows}
    assert {s for (c, _), (s, _) in status.items() if c == "pid"} == {"diverged"}
    assert f"from t = {res.time[k]:.4g} s" in status[("pid", "leader")][1]
    assert "follower2" in status[("pid", "leader")][1]
    assert {s for (c, _), (s, _) in status.items() if c == "flatness"} == {"ok"}
    worst = max(m["position_error"]["max"] for m in res.metrics["controllers"]["flatness"].values())
    assert worst > 0
    by_size = {r["status"] for r in metric_rows(res, diverged_above=worst * 0.999) if r["controller"] == "flatness"}
    assert by_size == {"diverged"}
    assert {r["status"] for r in metric_rows(res, diverged_above=worst * 1.001) if r["controller"] == "flatness"} \
        == {"ok"}
