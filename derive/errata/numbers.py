"""How the errata print numbers (no SymPy: the review stage uses the same functions).

Every printed number is rounded to 4 significant digits, never to a fixed number of
decimals (a deviation of 3e-7 m prints as 3e-07, not as 0). A magnitude below
:data:`ROUND_OFF` is floating-point round-off, not a result, and prints as "below 1e-12"
(or as 0 inside a coordinate tuple), so the text does not depend on last bits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: below this a numeric difference counts as zero (symbolic comparisons at a point)
ZERO = 1e-9
#: magnitudes below this are floating-point round-off
ROUND_OFF = 1e-12


def num(value: float, sig: int = 4, zero: str = f"below {ROUND_OFF:g}") -> str:
    """``value`` with ``sig`` significant digits; round-off (``|value| < ROUND_OFF``) prints as ``zero``."""
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    if value == 0.0:
        return "0"
    if abs(value) < ROUND_OFF:
        return zero
    return f"{value:.{sig}g}"


def snum(value: float) -> str:
    """A simulated quantity: :func:`num` (kept as a name for the review stage)."""
    return num(value)


def vec(values: Any) -> str:
    """A tuple of numbers, each with :func:`num`; a round-off coordinate prints as 0."""
    return "(" + ", ".join(num(v_, zero="0") for v_ in np.ravel(values)) + ")"


def decimals(text: str) -> int:
    """Number of decimals of a printed number (its last digit sets the precision)."""
    return len(text.split(".")[1]) if "." in text else 0


def tolerance(printed: tuple[str, ...] | list[str]) -> float:
    """Half a unit of the last printed digit of the most precise of ``printed``."""
    return 0.5 * 10 ** (-max(decimals(s_) for s_ in printed))
