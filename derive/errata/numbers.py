"""How the errata print numbers (no SymPy: the review stage uses the same functions).

Every printed number is rounded to 4 significant digits (and values below ``1e-9`` are
printed as 0), so the text does not depend on floating-point last bits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: below this a numeric difference counts as zero
ZERO = 1e-9
#: simulated errors below this print as 0 (integration residue, not a result)
SIM_ZERO = 1e-6


def num(value: float, sig: int = 4, zero: float = ZERO) -> str:
    """``value`` with ``sig`` significant digits; ``|value| < zero`` prints as ``0``."""
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    if abs(value) < zero:
        return "0"
    return f"{value:.{sig}g}"


def snum(value: float) -> str:
    """A simulated quantity: :func:`num` with residues below ``SIM_ZERO`` printed as 0."""
    return num(value, zero=SIM_ZERO)


def vec(values: Any) -> str:
    """A tuple of numbers, each with :func:`num`."""
    return "(" + ", ".join(num(v_) for v_ in np.ravel(values)) + ")"


def decimals(text: str) -> int:
    """Number of decimals of a printed number (its last digit sets the precision)."""
    return len(text.split(".")[1]) if "." in text else 0


def tolerance(printed: tuple[str, ...] | list[str]) -> float:
    """Half a unit of the last printed digit of the most precise of ``printed``."""
    return 0.5 * 10 ** (-max(decimals(s_) for s_ in printed))
