"""Robot parameters (dissertation Table 3) with validation."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of one differential-drive robot (Table 3).

    Parameters
    ----------
    m : float
        Mass, kg (``m_0``).
    I : float
        Moment of inertia about the centre of mass, kg m^2 (``I_0``).
    b : float
        Half of the distance between the driving wheels, m.
    d : float
        Distance from the axle midpoint ``(x, y)`` ahead to the centre of mass, m (may be 0).
    r : float
        Wheel radius, m.

    Raises
    ------
    ValueError
        If a parameter is not a finite number, or is not positive (``d`` may be zero).
    """

    m: float = 11.0
    I: float = 0.4136  # noqa: E741 (the dissertation's symbol)
    b: float = 0.1
    d: float = 0.04
    r: float = 0.025

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f"RobotParams.{f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"RobotParams.{f.name} must be finite, got {value!r}")
            if f.name == "d":
                if value < 0:
                    raise ValueError(f"RobotParams.d must be >= 0, got {value!r}")
            elif value <= 0:
                raise ValueError(f"RobotParams.{f.name} must be > 0, got {value!r}")
            object.__setattr__(self, f.name, float(value))

    def as_array(self) -> npt.NDArray[np.float64]:
        """``[m, I, b, d, r]``, the parameter vector of the generated functions."""
        return np.array([self.m, self.I, self.b, self.d, self.r])

    @classmethod
    def from_mapping(cls, values: Mapping[str, float], where: str = "params") -> RobotParams:
        """Build from a mapping, rejecting unknown keys with the key named."""
        known = {f.name for f in fields(cls)}
        for key in values:
            if key not in known:
                raise ValueError(f"{where}.{key}: unknown parameter (expected one of {sorted(known)})")
        return cls(**values)
