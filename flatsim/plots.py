"""Figures of the dissertation (Figures 10-33) and an overview of the formation.

Each function draws one PNG; :func:`all_figures` writes every figure the simulated
controllers allow and returns ``[(file name, title)]`` for the report;
:func:`torque_figure` draws the post-step's torque-plant runs from a ``metrics`` mapping.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flatsim import model  # noqa: E402
from flatsim.io import write_atomic  # noqa: E402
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
    for f in result.scenario.followers:
        ref = result.references[variant][f.name]
        ax.plot(ref[:, 0], ref[:, 1], "--", label=f"{f.name} reference")
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title, aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def xy_comparison_figure(result, variants: list[str], path: Path, title: str) -> None:
    """Figure 32: followers' paths in the plane, PID against flatness."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for f in result.scenario.followers:
        ref = result.references[variants[-1]][f.name]
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1)
        for v in variants:
            st = result.states[v][f.name]
            ax.plot(st[:, 0], st[:, 1], **{**STYLE[v], "label": f"{f.name}: {STYLE[v]['label']}"})
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title, aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _save(fig, path)


def draw_robot(ax, pose, size: float, color) -> None:
    """A robot body as a triangle pointing along its heading."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    body = np.array([[1.0, 0.0], [-0.6, 0.5], [-0.6, -0.5], [1.0, 0.0]]) * size
    R = np.array([[c, -s], [s, c]])
    pts = body @ R.T + [x, y]
    ax.fill(pts[:, 0], pts[:, 1], color=color, alpha=0.8)


def overview_figure(result, variant: str, path: Path, title: str, instants: int = 6) -> None:
    """The formation in the plane: paths, plan, and robot poses at a few instants."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    plan_xy = result.plan.eval(result.time, order=0)[:, 0]
    ax.plot(plan_xy[:, 0], plan_xy[:, 1], "k--", lw=1, label="leader plan")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    idx = np.linspace(0, len(result.time) - 1, instants).astype(int)
    for n, (robot, st) in enumerate(result.states[variant].items()):
        col = colors[n % len(colors)]
        ax.plot(st[:, 0], st[:, 1], color=col, lw=1.2, label=robot)
        for k in idx:
            draw_robot(ax, st[k, :3], 0.04, col)
    for k in idx:
        pts = np.array([result.states[variant][r][k, :2] for r in result.states[variant]])
        ax.plot(pts[:, 0], pts[:, 1], color="0.6", lw=0.6)
        ax.annotate(f"{result.time[k]:.0f} s", pts[0], fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title, aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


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


def all_figures(result, out: Path) -> list[tuple[str, str]]:
    """Write every figure the simulated controllers allow; ``[(file name, title)]``."""
    out = Path(out)
    result = thinned(result)
    have = set(result.scenario.controllers)
    followers = [f.name for f in result.scenario.followers]
    pid = [v for v in ("pid_as_printed", "pid") if v in have]
    figs: list[tuple[str, str]] = []

    def add(name: str, title: str, draw) -> None:
        draw(out / name, title)
        figs.append((name, title))

    for order, fig_no, what in ((0, 10, "flat output trajectories"), (1, 11, "velocity trajectories"),
                                (2, 12, "acceleration trajectories")):
        add(f"fig{fig_no}_plan_{['position', 'velocity', 'acceleration'][order]}.png",
            f"Figure {fig_no}: {what} of the leader plan",
            lambda p, t, o=order: plan_figure(result, o, p, t))
    if "open_loop" in have:
        add("fig13_leader_open_loop.png", "Figure 13: leader open-loop tracking",
            lambda p, t: tracking_figure(result, ["open_loop"], "leader", p, t))
    if "flatness" in have:
        add("fig14_leader_flatness.png", "Figure 14: leader with the flatness controller",
            lambda p, t: tracking_figure(result, ["flatness"], "leader", p, t))
    if followers:
        add("fig15_formation_references.png", "Figure 15: formation reference trajectories",
            lambda p, t: references_figure(result, p, t))
    numbers = {
        ("open_loop", 0): (16, 17, 18), ("open_loop", 1): (19, 20, 21),
        ("pid", 0): (22, 23, 24), ("pid", 1): (25, 26, 26),
        ("flatness", 0): (27, 28, 29), ("flatness", 1): (30, 31, 31),
    }
    groups = {"open_loop": ["open_loop"] if "open_loop" in have else [], "pid": pid,
              "flatness": ["flatness"] if "flatness" in have else []}
    for group, variants in groups.items():
        if not variants:
            continue
        for i, robot in enumerate(followers[:2]):
            n_track, n_dist, n_bear = numbers[(group, i)]
            label = {"open_loop": "open loop", "pid": "PID", "flatness": "flatness"}[group]
            add(f"fig{n_track}_{robot}_{group}_tracking.png", f"Figure {n_track}: {robot} {label} F1/F2 tracking",
                lambda p, t, v=variants, r=robot: tracking_figure(result, v, r, p, t))
            if n_dist == n_bear:
                add(f"fig{n_dist}_{robot}_{group}_formation.png",
                    f"Figure {n_dist}: {robot} {label} separation distance and bearing",
                    lambda p, t, v=variants, r=robot: formation_figure(result, v, r, (0, 1), p, t))
            else:
                add(f"fig{n_dist}_{robot}_{group}_distance.png",
                    f"Figure {n_dist}: {robot} {label} separation distance",
                    lambda p, t, v=variants, r=robot: formation_figure(result, v, r, (0,), p, t))
                add(f"fig{n_bear}_{robot}_{group}_bearing.png", f"Figure {n_bear}: {robot} {label} bearing",
                    lambda p, t, v=variants, r=robot: formation_figure(result, v, r, (1,), p, t))
    if pid and "flatness" in have and followers:
        add("fig32_pid_vs_flatness_paths.png", "Figure 32: follower paths, PID against flatness",
            lambda p, t: xy_comparison_figure(result, [*pid, "flatness"], p, t))
        add("fig33_pid_vs_flatness_formation.png",
            f"Figure 33: {followers[0]} distance and bearing, PID against flatness",
            lambda p, t: formation_figure(result, [*pid, "flatness"], followers[0], (0, 1), p, t))
    add("overview_formation.png", f"Overview: the formation under {result.primary} control",
        lambda p, t: overview_figure(result, result.primary, p, t))
    return figs


def torque_figure(metrics: dict, path: Path) -> bool:
    """Wheel torques and position errors of a scenario's torque-plant runs (``False``: it has none).

    Reads ``metrics["corrected"]["torque_level"]["runs"]`` (:func:`flatsim.postprocess.torque_plant_runs`):
    the torque-level flatness law and the kinematic cascade on the torque plant (eqs 3-4).
    """
    runs = metrics.get(POSTPROCESS_KEY, {}).get("torque_level", {}).get("runs", {})
    if not runs:
        return False
    fig, (ax_t, ax_e) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name, s in runs.items():
        ts = s["torque_series"]
        (line,) = ax_t.plot(ts["time"], ts["tau_r"], label=f"{name} tau_r")
        ax_t.plot(ts["time"], ts["tau_l"], "--", color=line.get_color(), label=f"{name} tau_l")
        ax_e.semilogy(ts["time"], np.maximum(ts["position_error"], 1e-16), color=line.get_color(), label=name)
    ax_t.set_ylabel("wheel torque (N m)")
    ax_e.set_ylabel("|F - F_ref| (m)")
    ax_e.set_xlabel("t (s)")
    ax_t.legend(fontsize=7, ncol=2)
    ax_e.legend(fontsize=7)
    ax_t.set_title(f"{metrics.get('scenario', '')}: leader on the torque plant")
    _save(fig, path)
    return True
