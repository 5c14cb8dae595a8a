"""Sweeps (the flatsim.sweep package): file validation, expansion and seeds, backends, failures, resume.

The shipped ``smoke`` sweep (4 runs of a 1.5 s thesis scenario, one study on a grid, one
of seeded random draws) is run once in process; the other backends, the resumed run and
the CLI must reproduce its table byte for byte.
"""

from __future__ import annotations

import copy
import io
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import distributed  # the test extra's own dependency: missing must fail, not skip
import numpy as np
import pyarrow.parquet as pq
import pytest

from flatsim import scenarios, simulate
from flatsim import sweep as sw
from flatsim.__main__ import main
from flatsim.schema import ResourceError
from flatsim.sweep import execute, expansion

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> tuple[sw.Sweep, Path, bytes]:
    """The smoke sweep run in process: (sweep, output folder, results.csv bytes)."""
    out = tmp_path_factory.mktemp("smoke-inprocess")
    s = sw.load("smoke")
    outcome = sw.run_sweep(s, out, progress=False)
    assert outcome.complete and outcome.computed == outcome.chunks == 2
    return s, out, (out / "results.csv").read_bytes()


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


SMALL = """
name = "small"
scenario = "thesis"
controllers = ["pid", "flatness"]
[base]
duration = 1.0
record_dt = 0.01
[[studies]]
name = "eps"
[[studies.vary]]
key = "control.epsilon"
values = [0.01]
"""


# ----------------------------------------------------------------------------- keys


def test_parse_key_segments_indices_and_wildcards():
    assert sw.parse_key("control.epsilon") == ("control", "epsilon")
    assert sw.parse_key("followers[1].pid.kp_x") == ("followers", 1, "pid", "kp_x")
    assert sw.parse_key("followers[*].flatness.*") == ("followers", "*", "flatness", "*")
    with pytest.raises(sw.SweepError, match="malformed key"):
        sw.parse_key("followers[x].pid")
    with pytest.raises(sw.SweepError, match="malformed key"):
        sw.parse_key("control..epsilon")


def test_set_and_scale_keys_on_a_scenario_mapping():
    m = {"control": {"epsilon": 0.01}, "followers": [{"pid": {"kp_x": 2.0, "ki_x": 1.0}}, {"pid": {"kp_x": 3.0}}]}
    sw.set_key(m, "perturbations.disturbance.amplitude", [0.1, 0.2])  # creates the missing tables
    assert m["perturbations"] == {"disturbance": {"amplitude": [0.1, 0.2]}}
    sw.scale_key(m, "followers[*].pid.*", 10.0)
    assert [f["pid"] for f in m["followers"]] == [{"kp_x": 20.0, "ki_x": 10.0}, {"kp_x": 30.0}]
    sw.set_key(m, "perturbations", {"noise.speed": 0.5})  # a table merges, dotted keys inside
    assert m["perturbations"] == {"disturbance": {"amplitude": [0.1, 0.2]}, "noise": {"speed": 0.5}}
    with pytest.raises(sw.SweepError, match=r"index \[2\] out of range"):
        sw.set_key(m, "followers[2].pid.kp_x", 1.0)
    with pytest.raises(sw.SweepError, match="no key 'kd_x'"):
        sw.scale_key(m, "followers[0].pid.kd_x", 2.0)  # scale never creates


def test_scale_with_exponents_scales_poles():
    """Poles x k: rho1 (sum of poles) x k, rho0 (product) x k**2."""
    data = {"scenario": "thesis", "studies": [{"name": "g", "vary": [{
        "key": ["followers[*].flatness.rho0_x", "followers[*].flatness.rho1_x"], "op": "scale",
        "exponent": [2, 1], "values": [3.0]}]}]}
    s = sw.from_mapping(data)
    run = sw.expand(s)[0]
    base = scenarios.load("thesis").followers[0].flatness
    got = run.mapping["followers"][0]["flatness"]
    assert got["rho0_x"] == 9 * base["rho0_x"] and got["rho1_x"] == 3 * base["rho1_x"]
    assert got["rho0_y"] == base["rho0_y"]


# ----------------------------------------------------------------------------- expansion and seeds


