"""Animation of a simulated formation: ``flatsim animate RESULT_DIR --out formation.gif``.

Reads ``timeseries.npz`` written by ``simulate`` (or the same arrays in memory,
:func:`write_animation`); draws every robot's body with its heading, its trail, the leader's
plan and the time. The frames are cheap: the static part (axes, grid, plan, labels) is drawn
once into an Agg canvas and restored before each frame, only the trails, bodies and time
label are drawn on it (blitting), and the canvas's RGBA buffer goes straight to Pillow (a
Matplotlib dependency) with one palette for all frames. MP4 when the output ends in ``.mp4``
and ``ffmpeg`` is installed.

By default the animation plays at a whole-number speed-up of real time, the smallest that
keeps it within :data:`MAX_PLAYBACK` seconds, at :data:`FPS` frames per second (a GIF
stores delays in hundredths of a second, so 10 fps is exact): the thesis run (T = 15 s,
section 4.4) plays at 2x in 76 frames, one every 0.2 s of simulated time.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from flatsim.io import write_atomic

__all__ = ["FPS", "MAX_PLAYBACK", "MAX_TRAILS", "animate", "frame_indices", "load_timeseries", "render_frames",
           "write_animation"]

#: default frames per second (a GIF delay is a whole number of centiseconds: 100 ms is exact)
FPS = 10
#: longest default playback (s); longer runs play at the smallest whole speed-up that fits
MAX_PLAYBACK = 8.0
#: robots with a drawn trail (beyond, only their bodies: a trail per robot would hide the team)
MAX_TRAILS = 50
#: palette index meaning "the previous frame's pixel" in a GIF frame (transparent, disposal 1)
GIF_KEEP = 255
#: samples per drawn trail at most (a trail is a few hundred pixels long)
TRAIL_POINTS = 1000


def load_timeseries(result_dir: Path) -> dict:
    """``timeseries.npz`` of a result folder as a dict of arrays."""
    path = Path(result_dir) / "timeseries.npz"
    if not path.exists():
        raise ValueError(f"RESULT_DIR: no timeseries.npz in {result_dir} (run `flatsim simulate --out DIR` first)")
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def frame_indices(time: np.ndarray, frames: int | None = None, fps: float = FPS,
                  max_playback: float = MAX_PLAYBACK) -> tuple[np.ndarray, int]:
    """Recorded samples shown as frames, and the speed-up over real time (0: ``frames`` was given).

    Parameters
    ----------
    time : ndarray, shape (n,)
        Recorded instants (s), increasing.
    frames : int, optional
        Number of frames spread evenly over the run (the first and last sample included).
        Default: one frame every ``speedup / fps`` seconds of simulated time, ``speedup``
        the smallest whole number with ``duration / speedup <= max_playback``.
    fps, max_playback : float
        Frames per second and the longest playback (s) of the default.

    Returns
    -------
    idx : ndarray of int
        Increasing sample indices, first 0 and last ``n - 1``.
    speedup : int
        Simulated seconds per second of playback (0 when ``frames`` fixed the count).
    """
    n = len(time)
    if frames is not None:
        if frames < 2:
            raise ValueError(f"--frames: at least 2 frames, got {frames}")
        return np.unique(np.linspace(0, n - 1, frames).round().astype(int)), 0
    duration = float(time[-1] - time[0])
    speedup = max(1, math.ceil(duration / max_playback - 1e-9))
    step = speedup / fps
    wanted = time[0] + step * np.arange(int(np.floor(duration / step + 1e-9)) + 1)
    idx = np.searchsorted(time, wanted - 1e-9 * max(step, 1.0))
    return np.unique(np.append(np.clip(idx, 0, n - 1), n - 1)), speedup


def _poses(data: dict, controller: str | None) -> tuple[str, list[str], np.ndarray, np.ndarray]:
    controllers = [str(c) for c in data["controllers"]]
    controller = controller or str(data["primary"])
    if controller not in controllers:
        raise ValueError(f"--controller: {controller!r} not in this result (has {', '.join(controllers)})")
    robots = [str(r) for r in data["robots"]]
    states = [np.asarray(data[f"{controller}/{r}/state"], dtype=float) for r in robots]
    xy = np.stack([s[:, :2] for s in states], axis=1)
    th = np.stack([s[:, 2] for s in states], axis=1)
    return controller, robots, xy, th


def render_frames(data: dict, controller: str | None = None, frames: int | None = None,
                  fps: float = FPS) -> tuple[list[Any], float]:
    """The frames of the animation as RGB ``PIL.Image`` objects, and their rate (frames per second).

    Parameters
    ----------
    data : dict
        The arrays of ``timeseries.npz`` (:func:`load_timeseries`, :func:`flatsim.results.timeseries_arrays`).
    controller : str, optional
        The controller shown (default: the primary one).
    frames : int, optional
        Number of frames (default: :func:`frame_indices`).
    fps : float
        Frames per second.

    Returns
    -------
    images : list of PIL.Image.Image
        One 560 x 360 RGB image per frame.
    fps : float
        The frame rate to play them at.
    """
    from PIL import Image

    controller, robots, xy, th = _poses(data, controller)
    time = np.asarray(data["time"], dtype=float)
    plan = np.asarray(data["plan"], dtype=float)
    idx, speedup = frame_indices(time, frames, fps)
    fig = Figure(figsize=(7, 4.5), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(plan[:, 0], plan[:, 1], "k--", lw=1, label="leader plan")
    pad = 0.1 * max(np.ptp(xy[..., 0]), np.ptp(xy[..., 1]), 0.5)
    pace = f" ({speedup}x real time)" if speedup > 1 else ""
    ax.set(xlim=(xy[..., 0].min() - pad, xy[..., 0].max() + pad), ylim=(xy[..., 1].min() - pad, xy[..., 1].max() + pad),
           xlabel="x (m)", ylabel="y (m)", aspect="equal", title=f"{data['scenario']}: {controller}{pace}")
    ax.grid(alpha=0.3)
    size = 0.06 * max(np.ptp(xy[..., 0]), np.ptp(xy[..., 1]), 0.5)
    colors = np.where(np.array(robots) == "leader", "tab:red", "tab:blue")
    trails = [ax.plot([], [], lw=0.8, color=c, alpha=0.6, animated=True)[0] for c in colors[:MAX_TRAILS]]
    bodies = ax.quiver(xy[0, :, 0], xy[0, :, 1], np.cos(th[0]), np.sin(th[0]), color=colors, angles="xy",
                       scale_units="xy", scale=1 / size, width=0.006, headwidth=3, headlength=3, animated=True)
    stamp = ax.text(0.02, 0.95, "", transform=ax.transAxes, animated=True)
    legend = ax.legend(loc="lower right", fontsize=8)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    legend_pixels = canvas.copy_from_bbox(legend.get_window_extent())  # pasted last: the legend stays on top
    width, height = canvas.get_width_height()
    stride = max(1, math.ceil(len(time) / TRAIL_POINTS))
    images = []
    for i in idx:
        canvas.restore_region(background)
        bodies.set_offsets(xy[i])
        bodies.set_UVC(np.cos(th[i]), np.sin(th[i]))
        for j, line in enumerate(trails):
            past = np.append(np.arange(0, i, stride), i)
            line.set_data(xy[past, j, 0], xy[past, j, 1])
            ax.draw_artist(line)
        stamp.set_text(f"t = {time[i]:.1f} s")
        ax.draw_artist(bodies)
        ax.draw_artist(stamp)
        canvas.restore_region(legend_pixels)
        images.append(Image.frombuffer("RGBA", (width, height), bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
                      .convert("RGB"))
    return images, float(fps)


def _write_gif(images: list[Any], fps: float, path: Path) -> None:
    """One GIF: one palette for every frame, and each frame only the pixels that changed.

    The palette is the last frame's 255 colours (it holds every trail); index 255 is
    transparent, and a frame after the first holds it wherever the previous frame's pixel
    stays (disposal 1: keep the previous frame), which is what Pillow's ``optimize`` does,
    computed here on the index arrays in one pass.
    """
    from PIL import Image

    palette = images[-1].quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    indices = [np.asarray(im.quantize(palette=palette, dither=Image.Dither.NONE)) for im in images]
    colours = palette.getpalette()
    frames = []
    for k, cur in enumerate(indices):
        shown = cur if k == 0 else np.where(cur == indices[k - 1], np.uint8(GIF_KEEP), cur)
        frame = Image.fromarray(np.ascontiguousarray(shown, dtype=np.uint8))
        frame.putpalette(colours)
        frames.append(frame)
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0,
                   transparency=GIF_KEEP, disposal=1, optimize=False)


def _write_mp4(images: list[Any], fps: float, path: Path) -> None:
    width, height = images[0].size
    cmd = ["ffmpeg", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}",
           "-r", f"{fps:g}", "-i", "-", "-pix_fmt", "yuv420p", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-f", "mp4",
           str(path)]
    subprocess.run(cmd, input=b"".join(im.tobytes() for im in images), check=True)


def write_animation(data: dict, out: Path, controller: str | None = None, frames: int | None = None,
                    fps: float | None = None) -> Path:
    """Animate the arrays of ``timeseries.npz`` (``data``) into ``out`` (``.gif``, or ``.mp4`` with ffmpeg)."""
    out = Path(out)
    if out.suffix == ".mp4":
        if shutil.which("ffmpeg") is None:
            raise ValueError("--out: .mp4 needs ffmpeg on the PATH (use .gif)")
        writer = _write_mp4
    elif out.suffix == ".gif":
        writer = _write_gif
    else:
        raise ValueError(f"--out: expected a .gif or .mp4 file name, got {out.name!r}")
    if fps is not None and not fps > 0:
        raise ValueError(f"fps: a positive frame rate, got {fps}")
    images, rate = render_frames(data, controller, frames, FPS if fps is None else fps)
    write_atomic(out, lambda p: writer(images, rate, p))
    return out


def animate(result_dir: Path, out: Path, controller: str | None = None, frames: int | None = None,
            fps: float | None = None) -> Path:
    """Write an animation of ``controller`` (default: the primary one) of a result folder to ``out``.

    ``frames`` and ``fps`` default to :func:`frame_indices`'s choice (a whole speed-up of real
    time, at most :data:`MAX_PLAYBACK` s at :data:`FPS` frames per second).
    """
    return write_animation(load_timeseries(result_dir), out, controller, frames, fps)
