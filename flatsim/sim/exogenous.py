"""Exogenous signals at the RK4 stages: wheel disturbance torques and measurement noise.

Random draws come in blocks of :data:`NOISE_BLOCK` steps seeded by ``(seed, block,
robot)``, so they are identical for every backend, chunking and team size.
"""

from __future__ import annotations

import numpy as np

from flatsim.scenarios import Perturbations
from flatsim.sim.layout import EXO

#: steps per block of random draws
NOISE_BLOCK = 500


class Exogenous:
    """Disturbance torques and measurement noise (:data:`EXO` columns) at the RK4 stages.

    Parameters
    ----------
    perturbations : Perturbations
        The scenario's perturbations.
    h : float
        The integration step, s.
    n : int
        Robots in the batch (random signals are drawn per robot; deterministic ones are
        shared, one column).
    """

    def __init__(self, perturbations: Perturbations, h: float, n: int):
        self.p = perturbations
        self.h = h
        self.n = n if self.p.random else 1
        dist_sd = list(self.p.disturbance) if self.p.disturbance_kind == "random" else [0.0, 0.0]
        self.scale = np.array([*dist_sd, *self.p.noise_pose, self.p.noise_speed])
        self._blocks: dict[int, np.ndarray] = {}

    def _draws(self, k0: int, m: int) -> np.ndarray:
        """Per-step random columns ``(m, n, 6)`` for steps ``k0 .. k0 + m - 1``."""
        out = np.zeros((m, self.n, len(EXO)))
        if not self.p.random:
            return out
        for b in range(k0 // NOISE_BLOCK, (k0 + m - 1) // NOISE_BLOCK + 1):
            if b not in self._blocks:  # per robot, so a robot's draws do not depend on the team size
                draws = [np.random.default_rng([self.p.seed, b, j]).standard_normal((NOISE_BLOCK, len(EXO)))
                         for j in range(self.n)]
                self._blocks = {b: np.stack(draws, axis=1) * self.scale}
            lo, hi = max(k0, b * NOISE_BLOCK), min(k0 + m, (b + 1) * NOISE_BLOCK)
            out[lo - k0 : hi - k0] = self._blocks[b][lo - b * NOISE_BLOCK : hi - b * NOISE_BLOCK]
        return out

    def stages(self, k0: int, m: int) -> list[np.ndarray]:
        """Three ``(m, n, 6)`` arrays: the columns at ``t_k``, ``t_k + h/2``, ``t_k + h``."""
        draws = self._draws(k0, m)
        t = (k0 + np.arange(m)) * self.h
        out = []
        for offset in (0.0, 0.5, 1.0):
            e = draws.copy()
            if self.p.disturbance_kind == "constant":
                e[..., :2] += np.asarray(self.p.disturbance)
            elif self.p.disturbance_kind == "sinusoid":
                wave = np.sin(2 * np.pi * self.p.frequency * (t + offset * self.h))
                e[..., :2] += wave[:, None, None] * np.asarray(self.p.disturbance)
            out.append(e)
        return out