def test_grid_is_the_cartesian_product_and_seeds_are_per_run(tmp_path):
    text = SMALL.replace('name = "eps"\n', 'name = "eps"\nrepeats = 2\n').replace(
        "values = [0.01]", 'values = [0.01, 0.02]\n[[studies.vary]]\nkey = "control.pid_filter"\n'
        "values = [50.0, 80.0, 100.0]")
    s = sw.load(write(tmp_path / "g.toml", text))
    runs = sw.expand(s)
    assert len(runs) == 2 * 3 * 2
    assert [(r.point["control.epsilon"], r.point["control.pid_filter"]) for r in runs[::2]] == [
        (a, b) for a in (0.01, 0.02) for b in (50.0, 80.0, 100.0)]
    assert [r.repeat for r in runs[:4]] == [0, 1, 0, 1]
    assert len({r.seed for r in runs}) == len(runs)
    assert [r.seed for r in sw.expand(sw.load(tmp_path / "g.toml"))] == [r.seed for r in runs]


def test_random_draws_are_seeded():
    def draws(seed: int) -> list[float]:
        data = {"scenario": "thesis", "seed": seed, "studies": [{"name": "r", "draws": 5, "vary": [{
            "key": "control.epsilon", "range": [0.005, 0.05], "distribution": "loguniform"}]}]}
        return [r.point["control.epsilon"] for r in sw.expand(sw.from_mapping(data))]

    a = draws(3)
    assert a == draws(3) and a != draws(4)
    assert all(0.005 <= x <= 0.05 for x in a)


# ----------------------------------------------------------------------------- malformed files


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ("scenario = 'thesis'\nstudies = []\n", "sweep.studies"),
        ("scenario = 'thesis'\nchunk = 3\n[[studies]]\nname='a'\n[[studies.vary]]\nkey='control.epsilon'\n"
         "values=[0.01]\n", "sweep.chunk"),
        ("scenario = 'nowhere'\n", "sweep.scenario"),
        ("scenario = 'thesis'\n[[studies]]\nname='a'\n[[studies.vary]]\nkey='control.epsilon'\nvalues=0.01\n",
         "sweep.studies[0].vary[0].values"),
        ("scenario = 'thesis'\n[[studies]]\nname='a'\n[[studies.vary]]\nkey='control.epsilon'\n"
         "range=[0.1, 0.2]\n", "sweep.studies[0].vary[0].range"),
        ("scenario = 'thesis'\n[[studies]]\nname='a'\n[[studies.vary]]\nkey='control.epsilonn'\nvalues=[0.01]\n",
         "scenario.control.epsilonn"),
        ("scenario = 'thesis'\n[[studies]]\nname='a'\n[[studies.vary]]\nkey='control.epsilon'\n"
         "values=[0.01, -1.0]\n", "scenario.control.epsilon"),
        ("scenario = 'thesis'\n[[studies]]\nname='a'\n[[studies.vary]]\nkey='followers[5].l'\nvalues=[1.0]\n",
         "sweep.studies[0].vary[0].key"),
        ("scenario = 'thesis'\n[[studies]]\nname='a'\n[[studies.vary]]\nkey='control.epsilon'\nop='scale'\n"
         "values=['x']\n", "sweep.studies[0].vary[0].values"),
        ("scenario = 'thesis'\n[report]\ncriteria=[{metric='speed', threshold=1}]\n",
         "sweep.report.criteria[0].metric"),
        ("scenario = 'thesis\n", "invalid TOML"),
    ],
)
def test_malformed_sweep_fails_with_one_line_naming_the_field(tmp_path, capsys, body, field):
    path = write(tmp_path / "bad.toml", body)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and field in err, err
    assert not out.exists()


def test_unknown_shipped_sweep_and_bad_options(tmp_path, capsys):
    assert main(["sweep", "no-such-sweep", "--out", str(tmp_path)]) == 2
    assert "shipped: " in capsys.readouterr().err
    assert main(["sweep", "smoke", "--out", str(tmp_path), "--workers", "-1"]) == 2
    assert capsys.readouterr().err.startswith("error: --workers")


# ----------------------------------------------------------------------------- the table


