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

Beyond the kinds, this module holds what makes *any* input safe to read (see
``docs/SCENARIOS.md``, "What is validated"): :func:`read_toml` (regular files only, at most
:data:`MAX_FILE_BYTES`, UTF-8, nesting at most :data:`MAX_DEPTH`), :func:`check_name` (the
names that become file names), the magnitude bound :data:`MAX_MAGNITUDE` of every number, and
the resource limits (:func:`memory_limit`, :func:`check_memory`, :class:`ResourceError`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import stat
import tomllib
from collections.abc import Collection
from pathlib import Path
from typing import Any, Literal

#: what :func:`check` accepts; see its docstring
Kind = Literal["any", "str", "table", "number", "positive", "nonneg", "int", "count",
               "pose", "point", "strlist", "numlist", "scalars"]


#: the largest magnitude of a number in a scenario or sweep file (an implementation bound, not
#: physics: it keeps every product of a few fields finite in float64 and rejects ``1e308``)
MAX_MAGNITUDE = 1e9
#: the largest whole number (``int`` and ``count`` kinds: seeds, counts); 2**63 - 1
MAX_INT = 2**63 - 1
#: names that become file names: letters, digits, ``_``, ``-``, ``.``, not starting with ``.``
NAME_PATTERN = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")
#: the longest such name (characters)
MAX_NAME = 64
#: the largest scenario or sweep file read (bytes)
MAX_FILE_BYTES = 1 << 20
#: the deepest nesting of tables and arrays in a scenario or sweep file
MAX_DEPTH = 32
#: environment variable overriding the memory limit, in GB (10**9 bytes)
MEMORY_ENV = "FLATSIM_MAX_MEMORY_GB"


class ResourceError(RuntimeError):
    """A run would need more memory (or runs) than the limit allows; one line naming the cause.

    Not a ``ValueError``: the input is well-formed, the machine (or the limit) is too small;
    the command line exits 3 for it.
    """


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
        whole = kind in ("int", "count")
        bound = MAX_INT if whole else MAX_MAGNITUDE
        if isinstance(value, int) and not isinstance(value, bool) and abs(value) > bound:
            raise error(f"{where}: magnitude must be <= {bound:.6g}, got {show(value)}")  # before float(): 10**400
        if not is_number(value) or not math.isfinite(value):
            raise error(f"{where}: expected a finite number, got {show(value)}")
        if abs(value) > bound:
            raise error(f"{where}: magnitude must be <= {bound:.6g}, got {show(value)}")
        if kind == "positive" and value <= 0:
            raise error(f"{where}: must be > 0, got {show(value)}")
        if kind == "nonneg" and value < 0:
            raise error(f"{where}: must be >= 0, got {show(value)}")
        if whole:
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
            if not (isinstance(v, str) or is_number(v)):
                raise error(f"{where}[{i}]: expected a number or a string, got {show(v)}")
            if is_number(v):
                check(v, "number", f"{where}[{i}]", error)
        return tuple(float(v) if isinstance(v, int) else v for v in value)
    raise AssertionError(kind)


def choose(value: Any, choices: Collection[str], where: str, what: str, error: type[Exception] = ValueError) -> str:
    """``value`` if it is one of ``choices``, else ``error``: ``where: unknown WHAT 'x' (expected one of (...))``."""
    if not isinstance(value, str) or value not in choices:
        raise error(f"{where}: unknown {what} {show(value)} (expected one of {tuple(choices)})")
    return str(value)


def check_params(value: Any, names: Collection[str], where: str, what: str,
                 error: type[Exception] = ValueError) -> dict[str, float]:
    """A table of positive numbers keyed by some of ``names`` (a robot model's ``param_names``).

    Raises ``error`` naming the key: ``WHERE.L: must be > 0, got -1``, ``WHERE.Q: unknown
    parameter of WHAT (known: L)``; returns the values as floats, in the order given.
    """
    table = check(value, "table", where, error)
    out = {}
    for key, v in table.items():
        if key not in names:
            known = ", ".join(names) or "none"
            raise error(f"{where}.{key}: unknown parameter of {what} (known: {known})")
        out[str(key)] = check(v, "positive", f"{where}.{key}", error)
    return out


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


def check_name(value: Any, where: str, error: type[Exception] = ValueError) -> str:
    """``value`` if it is a safe name (:data:`NAME_PATTERN`, at most :data:`MAX_NAME` characters).

    Robot, scenario and study names become file and array names; anything else (a ``/``, a
    NUL, ``..``, a leading ``.``, an empty or a 100k-character name) is rejected here.
    """
    if not isinstance(value, str):
        raise error(f"{where}: expected a string, got {show(value)}")
    if len(value) > MAX_NAME:
        raise error(f"{where}: at most {MAX_NAME} characters, got {len(value)}")
    if not NAME_PATTERN.fullmatch(value):
        raise error(f"{where}: use letters, digits, '_', '-' and '.' (not first) only, got {show(value)}")
    return value


def name_from(source: str, fallback: str = "scenario") -> str:
    """A safe name made of the stem of the file ``source`` (the name of a file that gives none)."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(source).stem).lstrip(".")[:MAX_NAME]
    return stem or fallback


def depth(data: Any) -> int:
    """Nesting depth of tables and lists (a scalar is 0), computed without recursion."""
    deepest, todo = 0, [(data, 0)]
    while todo:
        node, level = todo.pop()
        children = node.values() if isinstance(node, dict) else node if isinstance(node, list) else None
        if children is None:
            deepest = max(deepest, level)
            continue
        deepest = max(deepest, level + 1)
        if level + 1 > MAX_DEPTH:
            return level + 1
        todo.extend((c, level + 1) for c in children)
    return deepest


def parse_toml(text: str, source: str, error: type[Exception] = ValueError) -> dict[str, Any]:
    """``tomllib.loads(text)``, with every failure one line naming ``source``.

    Invalid TOML, nesting deeper than :data:`MAX_DEPTH` (tomllib recurses: 1000 nested
    arrays raise ``RecursionError``) and text over :data:`MAX_FILE_BYTES` are rejected.
    """
    if len(text) > MAX_FILE_BYTES:
        raise error(f"{source}: larger than {MAX_FILE_BYTES} characters")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{source}: invalid TOML: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise error(f"{source}: nested deeper than {MAX_DEPTH} tables or arrays") from None
    if depth(data) > MAX_DEPTH:
        raise error(f"{source}: nested deeper than {MAX_DEPTH} tables or arrays")
    return data


def read_toml(path: str | Path, error: type[Exception] = ValueError) -> dict[str, Any]:
    """The parsed TOML file ``path``: a regular file of at most :data:`MAX_FILE_BYTES`, UTF-8.

    ``/dev/zero``, a FIFO, a directory or a socket is refused without reading (the file is
    opened non-blocking and checked with ``fstat``, so a FIFO swapped in after a check does
    not block either); every problem is ``error`` with one line naming the file.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{path}: not a regular file")
        if info.st_size > MAX_FILE_BYTES:
            raise error(f"{path}: larger than {MAX_FILE_BYTES} bytes ({info.st_size})")
        with os.fdopen(fd, "rb", closefd=False) as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror}") from None
    finally:
        os.close(fd)
    if len(raw) > MAX_FILE_BYTES:
        raise error(f"{path}: larger than {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}: {raw[exc.start:exc.start + 1]!r})") from None
    return parse_toml(text, str(path), error)


