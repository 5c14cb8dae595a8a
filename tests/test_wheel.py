"""A non-editable install works outside the checkout (issue 13 item 1).

The wheel is built from a copy of the tracked source tree (so the checkout gets no
``build/`` or ``*.egg-info``), without build isolation (no network: the test extra brings
setuptools), installed with ``--no-deps`` into a fresh virtual environment that sees the
test environment's dependencies (numpy, casadi, ...) through a ``.pth`` line but not its
editable flatsim, and run from a temporary folder: ``flatsim simulate`` on the thesis
scenario and a planning snippet whose results are checked against Table 4's boundary
conditions.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow

IGNORE = shutil.ignore_patterns(".git", ".venv", "results", "build", "dist", "*.egg-info", "__pycache__",
                                ".pytest_cache", ".ruff_cache", ".mypy_cache", ".hypothesis", "bench", "tests")


def _run(argv: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 900) -> str:
    proc = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, (f"{' '.join(argv)} exited {proc.returncode}:\n"
                                  f"{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}")
    return proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """``(path of the wheel, build log)``."""
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    shutil.copytree(ROOT, src, ignore=IGNORE)
    log = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                "-w", str(base / "dist"), str(src)], cwd=base)
    wheels = list((base / "dist").glob("flatsim-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0], log


@pytest.fixture(scope="module")
def venv(wheel: tuple[Path, str], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the wheel installed; the test env's site-packages appended for the dependencies."""
    env_dir = tmp_path_factory.mktemp("venv") / "env"
    _run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], cwd=env_dir.parent)
    python = env_dir / "bin" / "python"
    purelib = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        cwd=env_dir).strip())
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (purelib / "test-deps.pth").write_text("\n".join(sorted(deps)) + "\n")  # a path line: no .pth inside it runs
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index",
          str(wheel[0])], cwd=env_dir.parent)
    return env_dir


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    return env


def test_wheel_contents(wheel: tuple[Path, str]) -> None:
    """Every package of the source tree is in the wheel, with generated/ as flatsim._generated."""
    names = set(zipfile.ZipFile(wheel[0]).namelist())
    packages = sorted(p.parent.relative_to(ROOT).as_posix() for p in (ROOT / "flatsim").rglob("__init__.py"))
    assert "flatsim/scenarios" in packages and "flatsim/sim" in packages
    for pkg in packages:
        assert f"{pkg}/__init__.py" in names, f"package {pkg} missing from the wheel"
    for path in (ROOT / "generated").iterdir():
        if path.suffix in (".py", ".md", ".json"):
            assert f"flatsim/_generated/{path.name}" in names, path.name
    for toml in (ROOT / "flatsim").rglob("*.toml"):
        assert toml.relative_to(ROOT).as_posix() in names, toml
    assert "flatsim/py.typed" in names
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    text = zipfile.ZipFile(wheel[0]).read(meta).decode()
    assert "License-Expression: MIT" in text
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    requires = [line for line in text.splitlines() if line.startswith("Requires-Dist: casadi")]
    runtime = [r for r in requires if "extra ==" not in r]
    assert runtime and all("==" not in r for r in runtime), f"the runtime must not pin casadi exactly: {runtime}"


def test_build_has_no_license_deprecation(wheel: tuple[Path, str]) -> None:
    assert "project.license` as a TOML table is deprecated" not in wheel[1]


def test_cli_and_planning_from_outside(venv: Path, tmp_path: Path) -> None:
    python, exe = venv / "bin" / "python", venv / "bin" / "flatsim"
    env = _clean_env()
    where = _run([str(python), "-c", "import flatsim, flatsim._generated as g; print(flatsim.__file__); "
                  "print(g.__file__)"], cwd=tmp_path, env=env).split()
    for path in where:
        assert Path(path).is_relative_to(venv), f"imported {path}, not the installed wheel"
    out = tmp_path / "results" / "thesis"
    _run([str(exe), "simulate", "--scenario", "thesis", "--out", str(out), "--no-animation"], cwd=tmp_path, env=env)
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"open_loop", "pid_as_printed", "pid", "flatness"} <= set(metrics["controllers"])
    assert (out / "REPORT.md").is_file() and list(out.glob("*.png"))
    # the leader tracks a plan that ends at Table 4's goal (1.5, 0.5) at rest: final error far below 1 cm
    assert metrics["controllers"]["flatness"]["leader"]["position_error"]["final"] < 1e-2
    snippet = (
        "import numpy as np\n"
        "from flatsim import planning\n"
        "from flatsim.scenarios import ScenarioError\n"
        "traj = planning.rest_to_rest((0, 0, 0), (1.5, 0.5, 0), 15.0)\n"
        "state, torque = traj.states([0.0, 15.0])\n"
        "assert np.allclose(state[:, :2], [[0, 0], [1.5, 0.5]], atol=1e-12), state\n"
        "assert np.allclose(state[:, 2:], 0, atol=1e-12), state  # headings met, at rest\n"
        "assert np.allclose(torque, 0, atol=1e-12), torque\n"
        "from flatsim import models\n"  # the generated car maps ship in the wheel
        "assert models.names() == ['car', 'diffdrive', 'trailer'], models.names()  # discovered in the wheel\n"
        "car = models.get('car')\n"
        "jet = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.2], [0.0, 0.0]])  # rows F..F(3): curvature 0.8\n"
        "x = car.flat_to_state(jet)\n"
        "assert np.allclose(x[2:4], [0.0, 0.5]) and np.isclose(np.tan(x[4]), 0.25 * 0.2 / 0.5**2), x\n"
        "assert np.allclose(car.state_to_flat(x), [0.0, 0.0])\n"
        "print('ok')\n"
    )
    assert _run([str(python), "-c", snippet], cwd=tmp_path, env=env).strip().endswith("ok")
    _run([str(exe), "export-c", "--model", "trailer", "--out", str(tmp_path / "c")], cwd=tmp_path, env=env)
    assert (tmp_path / "c" / "README.md").is_file() and list((tmp_path / "c").glob("*.h"))
