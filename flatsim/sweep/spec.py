"""The sweep file's validated form: :class:`Sweep`, its studies, varied parameters and criteria;
the names a field may take and the columns of the table.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: version of the chunk files; a change makes earlier chunks stale
FORMAT = 1
OPS = ("set", "scale")
DISTRIBUTIONS = ("uniform", "loguniform")
#: metric columns of the table, in order
METRICS = (
    "position_error_max", "position_error_rms", "position_error_final",
    "distance_error_absmax", "distance_error_final", "bearing_error_absmax", "bearing_error_final",
    "shape_error_max", "shape_error_final",
    "formation_error_max", "formation_error_rms", "formation_error_final",
    "formation_shape_error_max", "formation_shape_error_final", "min_distance",
    "torque_peak", "saturated_time",
)
#: identifying columns before the parameters, and between parameters and metrics
ID_COLUMNS = ("sweep", "study", "run", "repeat", "seed")
ROW_COLUMNS = ("controller", "robot", "status", "reason")


class SweepError(ValueError):
    """A sweep file is malformed, or cannot be run; the message names the field."""


@dataclass(frozen=True)
class Vary:
    """One varied parameter of a study.

    ``op = "set"`` sets every key to ``value`` (times ``unit`` when given, for vector keys);
    ``op = "scale"`` multiplies the base value of each key by ``value ** exponent``.
    Grid values come from ``values``; random draws from ``values`` (a choice) or from
    ``low .. high`` (``uniform`` or ``loguniform``).
    """

    name: str
    keys: tuple[str, ...]
    op: str = "set"
    exponents: tuple[float, ...] = (1.0,)
    unit: tuple[float, ...] | None = None
    values: tuple[Any, ...] | None = None
    low: float | None = None
    high: float | None = None
    distribution: str = "uniform"
    nominal: float = 0.0
    label: str = ""


@dataclass(frozen=True)
class Criterion:
    """``metric`` (worst follower) must stay at or below ``threshold``."""

    metric: str
    threshold: float
    label: str = ""


@dataclass(frozen=True)
class Study:
    """Points to run: the grid of its ``vary`` values, or ``draws`` random draws, each
    ``repeats`` times with its own seed (written to ``seed_keys``)."""

    name: str
    vary: tuple[Vary, ...]
    set: dict = field(default_factory=dict)
    draws: int | None = None
    repeats: int = 1
    seed_keys: tuple[str, ...] = ()
    about: str = ""
    criteria: tuple[Criterion, ...] = ()
    metrics: tuple[str, ...] = ()


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file (see the module docstring)."""

    name: str
    source: str
    scenario: str
    scenario_mapping: dict
    studies: tuple[Study, ...]
    controllers: tuple[str, ...] | None = None
    base: dict = field(default_factory=dict)
    seed: int = 0
    chunk_size: int = 4
    backend: str = "casadi"
    diverged_above: float = 10.0
    title: str = ""
    intro: str = ""
    metric: str = "formation_error_max"
    criteria: tuple[Criterion, ...] = ()
