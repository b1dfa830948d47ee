"""An animation of a run: the 3D scene with the body moving, written as a GIF by matplotlib's
PillowWriter (pillow comes with matplotlib) and as an MP4 (H.264) by its FFMpegWriter with the
ffmpeg binary of the ``imageio-ffmpeg`` package (or one on PATH)."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import matplotlib
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

from .canvas import MM, new_figure
from .run import RunData
from .scene import OUTSIDE_RADII, SceneAxes, instant_colours

GIF_SIZE = (640, 520)
FRAMES = 60
FPS = 10


def ffmpeg_exe() -> str | None:
    """The ffmpeg binary to encode MP4 with: imageio-ffmpeg's, else one on PATH, else None."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return shutil.which("ffmpeg")


def write_gif(run: RunData, path: Path, frames: int | None = None, fps: int | None = None) -> Path:
    """``frames`` evenly spaced saved steps (fewer if the run is shorter), ``fps`` frames per
    second (defaults FRAMES, FPS): organs, the forbidden zones in force, trocar, the tip's path so
    far and the body tube at that step."""
    path.parent.mkdir(parents=True, exist_ok=True)
    animation(run, frames or FRAMES).save(path, writer=PillowWriter(fps=fps or FPS))
    return path


def write_mp4(run: RunData, path: Path, frames: int | None = None, fps: int | None = None,
              exe: str | None = None) -> Path:
    """The frames of write_gif as an H.264 MP4 (yuv420p: plays in browsers and common players),
    encoded by ``exe`` (default ffmpeg_exe()). Raises RuntimeError when there is no encoder."""
    exe = exe or ffmpeg_exe()
    if exe is None:
        raise RuntimeError("no MP4 encoder: pip install imageio-ffmpeg (or put ffmpeg on PATH)")
    path.parent.mkdir(parents=True, exist_ok=True)
    with matplotlib.rc_context({"animation.ffmpeg_path": exe}):
        animation(run, frames or FRAMES).save(path, writer=FFMpegWriter(
            fps=fps or FPS, codec="libx264", extra_args=["-pix_fmt", "yuv420p"]))
    return path


def animation(run: RunData, frames: int = FRAMES) -> FuncAnimation:
    """The animation of write_gif and write_mp4 (not yet written)."""
    a = run.arrays
    radius = float(a["radius"])
    steps = np.unique(np.linspace(0, len(a["t"]) - 1, min(frames, len(a["t"]))).round().astype(int))
    fig = new_figure(*GIF_SIZE, dpi=80)
    sa = SceneAxes(fig, 1, 1, 1, title=run.title)
    sa.organs(run.obstacles)
    spans = run.zones
    zones = sa.zones(spans)
    sa.trocar(radius)
    # the axes are fixed by the organs and every drawn body, so the view does not jump
    for k in steps:
        sa.include(*(a["backbone"][k][a["backbone_s"][k] >= -OUTSIDE_RADII * radius] * MM).T)
    sa.equal_aspect()
    colour = instant_colours(1)[0]
    trace, = sa.ax.plot([], [], [], color="k", lw=1, ls=":")
    label = sa.ax.text2D(0.02, 0.95, "", transform=sa.ax.transAxes)
    drawn: list = []

    def update(i: int):
        k = steps[i]
        for span, surface in zip(spans, zones):  # a zone shows while it holds
            surface.set_visible(span.from_step <= k and (span.until_step is None or k < span.until_step))
        for artist in drawn:
            artist.remove()
        drawn.clear()
        before = len(sa.ax.collections)
        sa.body(a["backbone"][k], a["backbone_s"][k], radius, colour, alpha=0.7)
        drawn.extend(sa.ax.collections[before:])
        tip = a["tip"][:k + 1] * MM
        trace.set_data_3d(tip[:, 0], tip[:, 1], tip[:, 2])
        label.set_text(f"t = {a['t'][k]:.2f} s, phase {run.phase_names[int(a['phase'][k])]}")
        return [trace, label, *drawn, *zones]

    return FuncAnimation(fig, update, frames=len(steps), blit=False)
