"""Shared fixtures: seeded random draws of states, torques, parameters and flat jets.

Hypothesis profiles (issue 18): ``ci`` (loaded by default) is derandomised, so every CI run
draws the same examples, with 100 examples per test unless a test asks for more, no
deadline (2 shared cores make timings meaningless) and no example database; ``nightly``
(``HYPOTHESIS_PROFILE=nightly``) draws 1000 fresh random examples per test. A test's own
``@settings(max_examples=...)`` still overrides the profile's count.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", derandomize=True, max_examples=100, deadline=None, database=None, print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "nightly", derandomize=False, max_examples=1000, deadline=None, print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", max_examples=20, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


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