def available_memory() -> int:
    """Bytes of memory available now (``MemAvailable`` of ``/proc/meminfo``, else physical memory)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 * 10**9  # unknown: assume a small machine


def memory_limit(override_gb: float | None = None) -> float:
    """The memory a run may take, bytes: ``override_gb`` (a scenario's ``max_memory_gb``), else
    the environment variable ``FLATSIM_MAX_MEMORY_GB``, else half of the available memory."""
    if override_gb is not None:
        return float(override_gb) * 1e9
    text = os.environ.get(MEMORY_ENV)
    if text is not None:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{MEMORY_ENV}: expected a number of GB > 0, got {show(text)}")
        return value * 1e9
    return available_memory() / 2


def check_memory(estimate: float, what: str, override_gb: float | None = None) -> None:
    """Raise :class:`ResourceError` if ``estimate`` bytes exceed :func:`memory_limit`.

    ``what`` names the cause in the message, e.g. ``scenario: duration / dt = 1.5e+13 steps``.
    """
    limit = memory_limit(override_gb)
    if estimate > limit:
        raise ResourceError(f"{what} would need about {estimate / 1e9:.3g} GB, more than the limit of "
                            f"{limit / 1e9:.3g} GB (raise it with max_memory_gb in the scenario or {MEMORY_ENV})")
