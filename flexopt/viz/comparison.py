"""Side-by-side figures of the controllers of a comparison on the same scene, from the trial-0 runs
that ``compare(..., runs_dir=...)`` keeps (one run folder per summary row)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..robot import RobotSpec
from ..sim.compare import run_dir_name
from .canvas import MM, new_figure, save_png
from .run import RunData, load_run
from .scene import LQR_COLOUR, SceneAxes, draw_bodies
from .series import CONTACT_STYLE, OUTSIDE_NOTE, POINT_NAMES, shade_phases
from .shape import learned_shape

COMPARE_SCENE, COMPARE_CLEARANCE, COMPARE_LENGTHS = "compare_scene.png", "compare_clearance.png", "compare_length_ratio.png"
PANEL_WIDTH, PANEL_HEIGHT, LEGEND_WIDTH = 420, 560, 230
SERIES_SIZE = (1100, 700)
#: one colour per compared run: matplotlib's tab10 without its red (limits and contact lines
#: are drawn in red or black) and its grey
RUN_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")


def run_colour(i: int) -> str:
    return RUN_COLOURS[i % len(RUN_COLOURS)]


def compare_scene_figure(runs: dict[str, RunData], instants: int = 4) -> Figure:
    """One 3D panel per run (label -> run), all on the same axes limits: organs, trocar, the body at
    ``instants`` instants, the tip path and the LQR curve of the final mixture."""
    fig = new_figure(PANEL_WIDTH * len(runs) + LEGEND_WIDTH, PANEL_HEIGHT)
    panels = []
    for i, (label, run) in enumerate(runs.items()):
        shape = learned_shape(run)
        a = run.arrays
        sa = SceneAxes(fig, 1, len(runs), i + 1, title=label)
        sa.organs(run.obstacles)
        sa.zones(run.zones)
        sa.trocar(float(a["radius"]))
        steps = run.instants(instants, last=shape.step)
        draw_bodies(sa, run, steps)
        sa.path(a["tip"][:shape.step + 1], "k", "tip path", lw=0.8, ls=":")
        if len(shape.curve):
            sa.path(shape.curve, LQR_COLOUR, "LQR curve (final mixture)", lw=2)
        panels.append(sa)
    pooled = np.vstack([sa.extent() for sa in panels])
    for sa in panels:
        sa.equal_aspect(pooled)
    panels[0].legend()
    fig.suptitle(f"{next(iter(runs.values())).metrics.get('problem', '')}: the controllers on the same scene")
    return fig


def compare_clearance_figure(runs: dict[str, RunData]) -> Figure:
    """Clearance (mm) over time of the base, middle and tip points and of the whole body, one line
    per run; the phases of the first run shaded."""
    fig = new_figure(*SERIES_SIZE)
    axes = [fig.add_subplot(2, 2, i + 1) for i in range(4)]
    first = next(iter(runs.values()))
    for j, ax in enumerate(axes):
        shade_phases(ax, first)
        for i, (label, run) in enumerate(runs.items()):
            a = run.arrays
            y = a["point_clearance"][:, j] if j < 3 else np.where(np.isfinite(a["clearance"]), a["clearance"], np.nan)
            ax.plot(a["t"], y * MM, lw=1.3, color=run_colour(i), label=label)
        ax.axhline(0.0, **CONTACT_STYLE)
        ax.set_xlim(0.0, max(float(r.arrays["t"][-1]) for r in runs.values()))
        ax.set_title(f"{POINT_NAMES[j]} point" + (" (from when it enters the patient)" if j < 2 else "")
                     if j < 3 else "whole body (minimum)", pad=14, fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("clearance [mm]")
        ax.grid(alpha=0.3)
    handles = [Line2D([], [], color=run_colour(i), lw=1.3, label=label) for i, label in enumerate(runs)]
    handles.append(Line2D([], [], **CONTACT_STYLE, label="contact (0 mm)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    fig.suptitle(f"{first.metrics.get('problem', '')}: clearance to the nearest organ. {OUTSIDE_NOTE}",
                 fontsize=10)
    return fig


def compare_lengths_figure(runs: dict[str, RunData]) -> Figure:
    """Ratio L_{m+1} / L_m of consecutive modules over time, one line per run, with the ratios the
    length limits allow (dashed); with one module, its length in mm."""
    first = next(iter(runs.values()))
    spec = first.spec
    top = spec.rest_length * (1 + spec.max_elongation)
    pairs = max(spec.modules - 1, 1)
    fig = new_figure(SERIES_SIZE[0], 180 + 260 * pairs)
    for m in range(pairs):
        ax = fig.add_subplot(pairs, 1, m + 1)
        shade_phases(ax, first)
        for i, (label, run) in enumerate(runs.items()):
            L = run.arrays["module_lengths"]
            y = L[:, m + 1] / L[:, m] if spec.modules > 1 else L[:, 0] * MM
            ax.plot(run.arrays["t"], y, lw=1.3, color=run_colour(i), label=label)
        bounds = (spec.rest_length / top, top / spec.rest_length) if spec.modules > 1 else (
            spec.rest_length * MM, top * MM)
        for b in bounds:
            ax.axhline(b, color="#c00000", ls="--", lw=1)
        ax.set_xlim(0.0, max(float(r.arrays["t"][-1]) for r in runs.values()))
        ax.set_ylabel(f"L{m + 2} / L{m + 1} [-]" if spec.modules > 1 else "L1 [mm]")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        if m == 0:
            ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"{first.metrics.get('problem', '')}: module length ratio (dashed: the limits allow)")
    return fig


def plot_comparison(result: Mapping[str, Any], runs_dir: str | Path, out_dir: str | Path,
                    spec: RobotSpec | None = None, base_settings: Mapping[str, Any] | None = None) -> list[Path]:
    """Write compare_scene.png, compare_clearance.png and compare_length_ratio.png into ``out_dir``
    from the kept runs of ``result`` (compare()'s return value) under ``runs_dir``. ``spec`` and
    ``base_settings`` (the problem's controller overrides) as in load_run; each row's own swept
    overrides are added. Returns the written paths."""
    runs = {row["label"]: load_run(Path(runs_dir) / run_dir_name(row["label"]), spec,
                                   {**dict(base_settings or {}), **row["overrides"]})
            for row in result["summary"]}
    out = Path(out_dir)
    return [save_png(compare_scene_figure(runs), out / COMPARE_SCENE),
            save_png(compare_clearance_figure(runs), out / COMPARE_CLEARANCE),
            save_png(compare_lengths_figure(runs), out / COMPARE_LENGTHS)]
