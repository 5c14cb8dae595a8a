"""flatsim.schema: the one TOML validator (kinds, unknown keys, the caller's error, one line)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import pytest

from flatsim.schema import (
    MAX_DEPTH,
    MAX_FILE_BYTES,
    ResourceError,
    Table,
    available_memory,
    check,
    check_memory,
    check_name,
    choose,
    default_of,
    depth,
    memory_limit,
    name_from,
    parse_toml,
    read_toml,
)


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


# ----------------------------------------------------------------------------- inputs that must not break (issue 15)


@pytest.mark.parametrize(
    ("value", "kind", "message"),
    [
        (1e308, "number", "f: magnitude must be <= 1e+09, got 1e+308"),
        (10**400, "positive", "f: magnitude must be <= 1e+09, got 1000000000"),  # no OverflowError
        (2**63, "int", "f: magnitude must be <= 9.22337e+18, got 9223372036854775808"),
        ([1.0, 1e300], "scalars", "f[1]: magnitude must be <= 1e+09, got 1e+300"),
    ],
)
def test_numbers_are_bounded(value, kind, message):
    with pytest.raises(MyError) as info:
        check(value, kind, "f", MyError)
    assert str(info.value).startswith(message) and "\n" not in str(info.value)
    assert check(1e9, "number", "f") == 1e9 and check(2**63 - 1, "int", "f") == 2**63 - 1  # the bounds themselves


@pytest.mark.parametrize("name", ["a/../../../escaped", "../x", ".hidden", "", "a\x00b", "x" * 65, "a b", "é", 3])
def test_unsafe_names_are_rejected(name):
    with pytest.raises(MyError) as info:
        check_name(name, "robot.name", MyError)
    assert str(info.value).startswith("robot.name: ") and "\n" not in str(info.value)


def test_safe_names_pass_and_file_stems_are_made_safe():
    for name in ("follower1", "a.b-c_D", "x" * 64, "9"):
        assert check_name(name, "n") == name
    assert name_from("dir/my scenario.toml") == "my_scenario" and name_from("/x/..toml") == "scenario"
    assert name_from("/x/" + "é" * 100 + ".toml") == "_" * 64


def test_read_toml_refuses_devices_fifos_folders_big_and_non_utf8_files(tmp_path):
    for path in ("/dev/zero", str(tmp_path)):
        with pytest.raises(MyError, match=f"^{path}: not a regular file$"):
            read_toml(path, MyError)
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # nobody writes: a blocking open or read would hang the test
    with pytest.raises(MyError, match="fifo.toml: not a regular file$"):
        read_toml(fifo, MyError)
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * MAX_FILE_BYTES + "\n")
    with pytest.raises(MyError, match=f"big.toml: larger than {MAX_FILE_BYTES} bytes"):
        read_toml(big, MyError)
    latin = tmp_path / "latin.toml"
    latin.write_bytes('name = "Müller"\n'.encode("latin-1"))
    with pytest.raises(MyError, match=r"latin.toml: not UTF-8 text \(byte 9: b'\\xfc'\)$"):
        read_toml(latin, MyError)
    with pytest.raises(MyError, match="missing.toml: cannot read: No such file or directory$"):
        read_toml(tmp_path / "missing.toml", MyError)


@pytest.mark.parametrize("levels", [MAX_DEPTH + 1, 330, 1000])
def test_deep_nesting_is_one_line_naming_the_file(levels):
    text = "x = " + "[" * levels + "]" * levels + "\n"
    with pytest.raises(MyError) as info:
        parse_toml(text, "deep.toml", MyError)
    assert str(info.value) == f"deep.toml: nested deeper than {MAX_DEPTH} tables or arrays"
    assert depth({"a": [[1]]}) == 3 and parse_toml("x = " + "[" * 5 + "]" * 5, "ok", MyError)


def test_memory_limit_from_the_environment_and_the_override(monkeypatch):
    monkeypatch.setenv("FLATSIM_MAX_MEMORY_GB", "2")
    assert memory_limit() == 2e9 and memory_limit(override_gb=5.0) == 5e9
    with pytest.raises(ResourceError, match=r"^x would need about 3 GB, more than the limit of 2 GB"):
        check_memory(3e9, "x")
    check_memory(1.9e9, "x")
    monkeypatch.setenv("FLATSIM_MAX_MEMORY_GB", "-1")
    with pytest.raises(ValueError, match="^FLATSIM_MAX_MEMORY_GB: expected a number of GB > 0, got '-1'$"):
        memory_limit()
    monkeypatch.delenv("FLATSIM_MAX_MEMORY_GB")
    assert memory_limit() == available_memory() / 2
    assert not issubclass(ResourceError, ValueError)  # the CLI's exit 3, not bad input's 2
