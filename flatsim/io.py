"""Safe output: atomic files, atomic result directories, a lock per output, confined names.

The one writer of the runtime: every result, report, figure and table of :mod:`flatsim`
goes through :func:`write_atomic` (``derive/`` keeps its own, as it may not import flatsim).

What is guaranteed (see the README, "What is atomic"):

- a file written by :func:`write_atomic` is the old file or the complete new one;
- a result directory written through :func:`staged_directory` is the old directory or the
  complete new one: the new one is built in a sibling temporary directory under the same
  parent and swapped in with one ``renameat2(RENAME_EXCHANGE)`` (Linux; elsewhere two
  renames, and a directory left missing by a crash between them is restored by the next run);
- :func:`output_lock` holds an exclusive ``flock`` on ``.<name>.lock`` beside the output, so a
  second run into the same output fails at once naming the first one's PID; the kernel
  releases it when a process dies, even by SIGKILL;
- :func:`check_output_dir` refuses ``/``, a file, an unwritable parent and an existing folder
  holding anything but result files (the swap would delete it);
- :func:`safe_filename` and :func:`confined` keep file names built from robot and scenario
  names inside the output directory.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

#: robot and scenario names: a letter or digit, then letters, digits, ``_ . + -``
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")
#: longest robot or scenario name accepted
MAX_NAME = 64
#: longest file name built from user text (below every common file system's 255 bytes)
MAX_FILENAME = 100
#: file names a result directory may hold (what ``flatsim simulate`` writes); anything else is the user's
RESULT_FILES = re.compile(r"(metrics\.json|timeseries\.npz|REPORT\.md|[^/]+\.(png|gif|mp4))")

_TMP = ".tmp-"
_OLD = ".old-"


def write_atomic(path: Path, writer: Callable[[Path], object]) -> None:
    """Call ``writer(tmp)`` on a temporary file beside ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        writer(Path(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    """Write ``text`` atomically (UTF-8)."""
    write_atomic(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON atomically (NaN is not allowed)."""
    write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


# ---------------------------------------------------------------- names

def check_name(name: object, field: str) -> str:
    """``name`` if it is a safe robot or scenario name, else ``ValueError`` naming ``field``.

    Safe: 1 to :data:`MAX_NAME` characters of :data:`NAME_PATTERN` (no path separator, no
    NUL, no leading dot), so it can be a file name and an ``.npz`` member name.
    """
    if not isinstance(name, str):
        raise ValueError(f"{field}: expected a string, got {type(name).__name__}")
    if len(name) > MAX_NAME:
        raise ValueError(f"{field}: name of {len(name)} characters, at most {MAX_NAME} allowed")
    if not NAME_PATTERN.fullmatch(name):
        raise ValueError(f"{field}: name {name[:40]!r} may hold only letters, digits and _ . + - "
                         "(starting with a letter or digit)")
    return name


def safe_filename(text: str, max_len: int = MAX_FILENAME) -> str:
    """A file name made of ``text``: unsafe characters replaced by ``_``, at most ``max_len`` characters.

    A name that had to change gets a short hash of ``text`` appended, so two different
    texts do not map to the same file.
    """
    m = re.search(r"\.[A-Za-z0-9]{1,5}$", text)
    suffix = m.group() if m else ""
    stem = text[: len(text) - len(suffix)]
    clean = re.sub(r"[^A-Za-z0-9_.+-]", "_", stem).lstrip(".-") or "unnamed"
    if clean == stem and len(text) <= max_len:
        return text
    digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:10]
    return f"{clean[: max_len - 11 - len(suffix)]}-{digest}{suffix}"


def confined(root: Path, name: str) -> Path:
    """``root / name`` after :func:`safe_filename`; ``ValueError`` if it would leave ``root``."""
    path = Path(root) / safe_filename(name)
    if path.resolve().parent != Path(root).resolve():
        raise ValueError(f"output: file name {name[:40]!r} leaves the output directory {root}")
    return path


# ---------------------------------------------------------------- output directories

def _home() -> Path | None:
    try:
        return Path.home().resolve()
    except (RuntimeError, KeyError):
        return None


def check_path(path: str | Path, flag: str, *, directory: bool) -> Path:
    """The resolved ``path`` if a directory (``directory``) or a file may be written there, else ``ValueError``.

    Refused: an empty path or one with NUL, ``/`` and the home directory (as a directory),
    an existing path of the other kind, and a parent that cannot be created or written.
    """
    text = str(path)
    if not text or "\0" in text:
        raise ValueError(f"{flag}: not a usable path: {text!r}")
    out = Path(path).expanduser().resolve()
    if directory and (out == out.parent or out == _home()):
        raise ValueError(f"{flag}: refusing to replace {out} (choose a folder of its own, e.g. results/NAME)")
    if directory and out.exists() and not out.is_dir():
        raise ValueError(f"{flag}: {out} exists and is not a directory")
    if not directory and out.is_dir():
        raise ValueError(f"{flag}: {out} is a directory, expected a file name")
    ancestor = out.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        raise ValueError(f"{flag}: cannot create {out}: {ancestor} is not a writable directory")
    if out.parent.exists() and not os.access(out.parent, os.W_OK | os.X_OK):
        raise ValueError(f"{flag}: cannot write {out}: {out.parent} is not writable")
    return out


def check_output_dir(path: str | Path, flag: str = "--out", *, allowed: re.Pattern[str] = RESULT_FILES,
                     writer: str = "flatsim") -> Path:
    """The resolved ``path`` if a result directory may be (re)placed there, else ``ValueError`` naming ``flag``.

    :func:`check_path`, and an existing directory may hold only files whose names match
    ``allowed`` (default :data:`RESULT_FILES`; ``writer`` names who writes them in the error):
    the whole directory is replaced, so anything else would be lost.
    """
    out = check_path(path, flag, directory=True)
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if not (p.is_file() and allowed.fullmatch(p.name)))
        if foreign:
            shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
            raise ValueError(f"{flag}: {out} holds {shown}, not written by {writer}; the result folder is replaced "
                             "as a whole, so choose a new or empty folder")
    return out


_HELD: dict[Path, IO[str]] = {}


def lock_path(out: Path) -> Path:
    """The lock file of output ``out``: ``.<name>.lock`` beside it (it survives the directory swap)."""
    out = Path(out).resolve()
    return out.parent / f".{out.name}.lock"


@contextlib.contextmanager
def output_lock(out: str | Path, flag: str = "--out") -> Iterator[Path]:
    """Hold the exclusive lock of output ``out``; ``ValueError`` naming the holder's PID if another run has it.

    Re-entrant within one process (a nested call for the same output is a no-op).
    """
    path = lock_path(Path(out))
    if path in _HELD:
        yield path
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    handle = open(path, "a+", encoding="utf-8")  # noqa: SIM115 -- held for the whole block
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
            handle.seek(0)
            pid = handle.read().strip() or "unknown"
            raise ValueError(f"{flag}: {Path(out)} is being written by another flatsim run (PID {pid}); "
                             f"wait for it or choose another {flag}") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        _HELD[path] = handle
        try:
            yield path
        finally:
            del _HELD[path]
    finally:
        handle.close()  # releases the flock


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically with ``renameat2(RENAME_EXCHANGE)``; ``False`` where unsupported."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def clean_stale(out: Path) -> list[Path]:
    """Remove what killed runs left beside ``out`` (call with :func:`output_lock` held).

    A directory missing because a run died between the two renames of the fallback swap is
    restored from its ``.old-`` copy first. Returns the removed paths.
    """
    out = Path(out).resolve()
    if not out.parent.is_dir():
        return []
    name = glob_escape(out.name)
    temps = sorted(out.parent.glob(f".{name}{_TMP}*"))
    olds = sorted(out.parent.glob(f".{name}{_OLD}*"))
    if not out.exists() and olds:
        os.rename(olds.pop(), out)
    stale = temps + olds
    for p in stale:
        shutil.rmtree(p, ignore_errors=True)
    return stale


def glob_escape(name: str) -> str:
    """``name`` with glob metacharacters escaped."""
    return re.sub(r"([*?\[])", r"[\1]", name)


@contextlib.contextmanager
def staged_directory(out: str | Path, flag: str = "--out", *, allowed: re.Pattern[str] = RESULT_FILES,
                     writer: str = "flatsim") -> Iterator[Path]:
    """Yield an empty sibling temporary directory; on success it replaces ``out`` as a whole.

    Checks ``out`` (:func:`check_output_dir` with ``allowed`` and ``writer``) and takes its lock
    (:func:`output_lock`). On an exception (or SIGINT) the temporary directory is removed and
    ``out`` is untouched.
    """
    target = check_output_dir(out, flag, allowed=allowed, writer=writer)
    with output_lock(target, flag):
        clean_stale(target)
        target.parent.mkdir(parents=True, exist_ok=True)
        # a fixed name under the lock: created inside the try, so an interrupt at any point is cleaned up
        stage = target.parent / f".{target.name}{_TMP}{os.getpid()}"
        try:
            os.mkdir(stage, 0o700)
            yield stage
            os.chmod(stage, 0o755)
            replace_directory(stage, target)
        finally:
            shutil.rmtree(stage, ignore_errors=True)  # after the swap: the old result


def replace_directory(stage: Path, target: Path) -> None:
    """Put directory ``stage`` in place of ``target``; afterwards ``stage`` holds the old one (or is gone)."""
    if not target.exists():
        os.rename(stage, target)
        return
    if _exchange(stage, target):
        return
    old = target.parent / f".{target.name}{_OLD}{os.getpid()}"
    os.rename(target, old)
    os.rename(stage, target)
    os.rename(old, stage)
