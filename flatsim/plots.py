"""Figures of the dissertation (Figures 10-33) and an overview of the formation.

Each function draws one PNG; :func:`figure_jobs` lists every figure the simulated
controllers allow (a new figure is registered there), :func:`all_figures` writes them and
returns ``[(file name, title)]`` for the report, in this process or also on spawned worker
processes (:class:`FigureRun`, the same bytes either way); :func:`torque_figure` draws the
post-step's torque-plant runs from a ``metrics`` mapping.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt  # the CLI selects Agg (MPLBACKEND); notebooks keep their inline backend
import numpy as np  # noqa: E402

from flatsim import model  # noqa: E402
from flatsim.io import confined, write_atomic  # noqa: E402
from flatsim.postprocess import KEY as POSTPROCESS_KEY  # noqa: E402

STYLE = {
    "open_loop": dict(color="tab:gray", label="open loop"),
    "pid_as_printed": dict(color="tab:orange", label="PID (eq 68 as printed)"),
    "pid": dict(color="tab:red", label="PID (corrected)"),
    "flatness": dict(color="tab:blue", label="flatness"),
}


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    write_atomic(path, lambda p: fig.savefig(p, dpi=90, format="png"))
    plt.close(fig)


def _measure(result, variant: str, robot: str) -> np.ndarray:
    parent = {f.name: f.parent for f in result.scenario.followers}[robot]
    return model.formation_measure(result.states[variant][parent][:, :3], result.states[variant][robot][:, :2])


def _geometry(result, robot: str) -> tuple[float, float]:
    f = {f.name: f for f in result.scenario.followers}[robot]
    return f.l, f.phi


def plan_figure(result, order: int, path: Path, title: str) -> None:
    """Figures 10-12: the leader's flat outputs and their derivatives."""
    t = result.time
    jet = result.plan.eval(t, order=order)[:, order]
    names = ["", "velocity ", "acceleration "][order]
    units = ["m", "m/s", "m/s²"][order]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(t, jet[:, 0], label=f"$F_1$ {names}(x)")
    ax.plot(t, jet[:, 1], label=f"$F_2$ {names}(y)")
    ax.set(xlabel="t (s)", ylabel=units, title=title)
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path)


def tracking_figure(result, variants: list[str], robot: str, path: Path, title: str) -> None:
    """F1 and F2 of a robot against its reference (Figures 13-14, 16, 19, 22, 25, 27, 30)."""
    t = result.time
    fig, axes = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    for i, ax in enumerate(axes):
        ref = result.references[variants[-1]][robot][:, i]
        ax.plot(t, ref, "k--", lw=1.2, label="reference")
        for v in variants:
            ax.plot(t, result.states[v][robot][:, i], **STYLE[v])
        ax.set(ylabel=f"$F_{i + 1}$ ({'xy'[i]}, m)")
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("t (s)")
    _save(fig, path)


def formation_figure(result, variants: list[str], robot: str, which: tuple[int, ...], path: Path, title: str) -> None:
    """Separation distance (0) and/or bearing (1) of a follower (Figures 17-18, 20-21, 23-24, 26, 28-29, 31, 33)."""
    t = result.time
    fig, axes = plt.subplots(len(which), 1, figsize=(6, 2.8 * len(which)), sharex=True, squeeze=False)
    geometry = _geometry(result, robot)
    for ax, k in zip(axes[:, 0], which, strict=True):
        ax.axhline(geometry[k], color="k", ls="--", lw=1.2, label="desired")
        for v in variants:
            ax.plot(t, _measure(result, v, robot)[:, k], **STYLE[v])
        ax.set(ylabel=["separation distance l (m)", "bearing φ (rad)"][k])
        ax.grid(alpha=0.3)
    axes[0, 0].set_title(title)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    _save(fig, path)


