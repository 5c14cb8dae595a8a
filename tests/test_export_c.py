"""`flatsim export-c`: the generated C, compiled with the system compiler, against the Python maps.

Facts: the compiled maps equal the generated NumPy maps (an independent emission of the same
SymPy expressions) on random inputs to 1e-12; the compiled tracking controller equals
:func:`flatsim.control.flatness_law` on the NumPy backend; the example call gives the
hand-computed commands; the header compiles alone under ``-Wall -Werror -std=c99``.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from flatsim import models
from flatsim.backend import NumpyBackend
from flatsim.control import FLAT_GAINS, flatness_law
from flatsim.export_c import export_c, model_functions
from flatsim.sim.mixed import tracking_inputs

#: the maps of a torque-level model (derive/models/codegen.py TORQUE_MAPS)
TORQUE_MAPS = ("torque_dynamics", "inverse_dynamics", "constraint_forces", "kinetic_energy", "flat_to_torque_state",
               "flat_to_torque")

CC = shutil.which("cc") or shutil.which("gcc") or "cc"


def _cc(*args: str | Path) -> None:
    done = subprocess.run([CC, *map(str, args)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The diffdrive export and its shared library (``cc -shared -fPIC -O2 ... -lm``)."""
    out = tmp_path_factory.mktemp("export") / "diffdrive-c"
    written = export_c("diffdrive", out)
    assert sorted(p.name for p in written) == ["README.md", "diffdrive.c", "diffdrive.h", "example.c"]
    lib = out.parent / "libdiffdrive.so"
    _cc("-shared", "-fPIC", "-O2", out / "diffdrive.c", "-o", lib, "-lm")
    return out, lib


def _close(got: object, want: np.ndarray, tol: float = 1e-12) -> float:
    """Largest difference relative to ``max(1, |want|)``."""
    g = np.asarray(ca.DM(got)).reshape(want.shape)
    return float(np.max(np.abs(g - want)) / max(1.0, float(np.max(np.abs(want)))))


def _random_jet(rng: np.random.Generator, n: int, rows: int) -> np.ndarray:
    """Flat jets ``(n, rows, 2)`` with ``|F'|`` in [0.3, 2] (away from the rest singularity)."""
    jet = rng.uniform(-1, 1, (n, rows, 2))
    ang, speed = rng.uniform(-np.pi, np.pi, n), rng.uniform(0.3, 2, n)
    jet[:, 1] = np.column_stack([speed * np.cos(ang), speed * np.sin(ang)])
    return jet


