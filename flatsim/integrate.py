"""Fixed-step Runge-Kutta 4 integration over batched states."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Rate = Callable[[float, np.ndarray], np.ndarray]


def rk4_step(f: Rate, t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One classical RK4 step of ``x' = f(t, x)`` (any array shape)."""
    k1 = f(t, x)
    k2 = f(t + h / 2, x + (h / 2) * k1)
    k3 = f(t + h / 2, x + (h / 2) * k2)
    k4 = f(t + h, x + h * k3)
    return x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4(f: Rate, x0: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Integrate ``x' = f(t, x)`` from ``x0`` at ``times[0]``; returns ``(len(times), *x0.shape)``."""
    times = np.asarray(times, dtype=float)
    out = np.empty((len(times), *np.shape(x0)))
    out[0] = x0
    for k in range(len(times) - 1):
        out[k + 1] = rk4_step(f, times[k], out[k], times[k + 1] - times[k])
    return out
