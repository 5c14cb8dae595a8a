"""A result directory is the old one or the new one, never a mix (issue 15 item 1).

Kill-and-check tests run ``python -m flatsim simulate`` in a subprocess and SIGKILL,
SIGINT or SIGTERM it; the unit tests drive :mod:`flatsim.io` directly.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flatsim import io
from flatsim.__main__ import main

SHORT = """\
name = "short"
duration = 2.0
dt = 0.01
controllers = ["flatness"]
[leader]
start = [0.0, 0.0, 0.0]
goal = [0.6, 0.2, 0.0]
flatness = { rho0_x = 2.0, rho1_x = 1.0, rho0_y = 9.0, rho1_y = 6.0 }
[[followers]]
l = 0.52
phi = 0.2276
start = [-0.49, -0.11, 0.0]
flatness = { rho0_x = 3.0, rho1_x = 2.0, rho0_y = 8.0, rho1_y = 5.0 }
"""

#: the previous result: files whose names a result may hold, with contents no run writes
OLD = {"metrics.json": '{"scenario": "old", "controllers": {}}\n', "REPORT.md": "# old\n", "old_only.png": "old"}


def _old(folder: Path) -> None:
    """``folder`` holding exactly the old result (whatever an earlier trial left there)."""
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    for name, text in OLD.items():
        (folder / name).write_text(text)


def _is_old(folder: Path) -> bool:
    if not folder.is_dir() or sorted(p.name for p in folder.iterdir()) != sorted(OLD):
        return False  # a new result holds figures (binary): compare names before contents
    return {p.name: p.read_text() for p in folder.iterdir()} == OLD


def _siblings(folder: Path) -> list[str]:
    """Temporary directories beside ``folder`` (the lock file is expected and kept)."""
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}.")
                  and p.name != f".{folder.name}.lock")


def _cmd(scenario: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "flatsim", "simulate", "--scenario", str(scenario), "--out", str(out),
            "--backend", "numpy", "--no-animation", *extra]


@pytest.fixture
def short(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


@pytest.mark.slow
def test_sigkill_at_random_moments_leaves_old_or_new_and_the_next_run_cleans_up(tmp_path, short):
    # reference: a complete run gives the file set of a new result and its duration
    ref = tmp_path / "ref"
    t0 = time.monotonic()
    subprocess.run(_cmd(short, ref), check=True, capture_output=True, timeout=300)
    full = time.monotonic() - t0
    new_files = sorted(p.name for p in ref.iterdir())
    assert {"metrics.json", "REPORT.md", "timeseries.npz", "fig10_plan_position.png"} <= set(new_files)
    rng = np.random.default_rng(15)
    out = tmp_path / "out"
    outcomes = []
    for delay in rng.uniform(0.4 * full, 1.05 * full, 3):
        _old(out)
        proc = subprocess.Popen(_cmd(short, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        proc.kill()
        proc.wait(timeout=60)
        if _is_old(out):
            outcomes.append("old")
        else:  # entirely new: the complete set, the new metrics, none of the old files
            assert sorted(p.name for p in out.iterdir()) == new_files
            assert json.loads((out / "metrics.json").read_text())["scenario"] == "short"
            outcomes.append("new")
        for p in out.iterdir():  # no half-written file inside the result either
            assert not p.name.startswith(".")
    proc = subprocess.run(_cmd(short, out, "--no-figures"), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert _siblings(out) == [], outcomes  # the next run removed what the killed ones left


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.slow
def test_interrupt_prints_one_line_exits_130_and_keeps_the_old_result(tmp_path, short, sig):
    out = tmp_path / "out"
    _old(out)
    proc = subprocess.Popen(_cmd(short, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while not _siblings(out) and time.monotonic() < deadline:  # wait until the new result is being written
        time.sleep(0.02)
    assert _siblings(out), "the run never started writing"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted" in lines[0], err
    assert _is_old(out)
    assert _siblings(out) == []


def test_a_second_run_into_a_locked_output_fails_naming_the_holder(tmp_path, short, capsys):
    out = tmp_path / "out"
    _old(out)
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from flatsim import io\n"
        f"with io.output_lock({str(out)!r}):\n    print('locked', flush=True); time.sleep(60)")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert main(["simulate", "--scenario", str(short), "--out", str(out), "--no-figures", "--no-animation"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"PID {holder.pid}" in err[0] and err[0].startswith("error: --out: ")
        assert _is_old(out)
    finally:
        holder.kill()
        holder.wait()
    with io.output_lock(out):  # released when its holder died
        pass


def test_staged_directory_swaps_whole_and_discards_on_error(tmp_path):
    out = tmp_path / "res"
    _old(out)
    with pytest.raises(RuntimeError), io.staged_directory(out) as stage:
        (stage / "metrics.json").write_text("new")
        raise RuntimeError("writer failed")
    assert _is_old(out) and _siblings(out) == []
    with io.staged_directory(out) as stage:
        (stage / "metrics.json").write_text("new")
        assert _is_old(out)  # nothing visible before the swap
    assert [p.name for p in out.iterdir()] == ["metrics.json"] and (out / "metrics.json").read_text() == "new"
    assert _siblings(out) == []


def test_fallback_swap_and_recovery_of_a_directory_left_missing(tmp_path, monkeypatch):
    out = tmp_path / "res"
    _old(out)
    monkeypatch.setattr(io, "_exchange", lambda a, b: False)  # as on a system without renameat2
    with io.staged_directory(out) as stage:
        (stage / "REPORT.md").write_text("new")
    assert [p.name for p in out.iterdir()] == ["REPORT.md"] and _siblings(out) == []
    # a run killed between the fallback's two renames: the result is missing, its old copy beside it
    os.rename(out, tmp_path / f".res{io._OLD}12345")
    (tmp_path / f".res{io._TMP}abc").mkdir()
    with io.output_lock(out):
        io.clean_stale(out)
    assert (out / "REPORT.md").read_text() == "new" and _siblings(out) == []


@pytest.mark.parametrize("make, match", [
    (lambda d: Path("/"), "refusing"),
    (lambda d: (d / "file.txt").write_text("x") and d / "file.txt", "not a directory"),
    (lambda d: (d / "file.txt").write_text("x") and d / "file.txt" / "sub", "not a writable directory"),
    (lambda d: (d / "mine").mkdir() or (d / "mine" / "notes.txt").write_text("keep") and d / "mine", "notes.txt"),
    (lambda d: (d / "res" / "sub").mkdir(parents=True) or d / "res", "sub"),
])
def test_output_directory_checks_name_the_flag(tmp_path, make, match):
    with pytest.raises(ValueError, match=f"^--out: .*{match}"):
        io.check_output_dir(make(tmp_path), "--out")


def test_simulate_refuses_a_folder_with_foreign_files_before_simulating(tmp_path, short, capsys):
    out = tmp_path / "results"
    _old(out / "thesis-corrected")  # the old `make simulate` layout: another result inside
    t0 = time.monotonic()
    assert main(["simulate", "--scenario", str(short), "--out", str(out), "--no-animation"]) == 2
    assert time.monotonic() - t0 < 10  # refused before the run, not after
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "thesis-corrected" in err[0]
    assert _is_old(out / "thesis-corrected")


def test_write_atomic_leaves_the_old_file_when_the_writer_fails(tmp_path):
    path = tmp_path / "a.json"
    io.write_json(path, {"x": 1})

    def fail(p: Path) -> None:
        p.write_text("partial")
        raise OSError("disk full")

    with pytest.raises(OSError):
        io.write_atomic(path, fail)
    assert json.loads(path.read_text()) == {"x": 1} and [p.name for p in tmp_path.iterdir()] == ["a.json"]
    with pytest.raises(ValueError):
        io.write_json(path, {"x": float("inf")})
    assert json.loads(path.read_text()) == {"x": 1}