def test_rows_are_the_metrics_of_simulate_run(smoke):
    """A sweep run is exactly simulate.run of the base scenario with the point's keys set."""
    s, out, _ = smoke
    rows = sw.read_csv(out / "results.csv")
    run = sw.expand(s)[1]  # epsilon = 0.05
    sc = scenarios.from_mapping(copy.deepcopy(run.mapping))
    assert sc.epsilon == 0.05 and sc.duration == 1.5
    expected = simulate.run(sc).metrics
    mine = [r for r in rows if r["run"] == 1]
    assert len(mine) == 2 * 3 and {r["status"] for r in mine} == {"ok"}
    for r in mine:
        m = expected["controllers"][r["controller"]][r["robot"]]
        assert r["position_error_max"] == m["position_error"]["max"]
        assert r["position_error_rms"] == m["position_error"]["rms"]
        assert r["formation_error_max"] == expected["team"][r["controller"]]["formation_error_max"]
        if r["robot"] != "leader":
            assert r["distance_error_final"] == m["distance_error"]["final"]


@pytest.mark.slow
def test_a_point_at_the_base_value_reproduces_the_base_run(tmp_path):
    """Setting a key to the value it already has changes nothing (the nominal run)."""
    s = sw.load(write(tmp_path / "s.toml", SMALL))
    out = sw.run_sweep(s, tmp_path / "o", progress=False)
    base = scenarios.load("thesis")
    import dataclasses

    nominal = simulate.run(dataclasses.replace(base, duration=1.0, record_dt=0.01,
                                               controllers=("pid", "flatness")))
    assert [{k: r[k] for k in ("controller", "robot", *sw.METRICS)} for r in out.rows] == [
        {k: r[k] for k in ("controller", "robot", *sw.METRICS)} for r in sw.metric_rows(nominal, 10.0)]


def test_table_layout_csv_and_parquet_agree(smoke):
    s, out, _ = smoke
    rows = sw.read_csv(out / "results.csv")
    assert list(rows[0]) == sw.columns(s)
    assert len(rows) == 4 * 2 * 3  # runs x controllers x robots
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert len(table) == len(rows)
    for a, b in zip(rows, table, strict=True):
        for k, v in a.items():
            w = b[k]
            assert (v is None and w is None) or v == w or float(v) == float(w), (k, v, w)
    summary = (out / "SUMMARY.md").read_text()
    assert "## Answers" in summary and "![epsilon](figures/epsilon.png)" in summary
    assert (out / "figures" / "epsilon.png").stat().st_size > 1000


# ----------------------------------------------------------------------------- backends


@pytest.mark.slow
def test_same_seeds_same_table_in_process_on_workers_and_on_dask(smoke, tmp_path):
    s, _, reference = smoke
    sw.run_sweep(s, tmp_path / "workers", workers=2, progress=False)
    assert (tmp_path / "workers" / "results.csv").read_bytes() == reference
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        sw.run_sweep(s, tmp_path / "dask", dask=cluster.scheduler_address, chunk_size=1, progress=False)
    assert (tmp_path / "dask" / "results.csv").read_bytes() == reference


@pytest.mark.slow
def test_cli_dask_local_cluster(smoke, tmp_path, capsys):
    _, _, reference = smoke
    assert main(["sweep", "smoke", "--out", str(tmp_path), "--dask", "local", "--workers", "1",
                 "--no-progress"]) == 0
    assert (tmp_path / "results.csv").read_bytes() == reference
    assert "dask local" in capsys.readouterr().out
    assert json.loads((tmp_path / "sweep.json").read_text())["executor"] == "dask local"


# ----------------------------------------------------------------------------- failures