def references_figure(result, path: Path, title: str) -> None:
    """Figure 15: the leader's plan and the followers' references in the plane."""
    t = result.time
    fig, ax = plt.subplots(figsize=(6, 4))
    plan_xy = result.plan.eval(t, order=0)[:, 0]
    ax.plot(plan_xy[:, 0], plan_xy[:, 1], "k", label="leader plan")
    variant = "open_loop" if "open_loop" in result.references else result.primary
    followers = [f.name for f in result.scenario.followers]
    if len(followers) <= MAX_LEGEND:
        for name in followers:
            ref = result.references[variant][name]
            ax.plot(ref[:, 0], ref[:, 1], "--", label=f"{name} reference")
    else:
        _colored_paths(fig, ax, [result.references[variant][n] for n in followers], "follower (index)", ls="--")
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title, aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def xy_comparison_figure(result, variants: list[str], path: Path, title: str) -> None:
    """Figure 32: the first two followers' paths in the plane, PID against flatness.

    Colour: the controller; line style: the follower (solid follower 1, dash-dot follower 2);
    thin black dashes: the references.
    """
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(7, 4.5))
    followers = [f.name for f in result.scenario.followers][:2]
    styles = ["-", "-."]
    for f, ls in zip(followers, styles, strict=False):
        ref = result.references[variants[-1]][f]
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=0.8)
        for v in variants:
            st = result.states[v][f]
            ax.plot(st[:, 0], st[:, 1], ls=ls, lw=1.3, color=STYLE[v]["color"])
    handles = [Line2D([], [], color=STYLE[v]["color"], label=STYLE[v]["label"]) for v in variants]
    handles += [Line2D([], [], color="0.3", ls=ls, label=f) for f, ls in zip(followers, styles, strict=False)]
    handles.append(Line2D([], [], color="k", ls="--", lw=0.8, label="reference"))
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title, aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    _save(fig, path)


