"""Safe output, unit by unit, against what each guarantee says (issue 18, mutation shard of ``flatsim/io.py``).

The README's "What is atomic" promises, stated on the functions directly and without a
simulation: a file is the old one or the complete new one, a directory is swapped whole,
a lock names its holder, names stay inside the output directory. Expected names and
messages are the documented ones; hashes are recomputed here with :mod:`hashlib`.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import hashlib
import json
import os
from pathlib import Path

import pytest

from flatsim import io


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:10]


# ---------------------------------------------------------------- files

def test_write_atomic_writes_beside_the_target_then_renames(tmp_path):
    path = tmp_path / "deep" / "er" / "a.json"  # missing parents are created
    seen: list[Path] = []

    def writer(p: Path) -> None:
        seen.append(p)
        assert not path.exists()  # nothing visible before the rename
        p.write_text("new")

    io.write_atomic(path, writer)
    assert path.read_text() == "new"
    assert seen[0].parent == path.parent and seen[0].name.startswith(".a.json.") and seen[0].suffix == ".json"
    assert (path.stat().st_mode & 0o777) == 0o644  # mkstemp's 0600 widened to a normal file's mode
    assert sorted(p.name for p in path.parent.iterdir()) == ["a.json"]


@pytest.mark.parametrize("exc", [OSError("disk full"), KeyboardInterrupt()])
def test_write_atomic_failure_keeps_the_old_file_and_no_temporary(tmp_path, exc):
    path = tmp_path / "a.txt"
    path.write_text("old")

    def fail(p: Path) -> None:
        p.write_text("partial")
        raise exc

    with pytest.raises(type(exc)):
        io.write_atomic(path, fail)
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_write_atomic_failure_when_the_writer_removed_its_temporary(tmp_path):
    def gone(p: Path) -> None:
        p.unlink()
        raise RuntimeError("writer failed")

    with pytest.raises(RuntimeError, match="^writer failed$"):  # not a FileNotFoundError from the cleanup
        io.write_atomic(tmp_path / "a.txt", gone)
    assert list(tmp_path.iterdir()) == []


def test_write_text_is_utf8_and_write_json_is_indented_with_a_newline(tmp_path):
    io.write_text(tmp_path / "t.md", "phi = \u03c0")
    assert (tmp_path / "t.md").read_bytes() == b"phi = \xcf\x80"
    io.write_json(tmp_path / "m.json", {"a": [1, 2]})
    assert (tmp_path / "m.json").read_text() == '{\n  "a": [\n    1,\n    2\n  ]\n}\n'
    with pytest.raises(ValueError):
        io.write_json(tmp_path / "m.json", {"a": float("nan")})
    assert json.loads((tmp_path / "m.json").read_text()) == {"a": [1, 2]}


# ---------------------------------------------------------------- names

@pytest.mark.parametrize("name", ["a", "follower1", "R2.d2+x_y-z", "9" * 64])
def test_safe_names_are_returned_unchanged(name):
    assert io.check_name(name, "robot") == name


@pytest.mark.parametrize(("name", "message"), [
    (7, "robot: expected a string, got int"),
    ("x" * 65, "robot: name of 65 characters, at most 64 allowed"),
    ("", "robot: name '' may hold only letters, digits and _ . + - (starting with a letter or digit)"),
    (".hidden", "robot: name '.hidden' may hold only letters, digits and _ . + - (starting with a letter or digit)"),
    ("a/b", "robot: name 'a/b' may hold only letters, digits and _ . + - (starting with a letter or digit)"),
    ("a b", "robot: name 'a b' may hold only letters, digits and _ . + - (starting with a letter or digit)"),
    ("_a", "robot: name '_a' may hold only letters, digits and _ . + - (starting with a letter or digit)"),
])
def test_unsafe_names_are_refused_naming_the_field(name, message):
    with pytest.raises(ValueError) as err:
        io.check_name(name, "robot")
    assert str(err.value) == message


def test_long_unsafe_name_is_shown_cut_at_40_characters():
    with pytest.raises(ValueError, match=r"^scenario: name '" + "/" * 40 + "' may"):
        io.check_name("/" * 50, "scenario")


@pytest.mark.parametrize("text", ["metrics.json", "follower1.png", "a" * 100, "x-y_z+1.tar", "Follower1.PNG"])
def test_safe_filenames_are_kept(text):
    assert io.safe_filename(text) == text


@pytest.mark.parametrize(("text", "expected"), [
    ("a/b.png", "a_b-{}.png"),            # separator replaced, extension kept, hash of the original
    ("..hidden", "hidden-{}"),            # leading dots stripped; 'hidden' is too long to be an extension
    ("-x.md", "x-{}.md"),
    ("", "unnamed-{}"),
    ("/.png", "_-{}.png"),
    ("a b.toolong", "a_b.toolong-{}"),    # an extension is 1 to 5 letters or digits; dots are kept
    ("a b.PNG", "a_b-{}.PNG"),            # upper-case extensions too
    ("X/y.png", "X_y-{}.png"),            # only dots and dashes are stripped from the front
])
def test_unsafe_filenames_are_cleaned_and_hashed(text, expected):
    assert io.safe_filename(text) == expected.format(_digest(text))


def test_a_name_with_an_undecodable_byte_still_gets_a_file_name():
    text = "robot\udcff.png"  # os.fsdecode of the byte 0xff: a lone surrogate
    digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:10]
    assert io.safe_filename(text) == f"robot_-{digest}.png"


def test_long_filenames_are_cut_to_max_len_with_their_extension():
    text = "a" * 150 + ".png"
    got = io.safe_filename(text)
    assert got == "a" * 85 + "-" + _digest(text) + ".png" and len(got) == 100
    assert io.safe_filename("b" * 101) == "b" * 89 + "-" + _digest("b" * 101)
    assert io.safe_filename("c" * 30, max_len=20) == "c" * 9 + "-" + _digest("c" * 30)
    assert io.safe_filename("c" * 20, max_len=20) == "c" * 20


def test_confined_keeps_names_inside_and_refuses_a_link_out(tmp_path):
    assert io.confined(tmp_path, "a/../../b.png") == tmp_path / ("a_.._.._b-" + _digest("a/../../b.png") + ".png")
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    root = tmp_path / "root"
    root.mkdir()
    name = "f" * 44 + ".png"
    (root / name).symlink_to(outside / "f.png")
    with pytest.raises(ValueError) as err:
        io.confined(root, name)
    assert str(err.value) == f"output: file name {'f' * 40!r} leaves the output directory {root}"


# ---------------------------------------------------------------- output directories

@pytest.mark.parametrize(("path", "message"), [
    ("", "--out: not a usable path: ''"),
    ("a\0b", "--out: not a usable path: 'a\\x00b'"),
    ("/", "--out: refusing to replace / (choose a folder of its own, e.g. results/NAME)"),
])
def test_unusable_output_paths(path, message):
    with pytest.raises(ValueError) as err:
        io.check_path(path, "--out", directory=True)
    assert str(err.value) == message


def test_check_path_kinds_home_and_parents(tmp_path, monkeypatch):
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(ValueError) as err:
        io.check_path(f, "--out", directory=True)
    assert str(err.value) == f"--out: {f} exists and is not a directory"
    assert io.check_path(f, "--json", directory=False) == f  # a file may replace a file
    with pytest.raises(ValueError) as err:
        io.check_path(tmp_path, "--json", directory=False)
    assert str(err.value) == f"--json: {tmp_path} is a directory, expected a file name"
    assert io.check_path(tmp_path / "new" / "deeper", "--out", directory=True) == tmp_path / "new" / "deeper"
    with pytest.raises(ValueError) as err:
        io.check_path(f / "sub" / "x", "--out", directory=True)
    assert str(err.value) == f"--out: cannot create {f / 'sub' / 'x'}: {f} is not a writable directory"
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    with pytest.raises(ValueError, match="^--out: refusing to replace "):
        io.check_path(home, "--out", directory=True)
    assert io.check_path("~/res", "--out", directory=True) == home / "res"  # ~ expanded, then resolved
    assert io.check_path(home / "res", "--out", directory=True) == home / "res"  # inside home is fine


def test_check_path_refuses_an_unwritable_ancestor(tmp_path, monkeypatch):
    monkeypatch.setattr(io.os, "access", lambda p, mode: mode != os.W_OK | os.X_OK)
    with pytest.raises(ValueError) as err:
        io.check_path(tmp_path / "a" / "b", "--out", directory=True)
    assert str(err.value) == f"--out: cannot create {tmp_path / 'a' / 'b'}: {tmp_path} is not a writable directory"


def test_output_dir_may_hold_only_result_files(tmp_path):
    out = tmp_path / "res"
    out.mkdir()
    for name in ("metrics.json", "timeseries.npz", "REPORT.md", "x.png", "formation.gif", "a.b.mp4"):
        (out / name).write_text("")
    assert io.check_output_dir(out) == out
    (out / "sub.png").mkdir()  # a directory is never a result file
    for name in ("notes.txt", "metrics.json.bak", "zz"):
        (out / name).write_text("")
    with pytest.raises(ValueError) as err:
        io.check_output_dir(out, "--dir")
    assert str(err.value) == (f"--dir: {out} holds metrics.json.bak, notes.txt, sub.png and 1 more, not written by "
                              "flatsim; the result folder is replaced as a whole, so choose a new or empty folder")
    (out / "zz").unlink()
    with pytest.raises(ValueError, match=r"^--out: .* holds metrics.json.bak, notes.txt, sub.png, not written"):
        io.check_output_dir(out)


def test_lock_names_its_holder_and_is_reentrant(tmp_path):
    out = tmp_path / "res"
    assert io.lock_path(out) == tmp_path / ".res.lock"
    with io.output_lock(out) as held:
        assert held == tmp_path / ".res.lock" and held.read_text() == f"{os.getpid()}\n"
        with io.output_lock(out) as again:  # nested: a no-op
            assert again == held
        assert held in io._HELD  # the inner exit did not release it
    assert io._HELD == {}
    with open(tmp_path / ".res.lock", "w") as fh:  # another holder (its own open file): the lock is taken
        fh.write("4242\n")
        fh.flush()
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(ValueError) as err, io.output_lock(out, "--into"):
            pass
        assert str(err.value) == (f"--into: {out} is being written by another flatsim run (PID 4242); "
                                  "wait for it or choose another --into")
        fh.truncate(0)
        with pytest.raises(ValueError, match=r"\(PID unknown\)"), io.output_lock(out):
            pass
    with io.output_lock(out):  # released with its holder's file
        pass


def test_glob_escape():
    assert io.glob_escape("a*b?[c]") == "a[*]b[?][[]c]"
    assert io.glob_escape("plain") == "plain"


def test_clean_stale_removes_leftovers_and_restores_a_missing_result(tmp_path):
    out = tmp_path / "r[1]"  # glob metacharacters in the name
    out.mkdir()
    for name in (".r[1].tmp-11", ".r[1].old-12", ".r[1]x.tmp-13", ".other.tmp-1"):
        (tmp_path / name).mkdir()
    removed = io.clean_stale(out)
    assert sorted(p.name for p in removed) == [".r[1].old-12", ".r[1].tmp-11"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [".other.tmp-1", ".r[1]x.tmp-13", "r[1]"]
    out.rmdir()
    (tmp_path / ".r[1].old-1").mkdir()
    (tmp_path / ".r[1].old-2").mkdir()
    (tmp_path / ".r[1].old-2" / "metrics.json").write_text("kept")
    assert [p.name for p in io.clean_stale(out)] == [".r[1].old-1"]
    assert (out / "metrics.json").read_text() == "kept"  # the last old copy put back
    assert io.clean_stale(tmp_path / "missing" / "res") == []


def test_staged_directory_replaces_whole_with_directory_mode(tmp_path):
    out = tmp_path / "res"
    out.mkdir()
    (out / "REPORT.md").write_text("old")
    with io.staged_directory(out) as stage:
        assert stage == tmp_path / f".res.tmp-{os.getpid()}" and list(stage.iterdir()) == []
        assert (stage.stat().st_mode & 0o777) == 0o700
        (stage / "metrics.json").write_text("new")
    assert [p.name for p in out.iterdir()] == ["metrics.json"] and (out / "metrics.json").read_text() == "new"
    assert (out.stat().st_mode & 0o777) == 0o755
    assert sorted(p.name for p in tmp_path.iterdir()) == [".res.lock", "res"]
    (tmp_path / "x.txt").write_text("")
    with pytest.raises(ValueError, match="^--to: "), io.staged_directory(tmp_path / "x.txt" / "y", "--to"):
        pass


@pytest.mark.parametrize("exchange", [True, False])
def test_replace_directory_leaves_the_old_one_in_stage(tmp_path, monkeypatch, exchange):
    if not exchange:
        monkeypatch.setattr(io, "_exchange", lambda a, b: False)
    stage, target = tmp_path / "stage", tmp_path / "target"
    stage.mkdir()
    (stage / "new").write_text("")
    target.mkdir()
    (target / "old").write_text("")
    io.replace_directory(stage, target)
    assert [p.name for p in target.iterdir()] == ["new"] and [p.name for p in stage.iterdir()] == ["old"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stage", "target"]
    fresh = tmp_path / "fresh"
    io.replace_directory(stage, fresh)  # no target: a plain rename
    assert [p.name for p in fresh.iterdir()] == ["old"] and not stage.exists()


def test_exchange_swaps_two_directories(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "in_a").write_text("")
    assert io._exchange(a, b) is True
    assert [p.name for p in b.iterdir()] == ["in_a"] and list(a.iterdir()) == []
    ctypes.set_errno(0)  # the errno read must be the call's own, not a stale one
    with pytest.raises(OSError) as err:
        io._exchange(a, tmp_path / "missing")
    assert err.value.errno == errno.ENOENT and err.value.filename == str(tmp_path / "missing")
    assert err.value.strerror == os.strerror(errno.ENOENT)
    (b / "sub").mkdir()
    assert io._exchange(b, b / "sub") is False  # EINVAL (a directory into itself): left to the fallback


def test_exchange_resolves_relative_paths_from_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("a").mkdir()
    Path("b").mkdir()
    (Path("a") / "in_a").write_text("")
    assert io._exchange(Path("a"), Path("b")) is True and (tmp_path / "b" / "in_a").exists()


def test_exchange_is_false_without_renameat2(monkeypatch):
    def no_libc(*args, **kwargs):
        raise OSError("no libc")

    monkeypatch.setattr(io.ctypes, "CDLL", no_libc)
    assert io._exchange(Path("/nonexistent/a"), Path("/nonexistent/b")) is False
