"""Animation of a simulated formation: ``flatsim animate RESULT_DIR --out formation.gif``.

Reads ``timeseries.npz`` written by ``simulate``; draws every robot's body with its heading,
its trail, the leader's plan and the time. GIF through Pillow (a Matplotlib dependency);
MP4 when the output ends in ``.mp4`` and ``ffmpeg`` is installed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import matplotlib.pyplot as plt  # the CLI selects Agg (MPLBACKEND); notebooks keep their inline backend
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402

from flatsim.io import write_atomic  # noqa: E402


def load_timeseries(result_dir: Path) -> dict:
    """``timeseries.npz`` of a result folder as a dict of arrays."""
    path = Path(result_dir) / "timeseries.npz"
    if not path.exists():
        raise ValueError(f"RESULT_DIR: no timeseries.npz in {result_dir} (run `flatsim simulate --out DIR` first)")
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def animate(result_dir: Path, out: Path, controller: str | None = None, frames: int = 100, fps: int = 12) -> Path:
    """Write an animation of ``controller`` (default: the primary one) to ``out``."""
    data = load_timeseries(result_dir)
    controllers = [str(c) for c in data["controllers"]]
    controller = controller or str(data["primary"])
    if controller not in controllers:
        raise ValueError(f"--controller: {controller!r} not in this result (has {', '.join(controllers)})")
    robots = [str(r) for r in data["robots"]]
    time = data["time"]
    xy = np.stack([data[f"{controller}/{r}/state"][:, :2] for r in robots], axis=1).astype(float)
    th = np.stack([data[f"{controller}/{r}/state"][:, 2] for r in robots], axis=1).astype(float)
    plan = data["plan"]
    idx = np.unique(np.linspace(0, len(time) - 1, max(2, frames)).astype(int))
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=80)
    ax.plot(plan[:, 0], plan[:, 1], "k--", lw=1, label="leader plan")
    pad = 0.1 * max(np.ptp(xy[..., 0]), np.ptp(xy[..., 1]), 0.5)
    ax.set(xlim=(xy[..., 0].min() - pad, xy[..., 0].max() + pad), ylim=(xy[..., 1].min() - pad, xy[..., 1].max() + pad),
           xlabel="x (m)", ylabel="y (m)", aspect="equal", title=f"{data['scenario']}: {controller}")
    ax.grid(alpha=0.3)
    size = 0.06 * max(np.ptp(xy[..., 0]), np.ptp(xy[..., 1]), 0.5)
    colors = np.where(np.array(robots) == "leader", "tab:red", "tab:blue")
    trails = [ax.plot([], [], lw=0.8, color=c, alpha=0.6)[0] for c in colors[: min(len(robots), 50)]]
    bodies = ax.quiver(xy[0, :, 0], xy[0, :, 1], np.cos(th[0]), np.sin(th[0]), color=colors, angles="xy",
                       scale_units="xy", scale=1 / size, width=0.006, headwidth=3, headlength=3)
    stamp = ax.text(0.02, 0.95, "", transform=ax.transAxes)
    ax.legend(loc="lower right", fontsize=8)

    def draw(k: int):
        i = idx[k]
        bodies.set_offsets(xy[i])
        bodies.set_UVC(np.cos(th[i]), np.sin(th[i]))
        for j, line in enumerate(trails):
            line.set_data(xy[: i + 1, j, 0], xy[: i + 1, j, 1])
        stamp.set_text(f"t = {time[i]:.1f} s")
        return [bodies, stamp, *trails]

    anim = animation.FuncAnimation(fig, draw, frames=len(idx), blit=False)
    out = Path(out)
    writer: animation.AbstractMovieWriter
    if out.suffix == ".mp4":
        if shutil.which("ffmpeg") is None:
            raise ValueError("--out: .mp4 needs ffmpeg on the PATH (use .gif)")
        writer = animation.FFMpegWriter(fps=fps)
    elif out.suffix == ".gif":
        writer = animation.PillowWriter(fps=fps)
    else:
        raise ValueError(f"--out: expected a .gif or .mp4 file name, got {out.name!r}")
    write_atomic(out, lambda p: anim.save(str(p), writer=writer))
    plt.close(fig)
    return out
