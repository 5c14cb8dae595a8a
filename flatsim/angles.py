"""The one angle convention of the toolkit: angles wrapped to ``(-pi, pi]``."""

from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angle(s) wrapped to ``(-pi, pi]`` (``pi`` stays ``pi``; ``-pi`` becomes ``pi``).

    Every error, heading difference and bearing in flatsim goes through this function,
    so a follower exactly behind at bearing ``pi`` measures an error of 0, never ``2 pi``.
    """
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2 * np.pi)
