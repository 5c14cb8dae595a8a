"""The one validator of flatsim's TOML files (scenarios, ``[torque_level]``, sweeps).

A :class:`Table` wraps one parsed TOML table and gives typed access to its keys: each
:meth:`Table.get` checks one value against a *kind* and records the key as known;
:meth:`Table.done` then rejects every key nobody asked for. Every problem raises the
caller's error type (``ScenarioError``, ``SweepError``) with one line that starts with the
dotted field, e.g. ``scenario.followers[0].phi: expected a finite number, got 'x'``.

Hand-written rather than a schema library: the files are small, the messages must name the
field exactly as the file spells it (``followers[0].pid.kp_x``) and several checks depend on
other fields (``dt <= duration``, gains required by the compared controllers), which a
declarative schema would express as custom validators anyway.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection
from typing import Any, Literal

#: what :func:`check` accepts; see its docstring
Kind = Literal["any", "str", "table", "number", "positive", "nonneg", "int", "count",
               "pose", "point", "strlist", "numlist", "scalars"]


def show(value: Any) -> str:
    """``repr(value)``, cut to 60 characters (a message stays one readable line)."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def is_number(value: Any) -> bool:
    """Whether ``value`` is an int or a float (a bool is not a number here)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check(value: Any, kind: Kind, where: str, error: type[Exception] = ValueError) -> Any:
    """``value`` checked as ``kind``; raises ``error`` with a message naming ``where``.

    Kinds: ``any`` (unchecked), ``str``, ``table``, ``number`` (finite; returned as float),
    ``positive`` (> 0), ``nonneg`` (>= 0), ``int`` (whole, >= 0; returned as int), ``count``
    (whole, >= 1), ``pose`` (``[x, y, theta]``), ``point`` (``[x, y]``), ``strlist`` and
    ``numlist`` (non-empty lists; returned as tuples), ``scalars`` (non-empty list of
    numbers or strings; integers become floats).
    """
    if kind == "any":
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise error(f"{where}: expected a string, got {show(value)}")
        return value
    if kind == "table":
        if not isinstance(value, dict):
            raise error(f"{where}: expected a table, got {show(value)}")
        return value
    if kind in ("number", "positive", "nonneg", "int", "count"):
        if not is_number(value) or not math.isfinite(value):
            raise error(f"{where}: expected a finite number, got {show(value)}")
        if kind == "positive" and value <= 0:
            raise error(f"{where}: must be > 0, got {show(value)}")
        if kind == "nonneg" and value < 0:
            raise error(f"{where}: must be >= 0, got {show(value)}")
        if kind in ("int", "count"):
            least = 1 if kind == "count" else 0
            if value != int(value) or value < least:
                raise error(f"{where}: expected a whole number >= {least}, got {show(value)}")
            return int(value)
        return float(value)
    if kind in ("pose", "point"):
        n, text = (3, "[x, y, theta]") if kind == "pose" else (2, "[x, y]")
        if not isinstance(value, list) or len(value) != n:
            raise error(f"{where}: expected {text}, got {show(value)}")
        return tuple(check(v, "number", f"{where}[{i}]", error) for i, v in enumerate(value))
    if kind in ("strlist", "numlist", "scalars"):
        what = {"strlist": "strings", "numlist": "numbers", "scalars": "numbers or strings"}[kind]
        if not isinstance(value, list) or not value:
            raise error(f"{where}: expected a non-empty list of {what}, got {show(value)}")
        if kind != "scalars":
            item: Kind = "str" if kind == "strlist" else "number"
            return tuple(check(v, item, f"{where}[{i}]", error) for i, v in enumerate(value))
        for i, v in enumerate(value):
            if not (isinstance(v, str) or (is_number(v) and math.isfinite(v))):
                raise error(f"{where}[{i}]: expected a number or a string, got {show(v)}")
        return tuple(float(v) if isinstance(v, int) else v for v in value)
    raise AssertionError(kind)


def choose(value: Any, choices: Collection[str], where: str, what: str, error: type[Exception] = ValueError) -> str:
    """``value`` if it is one of ``choices``, else ``error``: ``where: unknown WHAT 'x' (expected one of (...))``."""
    if value not in choices:
        raise error(f"{where}: unknown {what} {value!r} (expected one of {tuple(choices)})")
    return str(value)


def default_of(cls: type, name: str) -> Any:
    """The default of field ``name`` of dataclass ``cls`` (its factory called), so that a
    parser never restates a default the dataclass declares."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            raise AssertionError(f"{cls.__name__}.{name} has no default")
    raise AssertionError(f"{cls.__name__} has no field {name!r}")


class Table:
    """Typed access to one TOML table, recording which keys were asked for.

    Parameters
    ----------
    data : Any
        The parsed table (anything else raises ``error``: ``WHERE: expected a table``).
    where : str
        Its dotted name in messages, e.g. ``scenario.leader`` or ``sweep.studies[0]``.
    error : type of Exception
        Raised for every problem, with a one-line message that starts with the field.
    """

    def __init__(self, data: Any, where: str, error: type[Exception] = ValueError):
        if not isinstance(data, dict):
            raise error(f"{where}: expected a table, got {show(data)}")
        self.data: dict[str, Any] = data
        self.where, self.error = where, error
        self.used: set[str] = set()

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, kind: Kind, default: Any = None, required: bool = False) -> Any:
        """The value of ``key`` checked as ``kind`` (see :func:`check`); ``default`` if absent."""
        self.used.add(key)
        if key not in self.data:
            if required:
                raise self.error(f"{self.where}.{key}: required field is missing")
            return default
        return check(self.data[key], kind, f"{self.where}.{key}", self.error)

    def choice(self, key: str, choices: Collection[str], what: str, default: str) -> str:
        """A string of ``key`` that must be one of ``choices`` (see :func:`choose`)."""
        value = self.get(key, "str", default)
        return choose(value, choices, f"{self.where}.{key}", what, self.error)

    def table(self, key: str, required: bool = False) -> Table:
        """The sub-table ``key`` as a :class:`Table` (an empty one if absent and not required)."""
        return Table(self.get(key, "any", {}, required), f"{self.where}.{key}", self.error)

    def fail(self, key: str, message: str) -> Exception:
        """The error for ``key`` (``raise t.fail("dt", "must not exceed ...")``)."""
        return self.error(f"{self.where}.{key}: {message}" if key else f"{self.where}: {message}")

    def done(self) -> None:
        """Raise for the first key that no :meth:`get` asked for."""
        for key in self.data:
            if key not in self.used:
                raise self.error(f"{self.where}.{key}: unknown key (expected one of {sorted(self.used)})")
