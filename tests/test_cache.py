"""flatsim.compiled: the compile cache verifies what it loads and falls back to CasADi's VM.

Small functions ``k sin(x) + c`` compile in well under a second; their values are checked
against ``math.sin``, so a library of another key (another ``k``) shows as a wrong number.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import stat
import sys
import time
from pathlib import Path

import casadi as ca
import pytest

from flatsim import compiled

X = 0.5


def functions(k: float) -> list[ca.Function]:
    x = ca.SX.sym("x")
    return [ca.Function("f", [x], [k * ca.sin(x)]), ca.Function("g", [x], [k * ca.sin(x) + 1.0])]


def check_values(fs: list[ca.Function], k: float) -> None:
    assert float(fs[0](X)) == pytest.approx(k * math.sin(X), abs=1e-15)
    assert float(fs[1](X)) == pytest.approx(k * math.sin(X) + 1.0, abs=1e-15)


def is_external(fs: list[ca.Function]) -> bool:
    return all(f.class_name() == "External" for f in fs)


def libraries(directory: Path) -> list[Path]:
    return sorted(directory.glob("*.so"))


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    for name in ("CC", "FLATSIM_NO_COMPILE", "FLATSIM_QUIET"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("FLATSIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(compiled, "_WARNED", set())
    return tmp_path / "cache"


def stderr_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return capsys.readouterr().err.splitlines()


def test_compiles_once_into_a_private_verified_cache(cache: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fs = compiled.maybe_compile(functions(2.0), None, team_size=7)
    assert is_external(fs)
    check_values(fs, 2.0)
    lines = stderr_lines(capsys)
    assert lines == [f"compiling the C backend for a 7-robot team (2 functions), cached in {cache}"]
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700
    (lib,) = libraries(cache)
    meta = json.loads(lib.with_suffix(".json").read_text())
    assert meta["sha256"] == hashlib.sha256(lib.read_bytes()).hexdigest()
    assert meta["size"] == lib.stat().st_size and lib.stem.endswith("_" + meta["key"])
    assert not stat.S_IMODE(lib.stat().st_mode) & 0o077
    check_values(compiled.maybe_compile(functions(2.0), None), 2.0)
    assert stderr_lines(capsys) == []  # second time: loaded, nothing said
    assert libraries(cache) == [lib]


def test_quiet_silences_the_compiling_line(cache: Path, capsys: pytest.CaptureFixture[str],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLATSIM_QUIET", "1")
    check_values(compiled.maybe_compile(functions(2.0), None), 2.0)
    assert stderr_lines(capsys) == []


def corrupt(lib: Path, how: str) -> None:
    data = lib.read_bytes()
    if how == "truncated":  # loading this one kills the process with SIGBUS
        lib.write_bytes(data[: len(data) // 4])
    elif how == "empty":
        lib.write_bytes(b"")
    elif how == "random":
        lib.write_bytes(os.urandom(len(data)))
    elif how == "one byte":
        lib.write_bytes(data[:100] + bytes([data[100] ^ 1]) + data[101:])
    elif how == "no sidecar":
        lib.with_suffix(".json").unlink()


@pytest.mark.parametrize("how", ["truncated", "empty", "random", "one byte", "no sidecar"])
def test_a_damaged_library_is_rejected_and_rebuilt(cache: Path, capsys: pytest.CaptureFixture[str],
                                                   how: str) -> None:
    compiled.maybe_compile(functions(2.0), None)
    (lib,) = libraries(cache)
    good = lib.read_bytes()
    corrupt(lib, how)
    capsys.readouterr()
    fs = compiled.maybe_compile(functions(2.0), None)
    assert is_external(fs)
    check_values(fs, 2.0)
    warnings = [line for line in stderr_lines(capsys) if line.startswith("warning:")]
    assert len(warnings) == 1 and f"cached library {lib} rejected" in warnings[0] and "rebuilding" in warnings[0]
    assert len(lib.read_bytes()) == len(good)  # rebuilt: the same compiler gives the same size
    meta = json.loads(lib.with_suffix(".json").read_text())
    assert meta["sha256"] == hashlib.sha256(lib.read_bytes()).hexdigest()


@pytest.mark.parametrize("with_sidecar", [False, True])
def test_a_library_copied_under_another_key_gives_its_own_numbers_not_the_copy(
        cache: Path, capsys: pytest.CaptureFixture[str], with_sidecar: bool) -> None:
    compiled.maybe_compile(functions(2.0), None)
    (two,) = libraries(cache)
    compiled.maybe_compile(functions(3.0), None)
    (three,) = [p for p in libraries(cache) if p != two]
    three.write_bytes(two.read_bytes())  # same function names and signature, other numbers
    if with_sidecar:
        three.with_suffix(".json").write_text(two.with_suffix(".json").read_text())
    capsys.readouterr()
    fs = compiled.maybe_compile(functions(3.0), None)
    check_values(fs, 3.0)  # the copy would give 2 sin(x)
    (warning,) = [line for line in stderr_lines(capsys) if line.startswith("warning:")]
    assert "rejected" in warning


def test_a_planted_library_never_runs_its_constructor(cache: Path, tmp_path: Path) -> None:
    compiled.maybe_compile(functions(2.0), None)
    (lib,) = libraries(cache)
    marker = tmp_path / "constructor-ran"
    src = tmp_path / "planted.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void planted(void) '
                   f'{{ FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n')
    cc = compiled.compiler()
    assert cc is not None
    assert os.system(f"{cc} -shared -fPIC {src} -o {lib}") == 0
    side = lib.with_suffix(".json")  # a sidecar right but for the hash: only the hash tells
    side.write_text(json.dumps(json.loads(side.read_text()) | {"size": lib.stat().st_size}))
    check_values(compiled.maybe_compile(functions(2.0), None), 2.0)
    assert not marker.exists()


@pytest.mark.parametrize("target", ["library", "sidecar"])
def test_a_file_writable_by_others_is_refused(cache: Path, capsys: pytest.CaptureFixture[str], target: str) -> None:
    compiled.maybe_compile(functions(2.0), None)
    (lib,) = libraries(cache)
    path = lib if target == "library" else lib.with_suffix(".json")
    os.chmod(path, 0o666)
    capsys.readouterr()
    check_values(compiled.maybe_compile(functions(2.0), None), 2.0)
    (warning,) = [line for line in stderr_lines(capsys) if line.startswith("warning:")]
    assert "writable by others (mode 666)" in warning
    assert not stat.S_IMODE(lib.stat().st_mode) & 0o077


def test_a_cache_directory_writable_by_others_is_not_used(cache: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cache.mkdir()
    os.chmod(cache, 0o777)
    fs = compiled.maybe_compile(functions(2.0), None)
    assert not is_external(fs)
    check_values(fs, 2.0)
    assert stderr_lines(capsys) == [
        f"warning: cache directory {cache} is writable by others (mode 777): not used (chmod 700 it or set "
        "FLATSIM_CACHE); running in CasADi's virtual machine (same results, slower)"]
    assert libraries(cache) == []


def test_an_existing_cache_directory_is_made_private(cache: Path) -> None:
    cache.mkdir(mode=0o755)
    os.chmod(cache, 0o755)
    compiled.maybe_compile(functions(2.0), None)
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700


@pytest.mark.parametrize("cc", ["false", "no-such-compiler-flatsim"])
def test_an_unusable_compiler_falls_back_with_one_warning(cache: Path, capsys: pytest.CaptureFixture[str],
                                                          monkeypatch: pytest.MonkeyPatch, cc: str) -> None:
    monkeypatch.setenv("CC", cc)
    for _ in range(2):  # the same warning is said once per process
        fs = compiled.maybe_compile(functions(2.0), None)
        assert not is_external(fs)
        check_values(fs, 2.0)
    (line,) = stderr_lines(capsys)
    assert line.startswith("warning: C compiler ") and line.endswith("running in CasADi's virtual machine "
                                                                     "(same results, slower)")
    assert not cache.exists() or libraries(cache) == []
    with pytest.raises(compiled.CompileError, match="C compiler"):
        compiled.maybe_compile(functions(2.0), True)  # required: an error, not a silent VM


def test_a_compiler_that_fails_falls_back(cache: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    broken = tmp_path / "brokencc"
    broken.write_text('#!/bin/sh\nif [ "$1" = --version ]; then echo "broken 1.0"; exit 0; fi\n'
                      'echo "broken: internal error" >&2; exit 1\n')
    broken.chmod(0o755)
    monkeypatch.setenv("CC", str(broken))
    fs = compiled.maybe_compile(functions(2.0), None)
    check_values(fs, 2.0)
    warnings = [line for line in stderr_lines(capsys) if line.startswith("warning:")]
    assert warnings == [f"warning: C compilation with {broken} failed: broken: internal error; running in "
                        "CasADi's virtual machine (same results, slower)"]
    assert list(cache.glob("tmp*")) == []


def test_an_unusable_cache_directory_falls_back(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                monkeypatch: pytest.MonkeyPatch, cache: Path) -> None:
    afile = tmp_path / "a-file"
    afile.write_text("not a directory")
    monkeypatch.setenv("FLATSIM_CACHE", str(afile))
    check_values(compiled.maybe_compile(functions(2.0), None), 2.0)
    readonly = tmp_path / "read-only"
    readonly.mkdir(mode=0o500)
    os.chmod(readonly, 0o500)  # refused by its mode even when running as root
    monkeypatch.setenv("FLATSIM_CACHE", str(readonly))
    check_values(compiled.maybe_compile(functions(2.0), None), 2.0)
    assert stderr_lines(capsys) == [
        f"warning: cache directory {afile} is not a directory; running in CasADi's virtual machine (same results, "
        "slower)",
        f"compiling the C backend (2 functions), cached in {readonly}",
        f"warning: cache directory {readonly} is not writable (read-only); running in CasADi's virtual machine "
        "(same results, slower)"]
    assert list(readonly.iterdir()) == []


def test_no_compile_is_silent(cache: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLATSIM_NO_COMPILE", "1")
    fs = compiled.maybe_compile(functions(2.0), None)
    assert not is_external(fs) and stderr_lines(capsys) == []
    assert not is_external(compiled.maybe_compile(functions(2.0), False))


def fake_compiler(directory: Path, version: str) -> Path:
    """gcc under another ``--version`` text: what an upgrade of the compiler looks like to the cache."""
    path = directory / f"cc-{version}"
    path.write_text(f'#!/bin/sh\nif [ "$1" = --version ]; then echo "fakecc {version}"; exit 0; fi\nexec gcc "$@"\n')
    path.chmod(0o755)
    return path


def test_the_key_changes_with_the_compiler_version(cache: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    source = "double f(double x) { return x; }"
    assert compiled.cache_key(source, "gcc\ngcc 12.2.0") != compiled.cache_key(source, "gcc\ngcc 12.3.0")
    assert compiled.cache_key(source, "gcc\ngcc 12.2.0") != compiled.cache_key(source + " ", "gcc\ngcc 12.2.0")
    assert compiled.cache_key(source, "gcc\ngcc 12.2.0") == compiled.cache_key(source, "gcc\ngcc 12.2.0")
    names = []
    for version in ("1.0", "2.0"):
        monkeypatch.setenv("CC", str(fake_compiler(tmp_path, version)))
        check_values(compiled.maybe_compile(functions(2.0), None), 2.0)
        names.append({p.name for p in libraries(cache)})
        assert json.loads(sorted(cache.glob("*.json"), key=os.path.getmtime)[-1].read_text())["compiler"] \
            == f"fakecc {version}"
    assert len(names[0]) == 1 and len(names[1]) == 2
    assert sum(line.startswith("compiling") for line in stderr_lines(capsys)) == 2


def test_size_cap_keeps_the_most_recently_used(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(compiled, "MAX_LIBRARIES", 3)
    made = {}
    for k in (1.0, 2.0, 3.0):
        before = set(libraries(cache)) if cache.exists() else set()
        compiled.maybe_compile(functions(k), None)
        (made[k],) = set(libraries(cache)) - before
    now = time.time()
    for age, k in ((300, 1.0), (200, 2.0), (100, 3.0)):
        os.utime(made[k], (now - age, now - age))
    compiled.maybe_compile(functions(1.0), None)  # used again: now the most recent
    compiled.maybe_compile(functions(4.0), None)
    left = set(libraries(cache))
    assert len(left) == 3 and made[1.0] in left and made[3.0] in left and made[2.0] not in left
    assert not made[2.0].with_suffix(".json").exists()


def test_orphan_build_directories_of_dead_compiles_are_removed(cache: Path) -> None:
    cache.mkdir(mode=0o700)
    old, fresh, foreign = cache / "tmpdead", cache / "tmprunning", cache / "tmp-notes"
    for d, name in ((old, "flatsim_closed_loop.c"), (fresh, "flatsim_closed_loop.c"), (foreign, "notes.txt")):
        d.mkdir()
        (d / name).write_text("x")
    hour_ago = time.time() - 3600
    for d in (old, foreign):
        os.utime(d, (hour_ago, hour_ago))
    compiled.maybe_compile(functions(2.0), None)
    assert not old.exists() and fresh.exists() and foreign.exists()


def test_clear_and_info_touch_only_the_cache_files(cache: Path) -> None:
    assert compiled.cache_info() == {"directory": str(cache), "libraries": 0, "bytes": 0}
    compiled.maybe_compile(functions(2.0), None)
    compiled.maybe_compile(functions(3.0), None)
    (cache / "keep.txt").write_text("not ours")
    ours = [p for p in cache.iterdir() if p.name != "keep.txt"]
    assert len(ours) == 4
    assert compiled.cache_info() == {"directory": str(cache), "libraries": 2,
                                     "bytes": sum(p.stat().st_size for p in ours)}
    assert compiled.clear_cache() == 4
    assert [p.name for p in cache.iterdir()] == ["keep.txt"]
    assert compiled.cache_info()["libraries"] == 0


def test_default_directory_follows_the_platform_convention(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("FLATSIM_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    try:
        import platformdirs  # noqa: F401
        expected = tmp_path / "xdg" / "flatsim" if sys.platform.startswith("linux") else None
    except ImportError:
        expected = tmp_path / "home" / ".cache" / "flatsim"
    if expected is not None:
        assert compiled.cache_dir() == expected
    monkeypatch.setitem(sys.modules, "platformdirs", None)  # import fails: the XDG default under HOME
    assert compiled.cache_dir() == tmp_path / "home" / ".cache" / "flatsim"
    monkeypatch.setenv("FLATSIM_CACHE", str(tmp_path / "mine"))
    assert compiled.cache_dir() == tmp_path / "mine"


def test_library_names_are_confined(cache: Path) -> None:
    with pytest.raises(ValueError, match="library name"):
        compiled.compile_functions(functions(2.0), "../escape")


def test_cleaning_skips_libraries_another_process_removed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The cache is shared: a library deleted between the listing and its stat is skipped, and
    the newest MAX_LIBRARIES - 1 others are kept (a race seen under parallel test workers)."""
    n = compiled.MAX_LIBRARIES + 2
    libs = []
    for k in range(n):
        lib = tmp_path / f"flatsim_kernel_{k:032x}.so"
        lib.write_bytes(b"")
        os.utime(lib, (1000.0 + k, 1000.0 + k))
        libs.append(lib)
    gone = tmp_path / f"flatsim_kernel_{'f' * 32}.so"  # listed, then removed by someone else
    monkeypatch.setattr(compiled, "_entries", lambda d: [*libs, gone])
    compiled._clean(tmp_path, keep="none.so")
    kept = sorted(p.name for p in tmp_path.glob("*.so"))
    assert kept == sorted(p.name for p in libs[n - (compiled.MAX_LIBRARIES - 1):])