@pytest.mark.parametrize("name", models.names())
def test_compiled_maps_equal_the_numpy_maps(name: str, tmp_path: Path) -> None:
    """Every exported map of every model, and its tracking controller, against the NumPy twin
    (``flatsim.models``; the controller against :func:`flatsim.sim.mixed.tracking_inputs`)."""
    m = models.get(name)
    out = tmp_path / "c"
    export_c(name, out)
    lib = tmp_path / f"lib{name}.so"
    _cc("-shared", "-fPIC", "-O2", out / f"{name}.c", "-o", lib, "-lm")
    funcs = m.casadi_functions()
    assert set(model_functions(name)) == set(funcs)
    rng = np.random.default_rng(16)
    n, K, r = 15, m.flat_order, m.relative_degree
    p = np.array([m.default_params[k] for k in m.param_names]) * rng.uniform(0.8, 1.2, len(m.param_names))
    flat = {rows: _random_jet(rng, n, rows) for rows in {r, K + 1, m.torque_flat_order + 1} if rows > 1}
    ts = m.flat_to_tracking_state(flat[r], p)
    draws = {"state": m.flat_to_state(flat[K + 1], p), "inputs": rng.uniform(-1, 1, (n, len(m.input_names))),
             "tracking_state": ts, "tracking_inputs": rng.uniform(-1, 1, (n, 2)), "w": rng.uniform(-1, 1, (n, 2)),
             "epsilon": rng.uniform(1e-3, 0.1, (n, 1))}
    pt = np.array([m.torque_default_params[k] for k in m.torque_param_names]) * rng.uniform(
        0.8, 1.2, len(m.torque_param_names))
    torque_draws = {"torque": rng.uniform(-1, 1, (n, len(m.torque_names))),
                    "rates": rng.uniform(-1, 1, (n, len(m.torque_rate_names)))}
    if m.has_torque_model:
        torque_draws["state"] = m.flat_to_torque_state(flat[m.torque_flat_order + 1], pt)
    for cname, f in funcs.items():
        method = getattr(m, cname[len(name) + 1:])
        torque_map = cname[len(name) + 1:] in TORQUE_MAPS
        draws_f, p_f = ({**draws, **torque_draws}, pt) if torque_map else (draws, p)
        args = []
        for i in range(f.n_in()):
            key = f.name_in(i)
            args.append(flat[f.size_in(i)[0]] if key == "flat" else None if key == "params" else draws_f[key])
        kwargs = {"epsilon": None} if "epsilon" in [f.name_in(i) for i in range(f.n_in())] else {}
        compiled = ca.external(cname, str(lib))
        for k in range(n):
            pos = [a[k] for a, key in zip(args, [f.name_in(i) for i in range(f.n_in())], strict=True)
                   if key not in ("params", "epsilon")]
            extra = {"epsilon": float(draws["epsilon"][k, 0])} if kwargs else {}
            want = method(*pos, p_f, **extra)
            want = np.stack([want[q] for q in m.limits], -1) if isinstance(want, dict) else np.asarray(want)
            c_args = [p_f if a is None else a[k] for a in args]
            assert _close(compiled(*c_args), want) <= 1e-12, cname
    tracking = ca.external(f"{name}_tracking", str(lib))
    if name == "diffdrive":
        return  # the diffdrive controller is flatsim.control's law: the next test
    ref = rng.uniform(-1, 1, (n, r + 1, 2))
    gains = rng.uniform(0.5, 10, (n, 2 * r))
    eps = draws["epsilon"][:, 0]
    for k in range(n):
        want = tracking_inputs(m, ts[k], ref[k], gains[k], p, epsilon=float(eps[k]))
        got = tracking(ts[k], ref[k], gains[k], eps[k], p)
        assert _close(got[0], want) <= 1e-12
        assert _close(got[1], m.plant_input(ts[k], want, p)) <= 1e-12


def test_compiled_tracking_equals_the_flatness_law(exported: tuple[Path, Path]) -> None:
    _, lib = exported
    tracking = ca.external("diffdrive_tracking", str(lib))
    rng = np.random.default_rng(49)
    n = 200
    state = np.column_stack([rng.uniform(-2, 2, (n, 2)), rng.uniform(-np.pi, np.pi, n), rng.uniform(-1, 1, n)])
    ref = rng.uniform(-2, 2, (n, 3, 2))
    gains = rng.uniform(0.5, 10, (n, 4))
    eps = rng.uniform(1e-3, 0.1, n)
    B = NumpyBackend()
    rows = [[ref[:, k, 0], ref[:, k, 1]] for k in range(3)] + [[np.zeros(n), np.zeros(n)]]
    law = flatness_law(B, [state[:, 0], state[:, 1], state[:, 2]], state[:, 3], rows,
                       {g: gains[:, i] for i, g in enumerate(FLAT_GAINS)}, eps)
    want = np.column_stack([law.u_bar, law.omega])
    for k in range(n):
        assert _close(tracking(state[k], ref[k], gains[k], eps[k]), want[k]) <= 1e-12


def test_example_call_gives_the_hand_computed_commands(exported: tuple[Path, Path]) -> None:
    """At the origin heading along x at v = 0.5, reference 5 cm ahead and 2 cm aside moving at
    (0.5, 0) with acceleration (0, 0.05), gains rho0 = 6, rho1 = 5 (poles -2, -3):
    delta = (6 * 0.05, 0.05 + 6 * 0.02) = (0.3, 0.17), so u_bar = 0.3 and
    omega = 0.5 / (0.5^2 + 0.01^2) * 0.17."""
    out, _ = exported
    exe = out.parent / "example"
    _cc("-std=c99", "-Wall", "-Werror", "-O2", out / "example.c", out / "diffdrive.c", "-o", exe, "-lm")
    done = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60, check=True)
    u_bar, omega = (float(v) for v in done.stdout.split())
    assert u_bar == pytest.approx(0.3, abs=1e-15)
    assert omega == pytest.approx(0.5 / (0.25 + 1e-4) * 0.17, rel=1e-15)
    assert "example.c" in (out / "README.md").read_text()


