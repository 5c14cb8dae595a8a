"""What ``flatsim simulate`` writes, fast (issue 14 item 5): ``--quick``, the file set, the GIF, parallel figures.

No test is timed (timings are in the integrator's report and ``make bench``); these check that
the faster paths write what the slow ones promised: the dissertation's figures 10-33 for the
thesis scenario, a GIF whose frames follow the run, and the same PNG bytes from worker
processes as from this one.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from PIL import Image

from flatsim import animate, plots, postprocess, results, scenarios, simulate
from flatsim.__main__ import main

#: one PNG per figure of the dissertation's chapters 4-5 (Figures 10-33; Figures 26 and 31 hold the
#: distance and the bearing of follower 2 in one figure, as the dissertation prints them), then the
#: team figures and the overview that README.md promises
THESIS_FIGURES = {
    "fig10_plan_position.png", "fig11_plan_velocity.png", "fig12_plan_acceleration.png",
    "fig13_leader_open_loop.png", "fig14_leader_flatness.png", "fig15_formation_references.png",
    "fig16_follower1_open_loop_tracking.png", "fig17_follower1_open_loop_distance.png",
    "fig18_follower1_open_loop_bearing.png", "fig19_follower2_open_loop_tracking.png",
    "fig20_follower2_open_loop_distance.png", "fig21_follower2_open_loop_bearing.png",
    "fig22_follower1_pid_tracking.png", "fig23_follower1_pid_distance.png", "fig24_follower1_pid_bearing.png",
    "fig25_follower2_pid_tracking.png", "fig26_follower2_pid_formation.png",
    "fig27_follower1_flatness_tracking.png", "fig28_follower1_flatness_distance.png",
    "fig29_follower1_flatness_bearing.png", "fig30_follower2_flatness_tracking.png",
    "fig31_follower2_flatness_formation.png", "fig32_pid_vs_flatness_paths.png",
    "fig33_pid_vs_flatness_formation.png",
    "team_formation_error.png", "team_min_distance.png", "team_paths.png", "overview_formation.png",
}
DATA_FILES = {"metrics.json", "REPORT.md", "timeseries.npz"}

SHORT = """name = "short"
duration = {duration}
dt = 0.05
controllers = ["flatness"]
[leader]
start = [0.0, 0.0, 0.0]
goal = [0.5, 0.0, 0.0]
flatness = {{ rho0_x = 2.0, rho1_x = 1.0, rho0_y = 9.0, rho1_y = 6.0 }}
[formation]
n_followers = 2
shape = "line"
"""


@pytest.fixture(scope="module")
def short_thesis():
    """The thesis scenario (4 controllers, 2 followers: every figure name) over 2 s at 10 ms."""
    sc = dataclasses.replace(scenarios.load("thesis"), duration=2.0, dt=0.01)
    return postprocess.attach(simulate.run(sc, backend="numpy"))


def _short(tmp_path, duration=1.0):
    path = tmp_path / "short.toml"
    path.write_text(SHORT.format(duration=duration))
    return path


def test_figure_list_has_one_png_per_dissertation_figure(short_thesis):
    names = [name for name, *_ in plots.figure_jobs(short_thesis)]
    assert set(names) == THESIS_FIGURES and len(names) == len(THESIS_FIGURES)
    numbers = sorted(int(m.group(1)) for n in names if (m := re.match(r"fig(\d+)_", n)))
    assert numbers == list(range(10, 34))


def test_full_save_writes_the_promised_files_and_links_every_figure(short_thesis, tmp_path):
    saved = results.save(short_thesis, tmp_path / "out", animation=True, workers=0)
    assert set(saved.files) == THESIS_FIGURES | DATA_FILES | {"formation.gif"}
    assert {name for name, _ in saved.figures} == THESIS_FIGURES
    report = (saved.directory / "REPORT.md").read_text()
    linked = set(re.findall(r"\]\(([^)]+\.png)\)", report))
    assert linked == THESIS_FIGURES
    assert "[formation.gif](formation.gif)" in report
    assert set(saved.timings) == {"timeseries", "animation", "figures", "report"}


def test_parallel_figures_are_the_serial_figures_byte_for_byte(short_thesis, tmp_path):
    serial = results.save(short_thesis, tmp_path / "serial", workers=0)
    parallel = results.save(short_thesis, tmp_path / "parallel", workers=1)
    assert parallel.figures == serial.figures  # same names, titles and report order
    assert parallel.files == serial.files
    for name, _ in serial.figures:
        assert (tmp_path / "parallel" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes(), name


def test_a_pool_that_cannot_start_draws_every_figure_here(short_thesis, tmp_path, monkeypatch):
    import os
    from pathlib import Path

    # os.fspath(result_file, rc) raises TypeError: every worker dies in its initialiser, the pool breaks
    monkeypatch.setattr(plots, "_start_worker", os.fspath)
    run = plots.FigureRun(short_thesis, tmp_path, workers=1)
    assert run.pool is not None and run._result_file is not None
    handed_over = Path(run._result_file)
    names = [name for name, _ in run.finish()]
    assert names == [name for name, *_ in plots.figure_jobs(short_thesis)]
    assert all((tmp_path / n).stat().st_size > 5000 for n in names)
    assert not list(tmp_path.glob(".*")) and not handed_over.exists()  # no temporary file left


def test_quick_writes_metrics_and_report_only(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", str(_short(tmp_path)), "--out", str(out), "--quick",
                 "--backend", "numpy"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["REPORT.md", "metrics.json"]
    report = (out / "REPORT.md").read_text()
    assert "## Metrics" in report and ".png" not in report and ".gif" not in report
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith(f"wrote {out}: metrics.json, REPORT.md and 0 figures in ")


def test_help_documents_quick_and_workers(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--quick metrics.json and REPORT.md only: no figures, no formation.gif, no timeseries.npz" in text
    assert "--workers N" in text
    with pytest.raises(SystemExit):
        main(["animate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"{animate.FPS} per second" in text and f"at most {animate.MAX_PLAYBACK:g} s" in text


@pytest.mark.parametrize("argv, flag", [(["simulate", "--workers", "-1"], "--workers"),
                                        (["animate", "RES", "--frames", "1"], "--frames")])
def test_bad_counts_exit_2_naming_the_flag(tmp_path, capsys, monkeypatch, argv, flag):
    if argv[0] == "simulate":
        argv = [*argv, "--scenario", str(_short(tmp_path)), "--out", str(tmp_path / "o"), "--backend", "numpy"]
    else:
        res = tmp_path / "res"
        results.save(simulate.run(scenarios.load(str(_short(tmp_path))), backend="numpy"), res, figures=False)
        argv = [argv[0], str(res), *argv[2:]]
    runs = []
    monkeypatch.setattr(simulate, "run", lambda *a, **k: runs.append(a) or pytest.fail("simulated"))
    assert main(argv) == 2
    assert runs == []  # refused before simulating
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {flag}: ")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("duration, frames, speedup", [(15.0, 76, 2), (1.0, 11, 1), (8.0, 81, 1), (20.0, 68, 3)])
def test_default_frames_play_at_a_whole_speedup_within_the_playback_limit(duration, frames, speedup):
    time = np.arange(round(duration / 1e-3) + 1) * 1e-3
    idx, got = animate.frame_indices(time)
    assert got == speedup and len(idx) == frames
    assert idx[0] == 0 and idx[-1] == len(time) - 1
    # one frame every speedup / FPS seconds of simulated time, on the recorded samples
    steps = np.diff(time[idx])
    assert np.allclose(steps[: len(steps) - 1], speedup / animate.FPS)
    assert len(idx) / animate.FPS <= animate.MAX_PLAYBACK + 1 / animate.FPS
    assert len(time[idx]) / animate.FPS > duration / speedup  # every simulated instant shown


def test_fixed_frame_count_spreads_them_evenly():
    idx, speedup = animate.frame_indices(np.linspace(0.0, 15.0, 15001), frames=5)
    assert speedup == 0 and idx.tolist() == [0, 3750, 7500, 11250, 15000]


def _leader_tip(frame: Image.Image) -> np.ndarray:
    """Pixel (column, row) of the rightmost red pixel (tab:red, RGB 214, 39, 40: the leader) of a decoded frame."""
    rgb = np.asarray(frame.convert("RGB")).astype(int)
    rows, cols = np.nonzero(np.abs(rgb - [214, 39, 40]).sum(axis=-1) < 90)
    assert len(cols) >= 3
    return np.array([cols.max(), np.median(rows)])


def test_gif_has_the_frames_size_and_rate_and_follows_the_leader(tmp_path):
    res = tmp_path / "res"
    sc = scenarios.load(str(_short(tmp_path, duration=1.0)))
    results.save(simulate.run(sc, backend="numpy"), res, figures=False, animation=True)
    gif = Image.open(res / "formation.gif")
    assert gif.size == (560, 360)  # 7 x 4.5 in at 80 dpi
    assert gif.n_frames == 11  # t = 0, 0.1, ..., 1.0 s: a 1 s run plays in real time at 10 fps
    assert gif.info["duration"] == 100 and gif.info["loop"] == 0
    gif.seek(0)
    first = _leader_tip(gif)
    gif.seek(gif.n_frames - 1)
    last = _leader_tip(gif)
    # the leader drives from (0, 0) to (0.5, 0): about 0.5 m right on the image (x spans 0.7 m in
    # about 140 px here), on the same row
    assert 80 < last[0] - first[0] < 150 and abs(last[1] - first[1]) <= 2
    with np.load(res / "timeseries.npz") as data:
        x = data["flatness/leader/state"][:, 0]
    assert x[0] == pytest.approx(0.0, abs=1e-9) and x[-1] == pytest.approx(0.5, abs=0.02)


def test_gif_frames_decode_to_the_rendered_frames(tmp_path):
    """One palette for every frame and the unchanged pixels transparent: decoding gives each frame back."""
    sc = scenarios.load(str(_short(tmp_path, duration=1.0)))
    data = results.timeseries_arrays(simulate.run(sc, backend="numpy"))
    images, fps = animate.render_frames(data)
    animate.write_animation(data, tmp_path / "a.gif")
    gif = Image.open(tmp_path / "a.gif")
    assert fps == animate.FPS and gif.n_frames == len(images)
    for k, image in enumerate(images):
        gif.seek(k)
        decoded = np.asarray(gif.convert("RGB")).astype(int)
        rendered = np.asarray(image).astype(int)
        # within the 255-colour palette's rounding, and exact on almost every pixel
        assert np.abs(decoded - rendered).max() <= 64
        assert np.mean(np.abs(decoded - rendered).sum(axis=-1) > 24) < 0.01
    assert not np.array_equal(np.asarray(images[0]), np.asarray(images[-1]))


def test_default_workers_counts_idle_cores_beyond_the_first(monkeypatch):
    import os

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3}, raising=False)
    for load, expected in [(0.0, 3), (0.5, 3), (1.5, 2), (3.2, 0), (9.0, 0)]:
        monkeypatch.setattr(os, "getloadavg", lambda load=load: (load, load, load))
        assert plots.default_workers() == expected, load
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert plots.default_workers() == 0  # one core: nothing to gain
