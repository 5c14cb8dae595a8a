"""CasADi functions compiled to C once and cached on disk, trusting nothing found there.

The closed loop of a team (dissertation eqs 30-37 over every robot, stepped by the RK4 of
:mod:`flatsim.integrate`) is generated as C by CasADi, built with the system C compiler into
a shared library and loaded with ``casadi.external``; the results equal those of CasADi's
virtual machine up to rounding. A library is a cache entry keyed on everything that decides
its bytes: the C source, :data:`CFLAGS`, the compiler's path and ``--version`` text, the
CasADi version and the machine. Beside each library ``NAME_KEY.so`` a sidecar
``NAME_KEY.json`` records its key, size and SHA-256; before loading (``dlopen`` runs a
library's constructors, a truncated one kills the process with SIGBUS) the library and its
sidecar must be regular files of this user, writable by nobody else, and the library's
size and hash must match. Anything else is removed and rebuilt, with one warning line.

Where: ``$FLATSIM_CACHE`` if set, else the platform's user cache directory (``platformdirs``,
``~/.cache/flatsim`` on Linux; the same path if platformdirs is not installed). The directory
is created private (0700) and refused if another user can write to it. At most
:data:`MAX_LIBRARIES` libraries are kept (least recently used go first); build directories
``tmp*`` of compiles killed midway are removed after :data:`ORPHAN_AGE` seconds;
:func:`clear_cache` empties the cache, :func:`cache_info` describes it.

Messages are plain lines on stderr (no ``warnings``, no ``logging``): ``compiling ...`` when
a build starts, because it takes 10-20 s for a large team (silenced by ``FLATSIM_QUIET=1``),
and ``warning: ...`` when a library is rejected or the C backend cannot be used (each
distinct line once per process). With ``compiled=None`` any failure to compile or load falls
back to the virtual machine; ``compiled=True`` raises :class:`CompileError` instead.
``FLATSIM_NO_COMPILE=1`` selects the virtual machine silently.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import shutil
import stat
import subprocess
import sys
import tempfile
import time
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flatsim.io import write_json

if TYPE_CHECKING:
    import casadi as ca

CFLAGS = ("-O3", "-fPIC", "-shared")
#: the cache keeps at most this many libraries, the most recently used
MAX_LIBRARIES = 32
#: a build directory ``tmp*`` untouched for this many seconds belongs to a dead compile
ORPHAN_AGE = 600.0
#: bump to invalidate every cached library (a change of the key or sidecar layout)
KEY_VERSION = 2
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
_ENTRY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*_[0-9a-f]{16,64}\.(so|json)")  # 16 hex: the keys before version 2
_BUILD_FILE = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*\.(c|so|json)")
_WARNED: set[str] = set()
_VM = "running in CasADi's virtual machine (same results, slower)"


#: environment variable that sets the thread count of the compiled kernels (default ``os.cpu_count()``)
THREADS_ENV = "FLATSIM_THREADS"


#: set in a child forked after this process ran OpenMP with more than one thread (see :func:`threads`)
_FORKED_AFTER_OPENMP = False
_PARALLEL_USED = False


def _after_fork_in_child() -> None:
    global _FORKED_AFTER_OPENMP
    _FORKED_AFTER_OPENMP = _FORKED_AFTER_OPENMP or _PARALLEL_USED


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def threads() -> int:
    """Threads the compiled kernels use (the fused RK4 kernel, the closest-approach search):
    ``$FLATSIM_THREADS`` or ``os.cpu_count()``; 1 in a process forked after its parent ran
    them on more threads (GNU OpenMP's thread pool does not survive ``fork``: a parallel region
    in such a child waits forever for the parent's threads; one thread runs no team).

    Raises ``ValueError`` naming the variable if it is set to anything but a positive integer.
    """
    global _PARALLEL_USED
    text = os.environ.get(THREADS_ENV, "").strip()
    if text and (not text.isdigit() or int(text) < 1):
        raise ValueError(f"{THREADS_ENV}: expected a positive integer, got {text!r}")
    n = int(text) if text else os.cpu_count() or 1
    if _FORKED_AFTER_OPENMP:
        return 1
    _PARALLEL_USED = _PARALLEL_USED or n > 1
    return n


class CompileError(RuntimeError):
    """The C backend cannot be used: no usable compiler, cache or library (one-line message)."""


def _flag(name: str) -> bool:
    return os.environ.get(name, "") not in ("", "0")


def _warn(message: str) -> None:
    """``warning: message`` on stderr, once per process."""
    if message not in _WARNED:
        _WARNED.add(message)
        print(f"warning: {message}", file=sys.stderr, flush=True)


def cache_dir() -> Path:
    """``$FLATSIM_CACHE``, else the platform user cache directory of ``flatsim``."""
    env = os.environ.get("FLATSIM_CACHE")
    if env:
        return Path(env).expanduser()
    try:
        from platformdirs import user_cache_dir
    except ImportError:
        return Path.home() / ".cache" / "flatsim"
    return Path(user_cache_dir("flatsim", appauthor=False))


def _find_compiler() -> tuple[str | None, str]:
    """(path of the C compiler, or None; the reason when None). ``$CC`` if set, else gcc/cc/clang."""
    if _flag("FLATSIM_NO_COMPILE"):
        return None, "FLATSIM_NO_COMPILE is set"
    cc = os.environ.get("CC", "").strip()
    for name in [cc] if cc else ["gcc", "cc", "clang"]:
        found = shutil.which(name)
        if found:
            return found, ""
    return None, f"C compiler CC={cc!r} not found" if cc else "no C compiler found (install gcc or set CC)"


def compiler() -> str | None:
    """Path of the C compiler to use, or None (none found, or ``FLATSIM_NO_COMPILE`` set)."""
    return _find_compiler()[0]


def compiler_identity(cc: str) -> str:
    """The compiler's resolved path and ``--version`` text, part of every cache key.

    Raises :class:`CompileError` if the compiler cannot report its version (``CC=false``).
    """
    real = os.path.realpath(cc)
    try:
        st = os.stat(real)
    except OSError as exc:
        raise CompileError(f"C compiler {cc!r} is unusable ({exc.strerror})") from None
    return _identity(real, st.st_mtime_ns, st.st_size)


@lru_cache(maxsize=8)
def _identity(real: str, mtime_ns: int, size: int) -> str:
    try:
        proc = subprocess.run([real, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError) as exc:
        raise CompileError(f"C compiler {real!r} is unusable ({exc})") from None
    if proc.returncode != 0 or not proc.stdout.strip():
        raise CompileError(f"C compiler {real!r} is unusable (`{real} --version` exited with {proc.returncode})")
    return f"{real}\n{proc.stdout.strip()}"


def cache_key(source: str, identity: str, flags: tuple[str, ...] = CFLAGS) -> str:
    """32 hex digits of SHA-256 over the C source, the compiler flags, the compiler identity,
    the CasADi version and the machine: a change in any of them is a different library."""
    import casadi as ca

    fields = {"version": KEY_VERSION, "source": hashlib.sha256(source.encode()).hexdigest(), "cflags": list(flags),
              "compiler": identity, "casadi": ca.CasadiMeta.version(), "machine": platform.machine()}
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:32]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    with os.fdopen(fd, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _foreign(st: os.stat_result) -> str | None:
    """Why a file or directory of the cache may have been written by someone else, or None."""
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        return f"owned by uid {st.st_uid}"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"writable by others (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def _prepare_dir(path: Path) -> Path:
    """The cache directory, created 0700 if missing; :class:`CompileError` if unusable or unsafe."""
    try:
        if not path.is_dir():
            if path.exists():
                raise CompileError(f"cache directory {path} is not a directory")
            path.mkdir(mode=0o700, parents=True)
        st = os.stat(path)
        reason = _foreign(st)
        if reason:
            raise CompileError(f"cache directory {path} is {reason}: not used (chmod 700 it or set FLATSIM_CACHE)")
        for parent in path.resolve().parents:
            pst = os.stat(parent)
            if pst.st_mode & stat.S_IWOTH and not pst.st_mode & stat.S_ISVTX:
                raise CompileError(f"cache directory {path} is inside {parent}, writable by everyone: not used")
        if st.st_mode & 0o077:  # private; a read-only directory stays read-only
            os.chmod(path, stat.S_IMODE(st.st_mode) & 0o700)
    except OSError as exc:
        raise CompileError(f"cache directory {path} is unusable ({exc.strerror or exc})") from None
    return path


def _verify(lib: Path, key: str) -> str | None:
    """Why the cached ``lib`` must not be loaded, or None if it is the library of ``key``."""
    side = lib.with_suffix(".json")
    try:
        lst, sst = os.lstat(lib), os.lstat(side)
    except FileNotFoundError:
        return "it has no sidecar with its hash"
    for p, st in ((lib, lst), (side, sst)):
        if not stat.S_ISREG(st.st_mode):
            return f"{p.name} is not a regular file"
        reason = _foreign(st)
        if reason:
            return f"{p.name} is {reason}"
    try:
        meta = json.loads(side.read_text()) if sst.st_size < 4096 else None
    except (OSError, ValueError):
        meta = None
    if not isinstance(meta, dict) or meta.get("key") != key:
        return "its sidecar does not name its key (a library copied under another name?)"
    if meta.get("size") != lst.st_size:
        return f"its size is {lst.st_size} bytes, {meta.get('size')} when built (truncated?)"
    if meta.get("sha256") != _sha256(lib):
        return "its SHA-256 differs from the one recorded when built"
    return None


def _remove(*paths: Path) -> int:
    removed = 0
    for p in paths:
        try:
            p.unlink()
            removed += 1
        except FileNotFoundError:
            pass
    return removed


def _build_dirs(directory: Path) -> list[Path]:
    """Build directories ``tmp*`` of this user holding only what a compile writes."""
    out = []
    for p in directory.glob("tmp*"):
        try:
            st = os.lstat(p)
            if stat.S_ISDIR(st.st_mode) and _foreign(st) is None \
                    and all(_BUILD_FILE.fullmatch(q.name) and q.is_file() for q in p.iterdir()):
                out.append(p)
        except OSError:
            continue
    return out


def _entries(directory: Path) -> list[Path]:
    """The cache's libraries and sidecars (file names that this module writes)."""
    try:
        return [p for p in directory.iterdir() if _ENTRY.fullmatch(p.name) and not p.is_dir()]
    except OSError:
        return []


def _mtime(path: Path) -> float | None:
    """``path``'s modification time, or None if another process removed it meanwhile."""
    try:
        return os.lstat(path).st_mtime
    except FileNotFoundError:
        return None


def _clean(directory: Path, keep: str) -> None:
    """Remove orphan build directories and all but the :data:`MAX_LIBRARIES` most recent libraries.

    The cache is shared by every process on the machine: an entry another process removes
    between the listing and its ``lstat`` is skipped.
    """
    now = time.time()
    for d in _build_dirs(directory):
        age = _mtime(d)
        if age is not None and now - age > ORPHAN_AGE:
            shutil.rmtree(d, ignore_errors=True)
    stamped = [(t, p) for p in _entries(directory) if p.suffix == ".so" and p.name != keep
               if (t := _mtime(p)) is not None]
    libs = [p for _, p in sorted(stamped, key=lambda tp: tp[0], reverse=True)]
    for lib in libs[MAX_LIBRARIES - 1:]:
        _remove(lib, lib.with_suffix(".json"))


def _load(functions: list[ca.Function], lib: Path) -> list[ca.Function]:
    """``casadi.external`` twins of ``functions`` from ``lib``, checked to have their signatures."""
    import casadi as ca

    try:
        loaded = [ca.external(f.name(), str(lib)) for f in functions]
    except RuntimeError as exc:
        raise CompileError(f"CasADi cannot load {lib}: {str(exc).strip().splitlines()[0]}") from None
    for f, g in zip(functions, loaded, strict=True):
        if [f.size_in(i) for i in range(f.n_in())] != [g.size_in(i) for i in range(g.n_in())] or \
                [f.size_out(i) for i in range(f.n_out())] != [g.size_out(i) for i in range(g.n_out())]:
            raise CompileError(f"{lib}: function {f.name()} has another signature than the one compiled")
    return loaded


def _build(source: str, cc: str, identity: str, lib: Path, what: str, flags: tuple[str, ...] = CFLAGS) -> None:
    """Compile ``source`` into ``lib`` (via a ``tmp*`` directory beside it) and write its sidecar."""
    directory = lib.parent
    if not _flag("FLATSIM_QUIET"):
        print(f"compiling {what}, cached in {directory}", file=sys.stderr, flush=True)
    try:
        if not os.stat(directory).st_mode & stat.S_IWUSR:  # respected even by root
            raise PermissionError(13, "read-only")
        tmp = Path(tempfile.mkdtemp(prefix="tmp", dir=directory))
    except OSError as exc:
        raise CompileError(f"cache directory {directory} is not writable ({exc.strerror})") from None
    try:
        src, out = tmp / f"{lib.stem}.c", tmp / lib.name
        src.write_text(source)
        try:
            proc = subprocess.run([cc, *flags, str(src), "-o", str(out), "-lm"], capture_output=True, text=True)
        except OSError as exc:
            raise CompileError(f"C compiler {cc!r} could not be run ({exc.strerror})") from None
        if proc.returncode != 0 or not out.is_file():
            last = (proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
            raise CompileError(f"C compilation with {cc} failed: {last}")
        os.chmod(out, 0o700)
        meta = {"key": lib.stem.rsplit("_", 1)[1], "size": out.stat().st_size, "sha256": _sha256(out),
                "compiler": identity.splitlines()[1] if "\n" in identity else identity, "cflags": list(flags)}
        os.replace(out, lib)
        write_json(lib.with_suffix(".json"), meta)
    except OSError as exc:
        raise CompileError(f"could not write the library into {directory} ({exc.strerror or exc})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def compile_functions(functions: list[ca.Function], name: str, team_size: int | None = None) -> list[ca.Function]:
    """Compile ``functions`` (casadi.Function) into one cached library; return loaded twins.

    A cached library is loaded only after :func:`_verify`; one that fails verification or
    loading is removed and rebuilt once (with a warning line).

    Raises
    ------
    CompileError
        No usable compiler, an unusable or unsafe cache directory, a failed compilation, or
        a freshly built library that does not load; the message is one line.
    """
    import casadi as ca

    if not _NAME.fullmatch(name):
        raise ValueError(f"library name {name!r}: letters, digits and _ only")
    cc, why = _find_compiler()
    if cc is None:
        raise CompileError(why)
    identity = compiler_identity(cc)
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in functions:
            gen.add(f)
        gen.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
    lib = _prepare_dir(cache_dir()) / f"{name}_{cache_key(source, identity)}.so"
    if lib.exists() or lib.is_symlink():
        reason = verify_library(lib)
        if reason is None:
            try:
                loaded = _load(functions, lib)
                os.utime(lib)  # most recently used: kept by the size cap
                return loaded
            except (CompileError, OSError) as exc:
                reason = str(exc)
        _reject(lib, reason)
    team = f" for a {team_size}-robot team" if team_size is not None else ""
    count = f"{len(functions)} function" + ("s" if len(functions) > 1 else "")
    _build(source, cc, identity, lib, f"the C backend{team} ({count})")
    _clean(lib.parent, keep=lib.name)
    try:
        return _load(functions, lib)
    except CompileError:
        _remove(lib, lib.with_suffix(".json"))  # the compiler's output itself is broken: not kept
        raise


def _reject(lib: Path, reason: str) -> None:
    """Remove a cached library that must not be loaded, with one warning line (it is rebuilt)."""
    _warn(f"cached library {lib} rejected ({reason}); rebuilding it")
    try:
        _remove(lib, lib.with_suffix(".json"))
    except OSError as exc:
        raise CompileError(f"cannot remove the rejected {lib} ({exc.strerror})") from None


def verify_library(lib: Path) -> str | None:
    """Why the cached ``lib`` must not be loaded (see :func:`_verify`), or None if it may."""
    if "_" not in lib.stem:
        return "its name carries no cache key"
    return _verify(lib, lib.stem.rsplit("_", 1)[1])


def build_shared(source: str, name: str, flags: tuple[str, ...], what: str) -> Path:
    """A verified shared library of the C ``source`` compiled with ``flags``, from the cache
    or built now (the same keying, sidecar and verification as :func:`compile_functions`).

    For callers that load the library themselves (``ctypes``): the returned path passed
    :func:`_verify` just before it is returned. Raises :class:`CompileError` (one line).
    """
    if not _NAME.fullmatch(name):
        raise ValueError(f"library name {name!r}: letters, digits and _ only")
    cc, why = _find_compiler()
    if cc is None:
        raise CompileError(why)
    identity = compiler_identity(cc)
    lib = _prepare_dir(cache_dir()) / f"{name}_{cache_key(source, identity, flags)}.so"
    if lib.exists() or lib.is_symlink():
        reason = verify_library(lib)
        if reason is None:
            os.utime(lib)
            return lib
        _reject(lib, reason)
    _build(source, cc, identity, lib, what, flags)
    _clean(lib.parent, keep=lib.name)
    reason = verify_library(lib)
    if reason is not None:
        raise CompileError(f"freshly built {lib} fails verification ({reason})")
    return lib


def maybe_compile(functions: list[ca.Function], compiled: bool | None,
                  team_size: int | None = None) -> list[ca.Function]:
    """``functions`` compiled to C when possible (``compiled=None``), required (``True``),
    or left to CasADi's virtual machine (``False``).

    With ``compiled=None`` every failure (no usable compiler or cache directory, a failed
    build or load) gives one ``warning:`` line on stderr and the virtual machine's functions;
    ``FLATSIM_NO_COMPILE=1`` gives them silently. ``team_size`` only words the
    ``compiling ...`` line. With ``compiled=True`` the failure raises :class:`CompileError`.
    """
    if compiled is False or (compiled is None and _flag("FLATSIM_NO_COMPILE")):
        return list(functions)
    try:
        return compile_functions(functions, "flatsim_closed_loop", team_size)
    except CompileError as exc:
        if compiled:
            raise
        _warn(f"{exc}; {_VM}")
        return list(functions)


def clear_cache() -> int:
    """Remove every library, sidecar and build directory of the cache; return the number of files removed.

    Only names this module writes are touched, so a ``FLATSIM_CACHE`` pointing at a
    directory holding other files leaves them in place.
    """
    directory = cache_dir()
    removed = _remove(*_entries(directory))
    for d in _build_dirs(directory):
        removed += sum(1 for _ in d.iterdir())
        shutil.rmtree(d, ignore_errors=True)
    return removed


def cache_info() -> dict[str, Any]:
    """``{"directory": str, "libraries": int, "bytes": int}`` (bytes of libraries, sidecars and build files)."""
    directory = cache_dir()
    entries = _entries(directory) + [q for d in _build_dirs(directory) for q in d.iterdir()]
    size = 0
    for p in entries:
        try:
            size += os.lstat(p).st_size
        except OSError:
            continue
    return {"directory": str(directory), "libraries": sum(1 for p in entries if p.suffix == ".so" and
                                                          p.parent == directory), "bytes": size}
