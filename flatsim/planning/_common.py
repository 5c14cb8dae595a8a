"""Input checks and small helpers shared by the planning modules (private to the package).

Every public planner validates its poses and durations here, so the errors read the same
whichever planner raised them (the field first, then what was expected).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: a float64 array (positions, coefficients, states); NumPy's ``float64`` arrays throughout
FloatArray = NDArray[np.float64]
#: an array of indices (piece numbers, wheel numbers)
IndexArray = NDArray[np.intp]


def falling(n: int, j: int) -> float:
    """Falling factorial ``n (n-1) ... (n-j+1)`` (the factor of ``d^j/ds^j s^n``)."""
    out = 1.0
    for i in range(j):
        out *= n - i
    return out


def check_duration(duration: object) -> float:
    """``duration`` as a float, or ValueError unless it is a finite positive real number."""
    if isinstance(duration, bool) or not isinstance(duration, (int, float, np.floating, np.integer)) \
            or not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite positive number, got {duration!r}")
    return float(duration)


def as_pose(name: str, value: ArrayLike) -> FloatArray:
    """A finite pose ``(x, y, theta)`` as a float array, or ValueError naming ``name``."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected a finite pose (x, y, theta), got {value!r}")
    return arr


def to_time(c_tau: FloatArray, duration: float, sign: float = 1.0) -> FloatArray:
    """Coefficients in ``s = sign T tau`` from those in ``tau`` (last-but-one axis = power).

    ``c_n / (sign T)^n``, refused (ValueError naming ``duration``) when float64 cannot hold
    them, or the powers ``(T/2)^n`` that evaluation forms: for a plan of degree 15 that is
    outside about ``1e-20 < T < 1e20`` s (closer for tiny or huge chords).
    """
    n = np.arange(c_tau.shape[-2])[:, None]
    with np.errstate(all="ignore"):
        out: FloatArray = c_tau / (sign * duration) ** n
        powers_ok = bool(np.isfinite(np.float64(duration / 2) ** n[-1, 0]))
    tiny = np.finfo(float).tiny
    lost = (np.abs(c_tau) >= tiny) & (np.abs(out) < tiny)  # a coefficient that underflowed
    if not (powers_ok and np.all(np.isfinite(out)) and not np.any(lost)):
        raise ValueError(
            f"duration: {duration!r} s is outside the range where this plan's polynomial (degree "
            f"{c_tau.shape[-2] - 1}) is representable in float64; use a duration closer to the move's scale"
        )
    return out
