"""flatsim.schema: the one TOML validator (kinds, unknown keys, the caller's error, one line)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pytest

from flatsim.schema import Table, check, choose, default_of


class MyError(ValueError):
    pass


@pytest.mark.parametrize(
    ("value", "kind", "message"),
    [
        ("x", "number", "f: expected a finite number, got 'x'"),
        (True, "number", "f: expected a finite number, got True"),
        (math.inf, "positive", "f: expected a finite number, got inf"),
        (0, "positive", "f: must be > 0, got 0"),
        (-1e-9, "nonneg", "f: must be >= 0, got -1e-09"),
        (1.5, "int", "f: expected a whole number >= 0, got 1.5"),
        (0, "count", "f: expected a whole number >= 1, got 0"),
        (3, "str", "f: expected a string, got 3"),
        ([1, 2], "pose", "f: expected [x, y, theta], got [1, 2]"),
        ([1, "a"], "point", "f[1]: expected a finite number, got 'a'"),
        ([], "strlist", "f: expected a non-empty list of strings, got []"),
        (["a", 1], "strlist", "f[1]: expected a string, got 1"),
        ([1.0, None], "scalars", "f[1]: expected a number or a string, got None"),
        ([1], "table", "f: expected a table, got [1]"),
        ("y" * 100, "number", "f: expected a finite number, got '" + "y" * 56 + "..."),
    ],
)
def test_kinds_reject_with_one_line_naming_the_field(value, kind, message):
    with pytest.raises(MyError) as info:
        check(value, kind, "f", MyError)
    assert str(info.value) == message and "\n" not in str(info.value)


def test_kinds_convert():
    assert check(2, "number", "f") == 2.0 and isinstance(check(2, "number", "f"), float)
    assert check(3.0, "count", "f") == 3 and isinstance(check(3.0, "count", "f"), int)
    assert check([0, 1, 2], "pose", "f") == (0.0, 1.0, 2.0)
    assert check([1, "a"], "scalars", "f") == (1.0, "a")
    assert check(0, "nonneg", "f") == 0.0


def test_table_records_used_keys_and_rejects_the_rest():
    t = Table({"a": 1, "b": {"c": 2}, "typo": 0}, "top", MyError)
    assert t.get("a", "positive") == 1.0
    assert t.get("missing", "str", "dflt") == "dflt"
    sub = t.table("b")
    assert sub.where == "top.b" and sub.get("c", "int") == 2
    sub.done()
    with pytest.raises(MyError, match=r"^top.typo: unknown key \(expected one of \['a', 'b', 'missing'\]\)$"):
        t.done()
    with pytest.raises(MyError, match="^top.x: required field is missing$"):
        t.get("x", "number", required=True)
    with pytest.raises(MyError, match="^top.b: expected a table, got 3$"):
        Table({"b": 3}, "top", MyError).table("b")


def test_choices_name_the_field_and_the_options():
    with pytest.raises(MyError, match=r"^w.mode: unknown mode 'z' \(expected one of \('x', 'y'\)\)$"):
        Table({"mode": "z"}, "w", MyError).choice("mode", ("x", "y"), "mode", "x")
    assert choose("y", {"x": 1, "y": 2}, "w", "thing") == "y"  # a registry (dict) works as the choices


def test_default_of_reads_the_dataclass_field():
    @dataclass
    class D:
        a: int
        b: float = 0.5
        c: list = field(default_factory=lambda: [1])

    assert default_of(D, "b") == 0.5 and default_of(D, "c") == [1]
    with pytest.raises(AssertionError):
        default_of(D, "a")
