"""Shared fixtures: seeded random draws of states, torques, parameters and flat jets."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


def random_params(rng: np.random.Generator, n: int) -> np.ndarray:
    """Physically plausible ``[m, I, b, d, r]`` rows around Table 3."""
    return np.column_stack(
        [
            rng.uniform(1, 20, n),
            rng.uniform(0.05, 1.0, n),
            rng.uniform(0.05, 0.3, n),
            rng.uniform(0.0, 0.1, n),
            rng.uniform(0.01, 0.1, n),
        ]
    )


def random_states(rng: np.random.Generator, n: int, min_speed: float = 0.2) -> np.ndarray:
    """States ``[x, y, theta, v, omega]`` with ``|v| >= min_speed`` (v > 0)."""
    return np.column_stack(
        [
            rng.uniform(-5, 5, n),
            rng.uniform(-5, 5, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(min_speed, 2.0, n),
            rng.uniform(-2, 2, n),
        ]
    )


def random_flat(rng: np.random.Generator, n: int, rows: int, min_speed: float = 0.3) -> np.ndarray:
    """Flat jets ``(n, rows, 2)`` whose first derivative has norm >= min_speed."""
    jet = rng.uniform(-2, 2, (n, rows, 2))
    angle = rng.uniform(-np.pi, np.pi, n)
    speed = rng.uniform(min_speed, 2.0, n)
    jet[:, 1] = np.column_stack([speed * np.cos(angle), speed * np.sin(angle)])
    return jet
