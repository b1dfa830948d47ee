"""An animation of a run: the 3D scene with the body moving, written as a GIF by matplotlib's
PillowWriter (pillow comes with matplotlib)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter

from .canvas import MM, new_figure
from .run import RunData
from .scene import OUTSIDE_RADII, SceneAxes, instant_colours

GIF_SIZE = (640, 520)
FRAMES = 60
FPS = 10


def write_gif(run: RunData, path: Path, frames: int = FRAMES, fps: int = FPS) -> Path:
    """``frames`` evenly spaced saved steps (fewer if the run is shorter), ``fps`` frames per
    second: organs, trocar, the tip's path so far and the body tube at that step."""
    a = run.arrays
    radius = float(a["radius"])
    steps = np.unique(np.linspace(0, len(a["t"]) - 1, min(frames, len(a["t"]))).round().astype(int))
    fig = new_figure(*GIF_SIZE, dpi=80)
    sa = SceneAxes(fig, 1, 1, 1, title=run.title)
    sa.organs(run.obstacles)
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
        for artist in drawn:
            artist.remove()
        drawn.clear()
        before = len(sa.ax.collections)
        sa.body(a["backbone"][k], a["backbone_s"][k], radius, colour, alpha=0.7)
        drawn.extend(sa.ax.collections[before:])
        tip = a["tip"][:k + 1] * MM
        trace.set_data_3d(tip[:, 0], tip[:, 1], tip[:, 2])
        label.set_text(f"t = {a['t'][k]:.2f} s, phase {run.phase_names[int(a['phase'][k])]}")
        return [trace, label, *drawn]

    path.parent.mkdir(parents=True, exist_ok=True)
    FuncAnimation(fig, update, frames=len(steps), blit=False).save(path, writer=PillowWriter(fps=fps))
    return path
