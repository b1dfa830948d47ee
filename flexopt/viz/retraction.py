"""The automatic retraction (paper Fig. 7): the body leaving along the learned path."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .canvas import MM, new_figure
from .run import RunData
from .scene import GMR_COLOUR, LQR_COLOUR, SCENE_SIZE, SceneAxes, draw_bodies
from .shape import LearnedShape, learned_shape


def retraction_figure(run: RunData, shape: LearnedShape | None = None, instants: int = 5) -> Figure:
    """The retract phase in 3D: organs, the body at ``instants`` instants of it, the tip reference
    (the retraction trajectory: the LQR curve of the learned mean path), the tip's actual path, and
    the GMR mean path at the start of retraction (``shape``, default learned_shape(run)). Raises ValueError without a retract phase."""
    r = run.retract_phase
    a = run.arrays
    rows = np.flatnonzero(a["phase"] == r) if r is not None else np.array([], int)
    if not rows.size:
        raise ValueError(f"{run.path}: the run has no retraction phase")
    shape = learned_shape(run) if shape is None else shape
    info = run.metrics.get("retraction") or {}
    clear = info.get("min_clearance")
    fig = new_figure(*SCENE_SIZE)
    sa = SceneAxes(fig, 1, 1, 1, title=(
        f"{run.title}: retraction, success {info.get('success', '?')}, min clearance "
        + ("-" if clear is None else f"{clear * MM:.1f} mm")))
    sa.organs(run.obstacles)
    sa.trocar(float(a["radius"]))
    draw_bodies(sa, run, rows[np.linspace(0, rows.size - 1, instants).round().astype(int)])
    if len(shape.gmr_mean):
        sa.path(shape.gmr_mean, GMR_COLOUR, "GMR mean path (learned average)", lw=2)
    sa.path(a["tip_ref"][rows], "k", "retraction trajectory (tip reference)", lw=2)
    sa.path(a["tip"][rows], LQR_COLOUR, "tip, actual", lw=1.2, ls="--")
    sa.equal_aspect()
    sa.legend()
    return fig
