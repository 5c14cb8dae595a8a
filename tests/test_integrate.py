"""flatsim.integrate against analytic solutions: classical RK4 is exact to order h^4 per
step and of global order 4, for the stage-input form, the ``f(t, x)`` form and the CasADi
Function form (the one integrator every simulation uses)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from flatsim.integrate import casadi_blocks, casadi_rk4_step, rk4, rk4_stages, rk4_step


def _global_error(step, n: int) -> float:
    """x' = t x, x(0) = 1 on [0, 1]: x(1) = exp(1/2) (time enters through the stages)."""
    h, x = 1.0 / n, np.array([1.0])
    for k in range(n):
        x = step(x, k * h, h)
    return abs(float(x[0]) - math.exp(0.5))


def _ratios(step) -> list[float]:
    errs = [_global_error(step, n) for n in (20, 40, 80)]
    return [a / b for a, b in zip(errs, errs[1:], strict=False)]


def test_rk4_stages_order_four_with_time_varying_stage_inputs() -> None:
    """The stage inputs at t, t + h/2, t + h carry the time: order 4 only if each stage gets
    the right one (k2 and k3 at t + h/2, k4 at t + h)."""
    def step(x, t, h):
        return rk4_stages(lambda y, s: s * y, x, h, t, t + h / 2, t + h)[0]

    for r in _ratios(step):
        assert 15.0 < r < 17.0  # order 4: 16 (order 3 gives 8, order 5 gives 32)


def test_rk4_step_order_four_on_t_x() -> None:
    for r in _ratios(lambda x, t, h: rk4_step(lambda tt, y: tt * y, t, x, h)):
        assert 15.0 < r < 17.0  # order 4: 16 (order 3 gives 8, order 5 gives 32)


def test_rk4_stages_passes_first_stage_outputs() -> None:
    """A tuple-returning rate: the rest of the tuple is the first stage's, at (x, s0)."""
    x1, first = rk4_stages(lambda y, s: (y, s, y.copy()), np.array([2.0]), 0.1, "s0", "sh", "s1")
    assert first[1] == "s0" and first[2][0] == 2.0
    h = 0.1
    assert x1[0] == pytest.approx(2.0 * (1 + h + h**2 / 2 + h**3 / 6 + h**4 / 24), rel=1e-15)


def test_rk4_times_and_shape() -> None:
    """rk4 keeps the array shape and uses each interval's own step (non-uniform grid)."""
    times = np.array([0.0, 0.1, 0.3, 0.35, 1.0])
    x0 = np.arange(1.0, 7.0).reshape(2, 3)  # distinct rows: a rate read as out[0] would show
    out = rk4(lambda t, x: -x, x0, times)
    assert out.shape == (5, 2, 3)
    hs = np.diff(times)
    expected = np.cumprod([1.0, *(1 - hs + hs**2 / 2 - hs**3 / 6 + hs**4 / 24)])
    np.testing.assert_allclose(out, expected[:, None, None] * x0, rtol=1e-14)


def _casadi_rate() -> ca.Function:
    X, S = ca.MX.sym("X", 1, 2), ca.MX.sym("S", 1, 1)
    return ca.Function("f", [X, S], [S * X, X * 2])  # rate s x, aux 2 x


def test_casadi_step_matches_taylor_and_order_four() -> None:
    step = casadi_rk4_step(_casadi_rate(), 0.1)
    x1, aux = step(ca.DM([[1.0, 3.0]]), 1.0, 1.0, 1.0)  # s = 1: x' = x
    h = 0.1
    taylor = 1 + h + h**2 / 2 + h**3 / 6 + h**4 / 24
    np.testing.assert_allclose(np.array(x1), [[taylor, 3 * taylor]], rtol=1e-15)
    np.testing.assert_allclose(np.array(aux), [[2.0, 6.0]], rtol=0)

    def cstep(x, t, hh):
        f = casadi_rk4_step(_casadi_rate(), hh)
        return np.array(f(ca.DM([[x[0], 0.0]]), t, t + hh / 2, t + hh)[0])[0, :1]

    for r in _ratios(cstep):
        assert 15.0 < r < 17.0  # order 4: 16 (order 3 gives 8, order 5 gives 32)


def test_casadi_blocks_equal_repeated_steps() -> None:
    """m steps in one mapaccum block equal m single steps; aux is the first step's."""
    h, m = 0.05, 4
    step = casadi_rk4_step(_casadi_rate(), h)
    block = casadi_blocks(step, m)
    t = h * np.arange(m)
    s0, sh, s1 = (ca.DM(t + off).T for off in (0.0, h / 2, h))
    xb, auxb = block(ca.DM([[1.0, -1.0]]), s0, sh, s1)
    x = ca.DM([[1.0, -1.0]])
    for k in range(m):
        x, aux = step(x, t[k], t[k] + h / 2, t[k] + h)
        if k == 0:
            aux0 = aux
    np.testing.assert_allclose(np.array(xb), np.array(x), rtol=1e-14)
    np.testing.assert_allclose(np.array(auxb), np.array(aux0), rtol=0)
    assert casadi_blocks(step, 1) is step


def test_casadi_step_keeps_the_stage_input_shape() -> None:
    """A (1, 2) stage input (one value per column): x' = s x column by column."""
    X, S = ca.MX.sym("X", 1, 2), ca.MX.sym("S", 1, 2)
    step = casadi_rk4_step(ca.Function("f", [X, S], [S * X, X]), 0.1)
    assert step.size_in(1) == (1, 2)
    x1, _ = step(ca.DM([[1.0, 1.0]]), ca.DM([[1.0, -1.0]]), ca.DM([[1.0, -1.0]]), ca.DM([[1.0, -1.0]]))
    h = 0.1
    np.testing.assert_allclose(np.array(x1), [[1 + h + h**2 / 2 + h**3 / 6 + h**4 / 24,
                                               1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24]], rtol=1e-15)
