"""The automatic retraction (paper Fig. 7): the body leaving along the learned path, and what
happens at the port meanwhile (the trocar error and the distance left over time)."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..sim.metrics import distance_left, inside
from .canvas import MM, new_figure
from .run import RunData
from .scene import GMR_COLOUR, LQR_COLOUR, OUTSIDE_RADII, SCENE_SIZE, TROCAR_COLOUR, SceneAxes, draw_bodies
from .shape import LearnedShape, learned_shape

PORT_SIZE = (1000, 650)
#: About how many tip direction arrows the 3D figure draws along the tip's path.
ARROWS = 16
DIRECTION_COLOUR = "#e66100"
#: The retraction's budget for the trocar error while the body is inside, m.
TROCAR_BOUND = 0.5e-3
CROSSING_SHADE = "#e8e0f0"
#: How far out (m) the soft body's base must be for the port to count as on the soft body.
CROSSING_TOLERANCE = 1e-6


def retract_rows(run: RunData) -> np.ndarray:
    """The step indices of the retract phase; ValueError without one."""
    r = run.retract_phase
    rows = np.flatnonzero(run.arrays["phase"] == r) if r is not None else np.array([], int)
    if not rows.size:
        raise ValueError(f"{run.path}: the run has no retraction phase")
    return rows


def tip_tangents(backbone: np.ndarray) -> np.ndarray:
    """(T, 3) unit tangents of the body at the tip: the direction of the last backbone segment of
    ``backbone`` (T, S, 3)."""
    d = backbone[:, -1] - backbone[:, -2]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def retraction_figure(run: RunData, shape: LearnedShape | None = None, instants: int = 5) -> Figure:
    """The retract phase in 3D: organs, the port (trocar point and axis), the body at
    ``instants`` instants of it, the tip reference (the retraction trajectory: the LQR curve of
    the learned mean path), the tip's actual path with the tip's direction (the backbone's
    tangent at the tip) every few steps, and the GMR mean path at the start of retraction
    (``shape``, default learned_shape(run)). Raises ValueError without a retract phase."""
    rows = retract_rows(run)
    a = run.arrays
    shape = learned_shape(run) if shape is None else shape
    info = run.metrics.get("retraction") or {}
    clear = info.get("min_clearance")
    radius = float(a["radius"])
    fig = new_figure(*SCENE_SIZE)
    sa = SceneAxes(fig, 1, 1, 1, title=(
        f"{run.title}: retraction, success {info.get('success', '?')}, min clearance "
        + ("-" if clear is None else f"{clear * MM:.1f} mm")))
    sa.organs(run.obstacles)
    sa.zones(run.zones)
    sa.trocar(radius)
    sa.port_axis(float(max(distance_left(a)[rows].max(), 0.0)), OUTSIDE_RADII * radius)
    draw_bodies(sa, run, rows[np.linspace(0, rows.size - 1, instants).round().astype(int)])
    if len(shape.gmr_mean):
        sa.path(shape.gmr_mean, GMR_COLOUR, "GMR mean path (learned average)", lw=2)
    sa.path(a["tip_ref"][rows], "k", "retraction trajectory (tip reference)", lw=2)
    sa.path(a["tip"][rows], LQR_COLOUR, "tip, actual", lw=1.2, ls="--")
    every = rows[::max(1, rows.size // ARROWS)]
    sa.arrows(a["tip"][every], tip_tangents(a["backbone"][every]), 2 * radius, DIRECTION_COLOUR,
              f"tip direction (backbone tangent), every {every[1] - every[0] if every.size > 1 else 1} steps")
    sa.equal_aspect()
    sa.legend()
    return fig


def port_figure(run: RunData) -> Figure:
    """The port during the retract phase, over time (s): top, the trocar error (mm) while the body
    is inside (the tip's distance from the trocar > 0) with the retraction's budget; bottom, the
    distance left (the tip's distance from the trocar along the manipulator, mm) and that of the
    soft body's base (the tip's less the module lengths), 0 at the port. Shaded: the port on the
    soft body (its base out, its tip in). Raises ValueError without a retract phase."""
    rows = retract_rows(run)
    a = run.arrays
    t = a["t"][rows]
    tip = distance_left(a)[rows]
    base = tip - a["module_lengths"][rows].sum(axis=1)
    error = np.where(inside(a)[rows], a["trocar_error"][rows], np.nan)
    info = run.metrics.get("retraction") or {}
    fig = new_figure(*PORT_SIZE)
    top, bottom = fig.subplots(2, 1, sharex=True)
    for ax in (top, bottom):
        _shade(ax, t, (base < -CROSSING_TOLERANCE) & (tip > 0))
        ax.grid(alpha=0.3)
    worst = np.nanmax(error) if np.isfinite(error).any() else None
    top.plot(t, error * MM, color=LQR_COLOUR, lw=1.4,
             label="trocar error while inside" + ("" if worst is None else f" (max {worst * MM:.2f} mm)"))
    top.axhline(TROCAR_BOUND * MM, color="0.3", ls="--", lw=1, label=f"{TROCAR_BOUND * MM:g} mm (the retraction's budget)")
    top.set_ylabel("trocar error [mm]")
    top.set_title(f"{run.title}: the port during retraction (done {info.get('done', '?')}, trocar relaxed "
                  f"{info.get('trocar_relaxed_steps', '?')} steps)")
    top.legend(loc="upper left", fontsize=8)
    bottom.plot(t, tip * MM, color="k", lw=1.6, label="distance left: the tip's, along the manipulator")
    bottom.plot(t, base * MM, color=GMR_COLOUR, lw=1.2, ls="--", label="the soft body's base (tip less module lengths)")
    bottom.axhline(0.0, color=TROCAR_COLOUR, lw=1.1, label="the port (0 mm)")
    bottom.set_ylabel("distance from the trocar [mm]")
    bottom.set_xlabel("time [s]")
    bottom.set_xlim(t[0], t[-1])
    bottom.legend(loc="upper right", fontsize=8)
    return fig


def _shade(ax, t: np.ndarray, mask: np.ndarray) -> None:
    """Shade the spans of ``t`` where ``mask`` holds (the port on the soft body), labelled once."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    for i, (start, end) in enumerate(zip(edges[::2], edges[1::2])):
        ax.axvspan(t[start], t[end - 1], color=CROSSING_SHADE, lw=0, zorder=0,
                   label="port on the soft body" if i == 0 else None)