@pytest.mark.slow
def test_divergence_is_recorded_and_the_sweep_goes_on(tmp_path):
    """dt = 0.05 s is beyond RK4's stability for the PID derivative filter (N = 100 rad/s)."""
    text = SMALL.replace('key = "control.epsilon"\nvalues = [0.01]', 'key = "dt"\nvalues = [0.05, 0.001]')
    text = text.replace("record_dt = 0.01", "record_dt = 0.05")
    out = sw.run_sweep(sw.load(write(tmp_path / "d.toml", text)), tmp_path / "o", progress=False)
    status = {(r["dt"], r["controller"]): (r["status"], r["reason"]) for r in out.rows}
    assert status[(0.05, "pid")][0] == "diverged" and "diverged_above" in status[(0.05, "pid")][1]
    assert status[(0.001, "pid")] == status[(0.001, "flatness")] == ("ok", None)  # the next run is fine
    assert "Failed or diverged" in (tmp_path / "o" / "SUMMARY.md").read_text()


def test_an_exception_is_recorded_as_failed(tmp_path, monkeypatch):
    real = simulate.run

    def flaky(sc, **kw):
        if sc.epsilon == 0.02:
            raise FloatingPointError("solver\nexploded")
        return real(sc, **kw)

    monkeypatch.setattr(simulate, "run", flaky)
    s = sw.load(write(tmp_path / "f.toml", SMALL.replace("values = [0.01]", "values = [0.01, 0.02]")))
    out = sw.run_sweep(s, tmp_path / "o", progress=False)
    failed = [r for r in out.rows if r["status"] == "failed"]
    assert len(failed) == 2 * 3 and {r["reason"] for r in failed} == {"FloatingPointError: solver exploded"}
    assert all(r["position_error_max"] is None for r in failed)
    assert out.failed_runs == 1 and {r["status"] for r in out.rows if r["control.epsilon"] == 0.01} == {"ok"}


# ----------------------------------------------------------------------------- resume


def test_max_chunks_then_resume_redoes_nothing(smoke, tmp_path):
    s, _, reference = smoke
    first = sw.run_sweep(s, tmp_path, max_chunks=1, progress=False)
    assert not first.complete and first.computed == 1 and not (tmp_path / "results.csv").exists()
    stamp = (tmp_path / "chunks" / "chunk-00000.json").stat().st_mtime_ns
    second = sw.run_sweep(s, tmp_path, progress=False)
    assert second.complete and second.resumed == 1 and second.computed == 1
    assert (tmp_path / "chunks" / "chunk-00000.json").stat().st_mtime_ns == stamp
    assert (tmp_path / "results.csv").read_bytes() == reference


def test_a_stale_chunk_is_recomputed(smoke, tmp_path):
    s, _, reference = smoke
    sw.run_sweep(s, tmp_path, progress=False)
    path = tmp_path / "chunks" / "chunk-00001.json"
    data = json.loads(path.read_text())
    data["fingerprint"] = "0" * 64  # as if the sweep file had changed
    path.write_text(json.dumps(data))
    again = sw.run_sweep(s, tmp_path, progress=False)
    assert again.resumed == 1 and again.computed == 1
    assert (tmp_path / "results.csv").read_bytes() == reference


