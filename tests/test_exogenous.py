"""flatsim.sim.exogenous against hand-computed signals: constant and sinusoidal wheel
disturbances at the three RK4 stage times, random disturbances with the stated standard
deviation, and nothing drawn when nothing is random."""

from __future__ import annotations

import math

import numpy as np

from flatsim.scenarios import Perturbations
from flatsim.sim.exogenous import NOISE_BLOCK, Exogenous
from flatsim.sim.layout import EXO

DR, DL = EXO.index("d_r"), EXO.index("d_l")


def test_constant_disturbance_at_every_stage() -> None:
    ex = Exogenous(Perturbations(disturbance_kind="constant", disturbance=(0.01, -0.02)), 0.1, 4)
    for e in ex.stages(3, 5):
        assert e.shape == (5, 1, len(EXO))  # deterministic: one shared column
        assert np.all(e[..., DR] == 0.01) and np.all(e[..., DL] == -0.02)
        assert np.all(e[..., 2:] == 0.0)


def test_sinusoid_at_the_stage_times() -> None:
    """amplitude sin(2 pi f t) at t_k, t_k + h/2, t_k + h; f = 0.5 Hz, h = 0.5 s puts the
    stages of step 0 at sin(0) = 0, sin(pi/4) and sin(pi/2) = 1, of step 1 at 1, sin(3pi/4), 0
    (h != 1, so t = k h and the offsets h/2, h are told apart from k / h and offset / h)."""
    ex = Exogenous(Perturbations(disturbance_kind="sinusoid", disturbance=(2.0, 1.0), frequency=0.5), 0.5, 1)
    s0, sh, s1 = ex.stages(0, 2)
    r2 = math.sqrt(0.5)
    np.testing.assert_allclose(s0[:, 0, DR], [0.0, 2.0], atol=1e-15)
    np.testing.assert_allclose(sh[:, 0, DR], [2 * r2, 2 * r2], atol=1e-15)
    np.testing.assert_allclose(s1[:, 0, DR], [2.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(sh[:, 0, DL], [r2, r2], atol=1e-15)


def test_random_disturbance_standard_deviation() -> None:
    sd = (0.02, 0.005)
    ex = Exogenous(Perturbations(disturbance_kind="random", disturbance=sd, seed=9), 1e-3, 4)
    e = ex.stages(0, 2 * NOISE_BLOCK)[0]
    n = e.shape[0] * e.shape[1]
    for c, s in zip((DR, DL), sd, strict=True):
        assert abs(e[..., c].std() / s - 1) < 5 / math.sqrt(2 * n)
        assert abs(e[..., c].mean()) < 5 * s / math.sqrt(n)
    assert np.all(e[..., 2:] == 0.0)
    assert not np.array_equal(e[:, 0], e[:, 1])


def test_nothing_random_draws_nothing() -> None:
    for e in Exogenous(Perturbations(), 1e-3, 7).stages(0, 3):
        assert e.shape == (3, 1, len(EXO)) and not e.any()


def test_constant_disturbance_with_noise_stays_constant() -> None:
    """Noise on the measurements draws random columns, but a constant disturbance is not one
    of them: its columns are exactly the constant at every step and robot."""
    p = Perturbations(disturbance_kind="constant", disturbance=(0.01, -0.02), noise_pose=(0.01, 0.0, 0.0), seed=1)
    e = Exogenous(p, 1e-3, 3).stages(0, 20)[0]
    assert np.all(e[..., DR] == 0.01) and np.all(e[..., DL] == -0.02)
    assert np.std(e[..., EXO.index("n_x")]) > 0


def test_a_chunk_ending_on_the_first_step_of_a_block_draws_it() -> None:
    """Steps 0 .. NOISE_BLOCK (one past a block): the last step is drawn, from the next block."""
    p = Perturbations(noise_speed=0.1, seed=2)
    whole = Exogenous(p, 1e-3, 2).stages(0, 2 * NOISE_BLOCK)[0]
    part = Exogenous(p, 1e-3, 2).stages(0, NOISE_BLOCK + 1)[0]
    assert np.all(part[-1, :, EXO.index("n_v")] != 0.0)
    assert np.array_equal(part, whole[: NOISE_BLOCK + 1])
    late = Exogenous(p, 1e-3, 2).stages(NOISE_BLOCK - 1, 2)[0]
    assert np.array_equal(late, whole[NOISE_BLOCK - 1 : NOISE_BLOCK + 1])
