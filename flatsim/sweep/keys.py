"""Dotted keys into a scenario mapping (``followers[*].pid.kp_x``): parse, set, scale, apply."""

from __future__ import annotations

import copy
import math
import re
from typing import Any

from flatsim.schema import is_number, show
from flatsim.sweep.spec import SweepError, Vary

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*|\*)((?:\[(?:\d+|\*)\])*)")


def parse_key(key: str, where: str = "key") -> tuple[str | int, ...]:
    """``"followers[*].pid.kp_x"`` -> ``("followers", "*", "pid", "kp_x")``.

    Segments are names or ``*`` (every key of a table) separated by dots, each followed by
    any number of ``[i]`` (list index) or ``[*]`` (every element).
    """
    path: list[str | int] = []
    for part in key.split("."):
        m = _SEGMENT.fullmatch(part)
        if not m:
            raise SweepError(f"{where}: malformed key {key!r} (expected e.g. 'control.epsilon' or "
                             "'followers[0].pid.kp_x')")
        path.append(m.group(1))
        path.extend("*" if i == "*" else int(i) for i in re.findall(r"\[(\d+|\*)\]", m.group(2)))
    return tuple(path)


def _targets(mapping: Any, path: tuple, create: bool, key: str) -> list[tuple[Any, Any]]:
    """Every ``(container, key)`` that ``path`` names in ``mapping``; creates missing tables
    on the way when ``create`` (the last segment may be missing)."""
    here: list[Any] = [mapping]
    for depth, seg in enumerate(path):
        last = depth == len(path) - 1
        out: list[tuple[Any, Any]] = []
        for node in here:
            if seg == "*":
                if isinstance(node, dict):
                    out.extend((node, k) for k in node)
                elif isinstance(node, list):
                    out.extend((node, i) for i in range(len(node)))
                else:
                    raise SweepError(f"{key}: '*' needs a table or a list, found {show(node)}")
            elif isinstance(seg, int):
                if not isinstance(node, list):
                    raise SweepError(f"{key}: [{seg}] needs a list, found {show(node)}")
                if seg >= len(node):
                    raise SweepError(f"{key}: index [{seg}] out of range (the list has {len(node)} items)")
                out.append((node, seg))
            else:
                if not isinstance(node, dict):
                    raise SweepError(f"{key}: {seg!r} needs a table, found {show(node)}")
                if seg not in node:
                    if not create:
                        raise SweepError(f"{key}: no key {seg!r} in the scenario (it has {sorted(node)})")
                    if not last:
                        node[seg] = {}
                out.append((node, seg))
        if not out:
            raise SweepError(f"{key}: matches nothing in the scenario")
        here = [c[k] for c, k in out] if not last else here
        if last:
            return out
    raise AssertionError(path)


def set_key(mapping: dict, key: str, value: Any) -> None:
    """Set ``key`` (dotted, wildcards allowed) to ``value``; a table value merges into an
    existing table, key by key (its keys may be dotted too)."""
    for container, k in _targets(mapping, parse_key(key, key), create=True, key=key):
        current = container[k] if (isinstance(container, list) or k in container) else None
        if isinstance(value, dict) and isinstance(current, dict):
            for sub, v in value.items():
                set_key(current, sub, v)
        else:
            container[k] = copy.deepcopy(value)


def scale_key(mapping: dict, key: str, factor: float) -> None:
    """Multiply the number (or every number of the list) at ``key`` by ``factor``."""
    for container, k in _targets(mapping, parse_key(key, key), create=False, key=key):
        value = container[k]
        if isinstance(value, list) and all(is_number(v) for v in value):
            container[k] = [v * factor for v in value]
        elif is_number(value):
            container[k] = value * factor
        else:
            raise SweepError(f"{key}: scale needs a number or a list of numbers, found {show(value)}")


def apply(mapping: dict, overrides: dict, where: str) -> None:
    """Apply an override table (dotted keys or nested tables) to ``mapping``, in place."""
    for key, value in overrides.items():
        try:
            set_key(mapping, key, value)
        except SweepError as exc:
            raise SweepError(f"{where}.{exc}") from None


def apply_vary(mapping: dict, vary: Vary, value: Any, where: str) -> None:
    """Apply one varied parameter at ``value`` to ``mapping``, in place."""
    try:
        for key, exponent in zip(vary.keys, vary.exponents, strict=True):
            if vary.op == "scale":
                try:
                    factor = float(value) ** exponent
                except (OverflowError, ZeroDivisionError):
                    factor = math.inf
                if not math.isfinite(factor):
                    raise SweepError(f"{value!r} ** {exponent} is not a finite scale factor")
                scale_key(mapping, key, factor)
            elif vary.unit is not None:
                set_key(mapping, key, [float(value) * u for u in vary.unit])
            else:
                set_key(mapping, key, value)
    except SweepError as exc:
        raise SweepError(f"{where}.key: {exc}") from None