@pytest.mark.slow
def test_killed_and_resumed_sweep_gives_the_uninterrupted_table(smoke, tmp_path):
    """SIGKILL after the first finished chunk (chunks of one run), then the same command."""
    _, _, reference = smoke
    cmd = [sys.executable, "-m", "flatsim", "sweep", "smoke", "--out", str(tmp_path), "--chunk-size", "1",
           "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    try:
        while not list((tmp_path / "chunks").glob("chunk-*.json")):
            assert proc.poll() is None, "the sweep ended before its first chunk"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    done = len(list((tmp_path / "chunks").glob("chunk-*.json")))
    assert 1 <= done < 4 and not (tmp_path / "results.csv").exists()
    resumed = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{done} resumed" in resumed.stdout
    assert (tmp_path / "results.csv").read_bytes() == reference


# ----------------------------------------------------------------------------- tolerance and progress


def test_tolerance_range_and_crossing():
    groups = [(0.0, [0.01]), (0.1, [0.02, 0.03]), (0.2, [0.04]), (0.3, [0.08]), (0.4, [None])]
    t = sw.tolerance(groups, 0.05, 0.0)
    assert (t.low, t.high, t.above, t.below) == (0.0, 0.2, 0.3, None)
    assert t.crossing == pytest.approx(0.2 + 0.1 * (0.05 - 0.04) / (0.08 - 0.04))
    two = sw.tolerance([(0.5, [0.09]), (0.8, [0.01]), (1.0, [0.0]), (1.5, [0.02]), (2.0, [0.06])], 0.05, 1.0)
    assert (two.low, two.high, two.below, two.above) == (0.8, 1.5, 0.5, 2.0)
    assert sw.tolerance([(0.0, [0.09])], 0.05, 0.0).low is None
    assert sw.tolerance([(0.0, [0.01]), (1.0, [0.02, None])], 0.05, 0.0).high == 0.0  # a failure exceeds


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_shows_runs_and_time_left_on_a_terminal_only():
    bar = sw.Progress(10, 2, stream=io.StringIO())
    bar.start -= 4.0  # four seconds for the first two new runs
    bar.advance(2)
    line = bar.line()  # 6 runs left at 2 s per run: 12 s
    assert "4/10 runs" in line and "0:04 elapsed" in line and "~0:12 left" in line
    assert bar.stream.getvalue() == ""  # not a terminal: off
    tty = _Terminal()
    bar = sw.Progress(10, 2, stream=tty)
    bar.advance(3)
    bar.close()
    assert "5/10" in tty.getvalue()  # drawn (by tqdm when installed, else the minimal bar)


def test_the_run_count_is_printed_before_starting(smoke, tmp_path):
    s, _, _ = smoke
    stream = io.StringIO()
    sw.run_sweep(s, tmp_path, max_chunks=1, stream=stream)
    first = stream.getvalue().splitlines()[0]  # 2 grid points + 2 draws, chunks of 2
    assert first == "smoke: 4 runs in 2 chunks, 0 chunks (0 runs) done before; running 1 chunks in process"


def test_numpy_draws_do_not_depend_on_global_state():
    np.random.seed(1)
    a = sw.run_seed(7, 0, 3, 1)
    np.random.seed(2)
    assert sw.run_seed(7, 0, 3, 1) == a != sw.run_seed(7, 0, 3, 2)


def test_shape_error_is_the_tracking_error_unless_the_leader_state_is_delayed(smoke):
    """Against the true leader pose (eq 27) the formation error equals the error against the
    follower's own reference when it receives the true state, and exceeds it under a delay."""
    s, _, _ = smoke
    run = sw.expand(s)[0]
    plain = simulate.run(scenarios.from_mapping(copy.deepcopy(run.mapping)))
    late = copy.deepcopy(run.mapping)
    late["perturbations"] = {"leader_delay": 0.2}
    delayed = simulate.run(scenarios.from_mapping(late))
    for ctrl in plain.scenario.controllers:
        for f in ("follower1", "follower2"):
            tracking = np.linalg.norm(plain.states[ctrl][f][:, :2] - plain.references[ctrl][f], axis=1)
            np.testing.assert_allclose(sw.shape_error(plain, ctrl, f), tracking, rtol=0, atol=1e-9)
        rows = {r["robot"]: r for r in sw.metric_rows(delayed, 10.0) if r["controller"] == ctrl}
        assert rows["follower1"]["shape_error_max"] > rows["follower1"]["position_error_max"] + 0.05


def test_order_sentence_and_head_to_head_name_who_leaves_the_criterion_first():
    vary = sw.Vary("x", ("k",), nominal=0.0, label="x")
    tol = {"pid": sw.tolerance([(0.0, [0.01]), (1.0, [0.02]), (2.0, [0.09])], 0.05, 0.0),
           "flatness": sw.tolerance([(0.0, [0.0]), (1.0, [0.09]), (2.0, [0.2])], 0.05, 0.0),
           "pid_as_printed": sw.tolerance([(0.0, [0.2]), (1.0, [0.2]), (2.0, [0.2])], 0.05, 0.0)}
    entry = {"vary": vary, "tolerances": tol}
    text = sw.order_sentence(entry)
    assert text.startswith("exceeded first by flatness (near 0.556), then PID (corrected) (near 1.43)")
    assert "PID (eq 68 as printed) beyond it already at the nominal 0" in text
    lines = sw.head_to_head([entry], ["pid", "flatness"])
    assert lines == ["- PID (corrected) against flatness, over 1 studies: PID (corrected) exceeds it first in 0, "
                     "flatness first in 1, both at the same tested value in 0, neither in 0."]


# ----------------------------------------------------------------------------- package layout


def test_sweep_and_scenarios_are_packages_of_small_modules_importing_only_public_names():
    import ast

    files = [*(ROOT / "flatsim" / "sweep").glob("*.py"), *(ROOT / "flatsim" / "scenarios").glob("*.py"),
             ROOT / "flatsim" / "schema.py"]
    assert len(files) > 10
    for path in files:
        text = path.read_text()
        assert text.count("\n") <= 600, path
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("flatsim"):
                private = [a.name for a in node.names if a.name.startswith("_")]
                assert not private, f"{path.name} imports {private} from {node.module}"
    assert callable(sw.cli) and sw.available() == ["robustness", "smoke"]  # what `python -m flatsim sweep` uses


# ----------------------------------------------------------------------------- inputs no sweep can break (issue 15)


def _one_vary(vary: str, study: str = "") -> str:
    return f"scenario = 'thesis'\n[base]\nduration = 1.0\n[[studies]]\nname = 'a'\n{study}[[studies.vary]]\n{vary}\n"


@pytest.mark.parametrize(
    ("vary", "message"),
    [
        ("key = 'control.epsilon'\nop = 'scale'\nexponent = -1\nvalues = [0.0, 2.0]",
         "sweep.studies[0].vary[0].values: scale factors must be > 0, got [0.0, 2.0]"),
        ("key = 'control.epsilon'\nop = 'scale'\nvalues = [-2.0]",
         "sweep.studies[0].vary[0].values: scale factors must be > 0"),
        ("key = 'control.epsilon'\nop = 'scale'\nexponent = 1e300\nvalues = [2.0]",
         "sweep.studies[0].vary[0].exponent: magnitude must be <= 1e+09"),
        ("key = 'control.epsilon'\nop = 'scale'\nexponent = 11\nvalues = [2.0]",
         "sweep.studies[0].vary[0].exponent: magnitude must be <= 10.0"),
        ("key = 'control.epsilon'\nvalues = [1e308]", "sweep.studies[0].vary[0].values[0]: magnitude must be <= 1e+09"),
        ("key = 'control.epsilon'\nrange = [-1e308, 1e308]", "sweep.studies[0].vary[0].range[0]: magnitude"),
        ("key = 'control.epsilon'\nop = 'scale'\nexponent = 10\nvalues = [1e9]",
         "scenario.control.epsilon: magnitude must be <= 1e+09, got 1e+88"),
    ],
)
def test_scale_and_range_inputs_fail_with_one_line(tmp_path, vary, message):
    study = "draws = 2\n" if "range" in vary else ""
    with pytest.raises(sw.SweepError) as info:
        sw.load(write(tmp_path / "s.toml", _one_vary(vary, study)))
    assert message in str(info.value) and "\n" not in str(info.value), str(info.value)


@pytest.mark.parametrize(
    ("study", "runs"),
    [("draws = 10000000\n", "10000000 runs"), ("repeats = 10000000\n", "10000000 runs"),
     ("draws = 4\nrepeats = 2501\n", "10004 runs")],
)
def test_too_many_runs_fail_before_expanding(tmp_path, study, runs):
    vary = "key = 'control.epsilon'\nvalues = [0.01]" if "draws" not in study else \
        "key = 'control.epsilon'\nrange = [0.01, 0.02]"
    with pytest.raises(ResourceError) as info:
        sw.load(write(tmp_path / "s.toml", _one_vary(vary, study)))
    assert runs in str(info.value) and "exceed the limit of 10000" in str(info.value)


def test_a_huge_grid_is_counted_not_expanded_and_the_limit_can_be_raised(tmp_path, monkeypatch):
    """200 x 200 x 200 = 8 000 000 points: the product of the sizes, refused without building them."""
    values = "values = [" + ", ".join(str(0.01 + i * 1e-4) for i in range(200)) + "]"
    body = "scenario = 'thesis'\n[[studies]]\nname = 'a'\n" + "".join(
        f"[[studies.vary]]\nname = 'p{i}'\nkey = 'control.epsilon'\n{values}\n" for i in range(3))
    path = write(tmp_path / "grid.toml", body)
    with pytest.raises(ResourceError, match=r"^sweep: 8000000 runs \(a: 8000000\) exceed the limit of 10000"):
        sw.load(path)
    small = write(tmp_path / "small.toml", SMALL.replace("values = [0.01]", "values = [0.01, 0.02, 0.03]"))
    with pytest.raises(ResourceError, match="3 runs"):
        sw.load(small, max_runs=2)  # the caller's limit (--max-runs)
    monkeypatch.setenv("FLATSIM_MAX_RUNS", "2")
    with pytest.raises(ResourceError, match="exceed the limit of 2 "):
        sw.load(small)
    assert len(sw.expand(sw.load(small, max_runs=3))) == 3
    write(small, "max_runs = 3\n" + small.read_text())
    assert len(sw.expand(sw.load(small))) == 3  # the file's own limit
    monkeypatch.setenv("FLATSIM_MAX_RUNS", "lots")
    with pytest.raises(sw.SweepError, match="^FLATSIM_MAX_RUNS: expected a whole number"):
        sw.run_limit()


def test_the_code_version_is_in_the_chunk_fingerprint(smoke, monkeypatch):
    s, _, _ = smoke
    runs = sw.expand(s)
    before = [c.fingerprint for c in sw.chunks(s, runs)]
    assert expansion.code_version().startswith(__import__("flatsim").__version__ + "+")
    monkeypatch.setattr(expansion, "code_version", lambda: "0.0.0+edited")
    after = [c.fingerprint for c in sw.chunks(s, runs)]
    assert len(set(before) | set(after)) == 4  # every chunk changes: a resume recomputes it


def test_shipped_sweeps_are_found_from_a_folder_holding_a_flatsim_folder(tmp_path):
    (tmp_path / "flatsim").mkdir()  # shadows the package as a namespace package (editable installs)
    code = "from flatsim.sweep import available, load; print(available(), load('smoke').name)"
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0 and done.stdout.strip() == "['robustness', 'smoke'] smoke", done.stderr


def _children(pid: int) -> set[int]:
    out = set()
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat_file.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat_file.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table in /proc (Linux)")
@pytest.mark.slow
def test_a_killed_workers_sweep_leaves_no_worker_behind(tmp_path):
    cmd = [sys.executable, "-m", "flatsim", "sweep", "smoke", "--out", str(tmp_path), "--workers", "2",
           "--chunk-size", "1", "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    workers: set[int] = set()
    try:
        while len(workers) < 2:  # the spawn helper (resource tracker) is a child too: wait for both workers
            assert proc.poll() is None and time.monotonic() < deadline
            workers = {c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()}
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    deadline = time.monotonic() + 10 * execute.PARENT_POLL + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers)


class _Silent:
    """A loopback TCP listener that accepts and never answers (or answers like an HTTP server)."""

    def __init__(self, reply: bytes = b""):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.reply, self.open = reply, []
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        threading.Thread(target=self.serve, daemon=True).start()

    def serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.open.append(conn)
            if self.reply:
                conn.sendall(self.reply)

    def close(self) -> None:
        self.sock.close()
        for c in self.open:
            c.close()


@pytest.mark.parametrize("peer", ["silent", "http", "tls", "inproc", "scheme", "closed"])
def test_a_dask_address_that_is_no_scheduler_fails_in_time_with_one_line(peer):
    server = _Silent(b"HTTP/1.0 200 OK\r\nContent-Length: 2\r\n\r\nhi" if peer == "http" else b"")
    address = {"tls": "tls://127.0.0.1:1", "inproc": "inproc://nothing", "scheme": "http://127.0.0.1:1",
               "closed": "tcp://127.0.0.1:1"}.get(peer, server.address)
    start = time.monotonic()
    try:
        with pytest.raises(sw.SweepError) as info:
            execute.check_scheduler(address, timeout=2.0)
    finally:
        server.close()
    message = str(info.value)
    assert time.monotonic() - start < 2.0 + 3.0, "the time limit did not hold"
    assert message.startswith("--dask: ") and address in message and "\n" not in message, message