def test_header_compiles_alone_and_code_needs_libm_only(exported: tuple[Path, Path]) -> None:
    out, lib = exported
    _cc("-Wall", "-Werror", "-std=c99", "-fsyntax-only", "-x", "c", out / "diffdrive.h")
    _cc("-Wall", "-Werror", "-std=c99", "-pedantic", "-c", out / "diffdrive.c", "-o", out.parent / "d.o")
    includes = set(re.findall(r"#include\s*(\S+)", (out / "diffdrive.c").read_text()))
    includes |= set(re.findall(r"#include\s*(\S+)", (out / "diffdrive.h").read_text()))
    assert includes <= {"<math.h>"}
    c_lib = ctypes.CDLL(str(lib))
    for name in [*model_functions("diffdrive"), "diffdrive_tracking"]:
        assert hasattr(c_lib, name) and hasattr(c_lib, f"{name}_work"), name
        assert f"`{name}`" in (out / "README.md").read_text()
    # the parameter order of both kinds of map, as the maps take them (Table 3 for the torque model)
    text = (out / "README.md").read_text()
    assert "except the torque-level ones: [] (none)" in text
    assert ("take [m (kg, default 11), I (kg m^2, default 0.4136), b (m, default 0.1), d (m, default 0.04), "
            "r (m, default 0.025)]; their `state` is `[x, y, theta, v, omega]`") in text


def test_ctypes_call_follows_the_documented_convention(exported: tuple[Path, Path]) -> None:
    """diffdrive_dynamics (eq 37) through raw pointers, none for its 0 parameters: [v cos, v sin, omega, u_bar]."""
    _, lib = exported
    c_lib = ctypes.CDLL(str(lib))
    i64, dbl = ctypes.c_longlong, ctypes.c_double
    sizes = [i64() for _ in range(4)]
    assert c_lib.diffdrive_dynamics_work(*[ctypes.byref(s) for s in sizes]) == 0
    n_arg, n_res, n_iw, n_w = (s.value for s in sizes)
    state, inputs, rate = (dbl * 4)(1.0, 2.0, 0.5, 0.8), (dbl * 2)(0.3, -0.2), (dbl * 4)()
    arg = (ctypes.POINTER(dbl) * n_arg)(ctypes.cast(state, ctypes.POINTER(dbl)),
                                        ctypes.cast(inputs, ctypes.POINTER(dbl)))
    res = (ctypes.POINTER(dbl) * n_res)(ctypes.cast(rate, ctypes.POINTER(dbl)))
    iw, w = (i64 * (n_iw + 1))(), (dbl * (n_w + 1))()
    mem = c_lib.diffdrive_dynamics_checkout()
    assert c_lib.diffdrive_dynamics(arg, res, iw, w, mem) == 0
    c_lib.diffdrive_dynamics_release(mem)
    assert list(rate) == pytest.approx([0.8 * math.cos(0.5), 0.8 * math.sin(0.5), -0.2, 0.3], abs=1e-15)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "flatsim", "export-c", *args], capture_output=True, text=True,
                          timeout=300)


def test_cli_unknown_model_is_one_line_and_exit_2(tmp_path: Path) -> None:
    done = _cli("--model", "no-such-robot", "--out", str(tmp_path / "c"))
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "--model" in done.stderr and "diffdrive" in done.stderr
    assert not (tmp_path / "c").exists()


def test_cli_out_is_validated_and_replaced_as_a_whole(tmp_path: Path) -> None:
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep")
    done = _cli("--model", "diffdrive", "--out", str(user))
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "--out" in done.stderr
    assert (user / "notes.txt").read_text() == "keep"
    a_file = tmp_path / "file"
    a_file.write_text("x")
    done = _cli("--model", "diffdrive", "--out", str(a_file))
    assert done.returncode == 2 and "--out" in done.stderr and done.stderr.count("\n") == 1
    out = tmp_path / "c"
    assert _cli("--model", "diffdrive", "--out", str(out)).returncode == 0
    (out / "stale.c").write_text("/* from an earlier export */")
    assert _cli("--model", "diffdrive", "--out", str(out)).returncode == 0  # an export folder: replaced
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "diffdrive.c", "diffdrive.h", "example.c"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".c.tmp-")]
