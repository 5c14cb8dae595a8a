"""The one angle convention of the toolkit: angles wrapped to ``(-pi, pi]``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray


@overload
def wrap_angle(angle: float | np.floating[Any]) -> np.float64: ...


@overload
def wrap_angle(angle: NDArray[Any] | Sequence[float]) -> NDArray[np.float64]: ...


def wrap_angle(angle: ArrayLike) -> np.float64 | NDArray[np.float64]:
    """Angle(s) wrapped to ``(-pi, pi]`` (``pi`` stays ``pi``; ``-pi`` becomes ``pi``).

    Every error, heading difference and bearing in flatsim goes through this function,
    so a follower exactly behind at bearing ``pi`` measures an error of 0, never ``2 pi``.
    Angles already in ``(-pi, pi]`` are returned unchanged (bit for bit); the others as
    ``pi - ((pi - a) mod 2 pi)``, where a ``mod`` that rounds up to ``2 pi`` (for ``a`` just
    above ``pi``) would give ``-pi``: that case is returned as ``pi``. A scalar gives a
    NumPy scalar, an array an array of the same shape.
    """
    a = np.asarray(angle, dtype=float)
    wrapped = np.pi - np.mod(np.pi - a, 2 * np.pi)
    wrapped = np.where(wrapped == -np.pi, np.pi, wrapped)
    out: NDArray[np.float64] = np.where((a > -np.pi) & (a <= np.pi), a, wrapped)
    return out[()]