def draw_robot(ax, pose, size: float, color) -> None:
    """A robot body as a triangle pointing along its heading."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    body = np.array([[1.0, 0.0], [-0.6, 0.5], [-0.6, -0.5], [1.0, 0.0]]) * size
    R = np.array([[c, -s], [s, c]])
    pts = body @ R.T + [x, y]
    ax.fill(pts[:, 0], pts[:, 1], color=color, alpha=0.8)


def _time_labels(ax, points: np.ndarray, times: np.ndarray, min_gap: float) -> None:
    """Label ``points`` with their times, skipping a label closer than ``min_gap`` to one already placed."""
    placed: list[np.ndarray] = []
    order = [len(points) - 1, *range(len(points) - 1)]  # the final time always shows
    for k in order:
        if all(np.hypot(*(points[k] - q)) >= min_gap for q in placed):
            placed.append(points[k])
            ax.annotate(f"{times[k]:.0f} s", points[k], fontsize=7, xytext=(3, 3), textcoords="offset points")


def _colored_paths(fig, ax, paths: list[np.ndarray], label: str, ls: str = "-", lw: float = 0.8) -> None:
    """Many paths ``(n_t, >=2)`` as one LineCollection coloured by their index, with a colour bar."""
    from matplotlib.collections import LineCollection

    lines = LineCollection([p[:, :2] for p in paths], cmap="viridis", linestyles=ls, linewidths=lw)
    lines.set_array(np.arange(1, len(paths) + 1))
    ax.add_collection(lines)
    ax.autoscale_view()
    fig.colorbar(lines, ax=ax, label=label, fraction=0.04)


def overview_figure(result, variant: str, path: Path, title: str, instants: int = 6) -> None:
    """The formation in the plane: paths, plan, and robot poses at a few instants.

    Up to :data:`MAX_LEGEND` robots each has a colour and a legend entry; beyond, the
    followers are coloured by their index on a colour map.
    """
    fig, ax = plt.subplots(figsize=(7, 4.5))
    plan_xy = result.plan.eval(result.time, order=0)[:, 0]
    ax.plot(plan_xy[:, 0], plan_xy[:, 1], "k--", lw=1, label="leader plan")
    robots = list(result.states[variant])
    idx = np.linspace(0, len(result.time) - 1, instants).astype(int)
    many = len(robots) > MAX_LEGEND
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    cmap = plt.get_cmap("viridis")
    for n, robot in enumerate(robots):
        st = result.states[variant][robot]
        col = "k" if many and robot == "leader" else (cmap(n / len(robots)) if many else colors[n % len(colors)])
        ax.plot(st[:, 0], st[:, 1], color=col, lw=0.6 if many else 1.2, label=None if many else robot)
        size = 0.04 if not many else 0.02
        for k in idx:
            draw_robot(ax, st[k, :3], size, col)
    if len(robots) <= 50:
        for k in idx:
            pts = np.array([result.states[variant][r][k, :2] for r in robots])
            ax.plot(pts[:, 0], pts[:, 1], color="0.6", lw=0.6)
    lead = result.states[variant][robots[0]][idx, :2]
    allxy = np.concatenate([result.states[variant][r][:, :2] for r in robots])
    span = float(max(np.ptp(allxy[:, 0]), np.ptp(allxy[:, 1]), 1e-9))
    _time_labels(ax, lead, result.time[idx], 0.06 * span)
    if many:
        sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, len(robots) - 1))
        fig.colorbar(sm, ax=ax, label="robot (index)", fraction=0.04)
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title, aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def team_error_figure(result, path: Path, title: str) -> None:
    """The followers' position-error envelope over time: min to max band and median, per controller."""
    fig, ax = plt.subplots(figsize=(7, 3.8))
    t = result.time
    for v in result.scenario.controllers:
        errs = np.stack([np.linalg.norm(result.states[v][f.name][:, :2] - result.references[v][f.name], axis=-1)
                         for f in result.scenario.followers])
        style = STYLE.get(v, {"color": None, "label": v})
        ax.fill_between(t, errs.min(axis=0), errs.max(axis=0), color=style["color"], alpha=0.2, lw=0)
        ax.plot(t, np.median(errs, axis=0), color=style["color"], label=f"{style['label']} (median, min-max band)")
    ax.set(xlabel="t (s)", ylabel="follower position error |p - p_ref| (m)", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def team_distance_figure(result, path: Path, title: str) -> None:
    """The smallest distance between any two robots over time, per controller, against the safety radius."""
    from flatsim.metrics import closest_approach

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for v in result.scenario.controllers:
        xy = np.stack([st[:, :2] for st in result.states[v].values()], axis=1)
        minima = closest_approach(result.time, xy)[3]
        style = STYLE.get(v, {"color": None, "label": v})
        ax.plot(result.time, minima, color=style["color"], label=style["label"])
    ax.axhline(result.scenario.safety_radius, color="k", ls="--", lw=1, label="safety radius")
    ax.set(xlabel="t (s)", ylabel="min inter-robot distance (m)", title=title)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def team_paths_figure(result, variant: str, path: Path, title: str) -> None:
    """Every robot's path under ``variant``, followers coloured by their index, the leader in black."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    followers = [f.name for f in result.scenario.followers]
    _colored_paths(fig, ax, [result.states[variant][n] for n in followers], "follower (index)")
    lead = result.states[variant]["leader"]
    ax.plot(lead[:, 0], lead[:, 1], "k", lw=1.5, label="leader")
    ax.plot(lead[0, 0], lead[0, 1], "ko", ms=4)
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title, aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


#: more robots than this: colour maps instead of legends, team figures instead of per-robot ones
MAX_LEGEND = 12
#: followers with their own tracking and formation figures (the first two carry the thesis numbers)
MAX_ROBOT_FIGURES = 12


#: at most this many samples per plotted line
MAX_POINTS = 2000


def thinned(result, max_points: int = MAX_POINTS):
    """A copy of ``result`` keeping every k-th sample, so that figures stay cheap to draw."""
    import dataclasses

    k = max(1, int(np.ceil(len(result.time) / max_points)))
    if k == 1:
        return result
    idx = np.unique(np.append(np.arange(0, len(result.time), k), len(result.time) - 1))

    def pick(d: dict) -> dict:
        return {key: (pick(v) if isinstance(v, dict) else v[idx]) for key, v in d.items()}

    return dataclasses.replace(result, time=result.time[idx], states=pick(result.states),
                               references=pick(result.references), inputs=pick(result.inputs))


#: one figure to draw: ``(file name, title, draw, args)``, drawn as ``draw(result, *args, path, title)``;
#: ``draw`` is a function of this module and ``args`` plain values, so a job pickles to a worker process
FigureJob = tuple[str, str, Callable[..., None], tuple]


def figure_jobs(result) -> list[FigureJob]:
    """Every figure the simulated controllers allow, in report order (:func:`all_figures` draws them).

    The dissertation's Figures 10-33 (follower 1 and 2 carry its numbers), per-robot
    tracking and formation figures for every further follower when the team has at most
    :data:`MAX_ROBOT_FIGURES` followers, team figures (error envelope, closest approach,
    paths on a colour map) for any team with followers, and the overview. File names are
    built from robot names; :func:`all_figures` confines them to its output folder.
    """
    have = set(result.scenario.controllers)
    followers = [f.name for f in result.scenario.followers]
    pid = [v for v in ("pid_as_printed", "pid") if v in have]
    jobs: list[FigureJob] = []

    def add(name: str, title: str, draw: Callable[..., None], *args) -> None:
        jobs.append((name, title, draw, args))

    for order, fig_no, what in ((0, 10, "flat output trajectories"), (1, 11, "velocity trajectories"),
                                (2, 12, "acceleration trajectories")):
        add(f"fig{fig_no}_plan_{['position', 'velocity', 'acceleration'][order]}.png",
            f"Figure {fig_no}: {what} of the leader plan", plan_figure, order)
    if "open_loop" in have:
        add("fig13_leader_open_loop.png", "Figure 13: leader open-loop tracking", tracking_figure, ["open_loop"],
            "leader")
    if "flatness" in have:
        add("fig14_leader_flatness.png", "Figure 14: leader with the flatness controller", tracking_figure,
            ["flatness"], "leader")
    if followers:
        add("fig15_formation_references.png", "Figure 15: formation reference trajectories", references_figure)
    numbers = {
        ("open_loop", 0): (16, 17, 18), ("open_loop", 1): (19, 20, 21),
        ("pid", 0): (22, 23, 24), ("pid", 1): (25, 26, 26),
        ("flatness", 0): (27, 28, 29), ("flatness", 1): (30, 31, 31),
    }
    groups = {"open_loop": ["open_loop"] if "open_loop" in have else [], "pid": pid,
              "flatness": ["flatness"] if "flatness" in have else []}
    per_robot = followers if len(followers) <= MAX_ROBOT_FIGURES else followers[:2]
    for group, variants in groups.items():
        if not variants:
            continue
        label = {"open_loop": "open loop", "pid": "PID", "flatness": "flatness"}[group]
        for i, robot in enumerate(per_robot):
            if i >= 2:  # beyond the dissertation's two followers: unnumbered, distance and bearing in one
                add(f"{robot}_{group}_tracking.png", f"{robot} {label} F1/F2 tracking", tracking_figure, variants,
                    robot)
                add(f"{robot}_{group}_formation.png", f"{robot} {label} separation distance and bearing",
                    formation_figure, variants, robot, (0, 1))
                continue
            n_track, n_dist, n_bear = numbers[(group, i)]
            add(f"fig{n_track}_{robot}_{group}_tracking.png", f"Figure {n_track}: {robot} {label} F1/F2 tracking",
                tracking_figure, variants, robot)
            if n_dist == n_bear:
                add(f"fig{n_dist}_{robot}_{group}_formation.png",
                    f"Figure {n_dist}: {robot} {label} separation distance and bearing", formation_figure, variants,
                    robot, (0, 1))
            else:
                add(f"fig{n_dist}_{robot}_{group}_distance.png",
                    f"Figure {n_dist}: {robot} {label} separation distance", formation_figure, variants, robot, (0,))
                add(f"fig{n_bear}_{robot}_{group}_bearing.png", f"Figure {n_bear}: {robot} {label} bearing",
                    formation_figure, variants, robot, (1,))
    if pid and "flatness" in have and followers:
        add("fig32_pid_vs_flatness_paths.png", "Figure 32: follower paths, PID against flatness", xy_comparison_figure,
            [*pid, "flatness"])
        add("fig33_pid_vs_flatness_formation.png",
            f"Figure 33: {followers[0]} distance and bearing, PID against flatness", formation_figure,
            [*pid, "flatness"], followers[0], (0, 1))
    if followers:
        add("team_formation_error.png", f"Team: follower position error envelope ({len(followers)} followers)",
            team_error_figure)
        add("team_min_distance.png", "Team: smallest inter-robot distance", team_distance_figure)
        add("team_paths.png", f"Team: paths under {result.primary} control, followers by index", team_paths_figure,
            result.primary)
    add("overview_formation.png", f"Overview: the formation under {result.primary} control", overview_figure,
        result.primary)
    return jobs


def default_workers() -> int:
    """Figure worker processes worth starting now: one per idle core beyond the first (0 on a busy machine).

    A worker costs an interpreter start and a Matplotlib import (about 2 s of CPU) and only
    pays when it has a core to itself: on this project's 2-core machine at load 6-7 the thesis
    run took 21-23 s with no worker against 27-34 s with one. Idle cores are the usable cores
    minus the 1-minute load average.
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    try:
        idle = cores - os.getloadavg()[0]
    except (AttributeError, OSError):  # no load average on this platform
        idle = float(cores)
    return max(0, min(cores - 1, int(idle), MAX_WORKERS))


#: figure worker processes at most (a worker costs an interpreter start and a Matplotlib import)
MAX_WORKERS = 4
#: fewer figures than this are drawn in process (a worker's start costs about as much as a few figures)
MIN_PARALLEL = 8

_WORKER_RESULT = None


def _start_worker(result_file: str, rc: dict) -> None:
    """Worker initialiser: Agg, the parent's rcParams (so a figure is the same bytes either way), the result.

    The result comes through a private temporary file, not the process's start arguments:
    a start message beyond a pipe's buffer would block the parent until the worker had
    imported Matplotlib. A worker whose parent dies exits at once (an idle worker of a killed
    parent would otherwise wait forever for its next figure).
    """
    import multiprocessing
    import pickle
    import signal
    import threading

    global _WORKER_RESULT
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and shuts the pool down
    parent = multiprocessing.parent_process()
    if parent is not None:  # a parent killed (SIGKILL) cannot shut the pool down: go with it
        threading.Thread(target=_exit_with, args=(parent,), daemon=True).start()
    plt.switch_backend("Agg")
    matplotlib.rcParams.update(rc)
    with open(result_file, "rb") as f:
        _WORKER_RESULT = pickle.load(f)  # noqa: S301 -- our own file, mode 0600, written just before


def _exit_with(parent) -> None:
    parent.join()  # returns when the parent process has ended
    os._exit(1)


def _draw_in_worker(draw: Callable[..., None], args: tuple, path: str, title: str) -> None:
    draw(_WORKER_RESULT, *args, Path(path), title)


class FigureRun:
    """The figures of a result being drawn: on worker processes while the caller does other work.

    ``FigureRun(result, out, workers)`` starts ``workers`` spawned processes (0: none, nothing
    is drawn until :meth:`finish`) and hands them the figures of :func:`figure_jobs` from the
    front, one more each time one is done; :meth:`finish` draws in this process the figures
    no worker has taken, from the back, waits for the others and returns
    ``[(file name, title)]`` in report order. Nothing is ever cancelled, so nothing races with
    the pool's own bookkeeping. A pool that cannot start or dies (for instance on a
    ``__main__`` that spawning cannot re-import) falls back to drawing here; an error in a
    figure is raised as in a serial run. Figures are written atomically
    (:func:`flatsim.io.write_atomic`) into ``out``; use it as a context manager so an error
    stops the pool before ``out`` goes away.
    """

    def __init__(self, result, out: Path, workers: int = 0) -> None:
        import threading
        from collections import deque

        out = Path(out)
        self.result = thinned(result)
        self.jobs = figure_jobs(self.result)
        self.paths = [confined(out, name) for name, *_ in self.jobs]
        self.futures: dict[int, Future] = {}
        self.pool: ProcessPoolExecutor | None = None
        self._result_file: str | None = None
        self._todo = deque(range(len(self.jobs)))
        self._lock = threading.Lock()
        if workers > 0 and len(self.jobs) >= MIN_PARALLEL:
            import multiprocessing
            import pickle
            import tempfile

            # beside the figures: in a staging folder (flatsim.io.staged_directory), a killed run's copy goes with it
            out.mkdir(parents=True, exist_ok=True)
            fd, self._result_file = tempfile.mkstemp(dir=out, prefix=".figures-", suffix=".pickle")
            with os.fdopen(fd, "wb") as f:
                pickle.dump(self.result, f, protocol=pickle.HIGHEST_PROTOCOL)
            rc = {k: v for k, v in matplotlib.rcParams.items() if k != "backend"}
            n = min(workers, len(self.jobs))
            self.pool = ProcessPoolExecutor(n, multiprocessing.get_context("spawn"), initializer=_start_worker,
                                            initargs=(self._result_file, rc))
            for _ in range(n + 1):  # one queued behind the running ones, so no worker waits for the next
                self._feed()

    def _feed(self, done: Future | None = None) -> None:
        """Hand the front figure to the pool (a worker's done callback, or the start)."""
        with self._lock:
            if self.pool is None or not self._todo or (done is not None and done.exception() is not None):
                return
            k = self._todo.popleft()
            _, title, draw, args = self.jobs[k]
            try:
                future = self.pool.submit(_draw_in_worker, draw, args, str(self.paths[k]), title)
            except (BrokenProcessPool, RuntimeError):  # broken, or shut down: this process draws it
                self._todo.appendleft(k)
                return
            self.futures[k] = future
        future.add_done_callback(self._feed)

    def _take_back(self) -> int | None:
        with self._lock:
            return self._todo.pop() if self._todo else None

    def _draw_here(self, k: int) -> None:
        _, title, draw, args = self.jobs[k]
        draw(self.result, *args, self.paths[k], title)

    def finish(self) -> list[tuple[str, str]]:
        """Draw what no worker has taken, wait for the rest; ``[(file name, title)]`` in report order."""
        if self.pool is None:  # in process: in report order
            while self._todo:
                self._draw_here(self._todo.popleft())
        while (k := self._take_back()) is not None:
            self._draw_here(k)
        for k, future in sorted(self.futures.items()):
            try:
                future.result()
            except BrokenProcessPool:  # the pool died (could not start): draw it here
                self._draw_here(k)
            while (j := self._take_back()) is not None:  # left by a worker that broke meanwhile
                self._draw_here(j)
        self.close()
        return [(path.name, title) for path, (_, title, *_) in zip(self.paths, self.jobs, strict=True)]

    def close(self) -> None:
        """Stop the pool: no more figures are handed out, running ones finish (idempotent)."""
        with self._lock:
            pool, self.pool = self.pool, None
        if pool is not None:
            pool.shutdown(wait=True)
        if self._result_file is not None:
            Path(self._result_file).unlink(missing_ok=True)
            self._result_file = None

    def __enter__(self) -> FigureRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def all_figures(result, out: Path, *, workers: int = 0) -> list[tuple[str, str]]:
    """Write every figure the simulated controllers allow (:func:`figure_jobs`); ``[(file name, title)]``.

    Lines are thinned to :data:`MAX_POINTS` samples (:func:`thinned`). ``workers > 0`` draws
    on that many spawned processes as well as this one (:class:`FigureRun`; call it under
    ``if __name__ == "__main__":`` in a script, as spawning re-imports the main module);
    the files are the same either way. File names built from robot names are confined to
    ``out`` (:func:`flatsim.io.confined`).
    """
    with FigureRun(result, out, workers) as run:
        return run.finish()


def torque_figure(metrics: dict, path: Path) -> bool:
    """Wheel torques and position errors of a scenario's torque-plant runs (``False``: it has none).

    Reads ``metrics["corrected"]["torque_level"]["runs"]`` (:func:`flatsim.postprocess.torque_plant_runs`):
    the torque-level flatness law and the kinematic cascade on the torque plant (eqs 3-4).
    Colour: the run (legend right of the plots); solid ``tau_r``, dashed ``tau_l``. The log
    axis spans the positive errors (an exact zero, e.g. at ``t = 0``, is not drawn).
    """
    from matplotlib.lines import Line2D

    runs = metrics.get(POSTPROCESS_KEY, {}).get("torque_level", {}).get("runs", {})
    if not runs:
        return False
    fig, (ax_t, ax_e) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    positive: list[np.ndarray] = []
    for name, s in runs.items():
        ts = s["torque_series"]
        (line,) = ax_t.plot(ts["time"], ts["tau_r"])
        ax_t.plot(ts["time"], ts["tau_l"], "--", color=line.get_color())
        err = np.asarray(ts["position_error"], dtype=float)
        shown = np.where(err > 0, err, np.nan)
        positive.append(err[err > 0])
        ax_e.semilogy(ts["time"], shown, color=line.get_color(), label=name.replace("_", " "))
    values = np.concatenate(positive) if positive else np.array([])
    if values.size:
        ax_e.set_ylim(values.min() / 3, values.max() * 3)
    ax_t.set_ylabel("wheel torque (N m)")
    ax_e.set_ylabel("|F - F_ref| (m)")
    ax_e.set_xlabel("t (s)")
    ax_t.legend(handles=[Line2D([], [], color="0.3", label="tau_r (right wheel)"),
                         Line2D([], [], color="0.3", ls="--", label="tau_l (left wheel)")],
                fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax_e.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax_t.set_title(f"{metrics.get('scenario', '')}: leader on the torque plant")
    _save(fig, path)
    return True
