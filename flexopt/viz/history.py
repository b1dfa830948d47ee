"""The mixture's history (paper Figs. 10-11): the learned free space growing as the surgeon
explores, one 3D panel per snapshot of the run (``gmm_history_*``, flexopt.sim.history), all on
the same axes limits."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .canvas import new_figure
from .run import RunData
from .scene import SceneAxes, instant_colours

PANEL_WIDTH, PANEL_HEIGHT, LEGEND_WIDTH = 400, 520, 300
PANELS = 4


def history_snapshots(run: RunData, panels: int = PANELS) -> list[int]:
    """Indices of up to ``panels`` snapshots to draw: the first (the initial model), the last one
    before any retraction, and phase ends (else evenly spaced snapshots) between them."""
    history = run.mixture_history
    if not history:
        return []
    last = run.shape_step() + 1  # steps taken at the learned shape's row
    steps = np.array([s for s, _ in history])
    usable = np.flatnonzero(steps <= last)
    ends = set(int(np.flatnonzero(run.arrays["phase"] == i)[-1]) + 1
               for i in range(len(run.phase_names)) if np.any(run.arrays["phase"] == i))
    inner = [int(i) for i in usable[1:-1] if steps[i] in ends] or [int(i) for i in usable[1:-1]]
    if len(inner) > panels - 2:
        inner = [inner[int(j)] for j in np.linspace(0, len(inner) - 1, panels - 2).round()]
    return sorted({int(usable[0]), *inner, int(usable[-1])})


def history_figure(run: RunData, panels: int = PANELS) -> Figure:
    """The organs, the trocar, the body and the tip path up to each snapshot, and the snapshot's
    1-sigma position ellipsoids. Raises ValueError when the run has no history."""
    picked = history_snapshots(run, panels)
    if not picked:
        raise ValueError(f"{run.path}: the run has no mixture history (written by an older flexopt)")
    a = run.arrays
    radius = float(a["radius"])
    fig = new_figure(PANEL_WIDTH * len(picked) + LEGEND_WIDTH, PANEL_HEIGHT)
    axes = []
    colours = instant_colours(len(picked))
    for i, (index, colour) in enumerate(zip(picked, colours)):
        step, mixture = run.mixture_history[index]
        row = max(step - 1, 0)
        t = a["t"][row] if step else 0.0
        sa = SceneAxes(fig, 1, len(picked), i + 1,
                       title=f"t = {t:.2f} s, {len(mixture['gmm_priors'])} components")
        sa.organs(run.obstacles)
        sa.zones(run.zones)
        sa.trocar(radius)
        sa.body(a["backbone"][row], a["backbone_s"][row], radius, colour, label="body at that time", alpha=0.35)
        if step:
            sa.path(a["tip"][:step], "k", "tip path so far", lw=0.8, ls=":")
        sa.mixture(mixture["gmm_means"], mixture["gmm_covariances"], label="mixture, 1 sigma")
        axes.append(sa)
    pooled = np.vstack([sa.extent() for sa in axes])
    for sa in axes:
        sa.equal_aspect(pooled)
    axes[-1].legend()
    fig.suptitle(f"{run.title}: the learned mixture over time (lengths in mm)")
    return fig
