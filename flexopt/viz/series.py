"""Time series of a run: clearance of the base, middle and tip points (paper Figs. 4, 5) and the
module lengths and their ratio (Fig. 6), over time in s with the phases shaded."""
from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .canvas import MM, new_figure
from .run import RunData

CLEARANCE_SIZE = (1000, 500)
LENGTHS_SIZE = (1000, 700)
POINT_NAMES = ("base", "middle", "tip")
POINT_COLOURS = ("#1b9e77", "#7570b3", "#d95f02")
PHASE_SHADES = ("#f2f2f2", "#dde6f0")
#: the zero line (contact) in a neutral style: red is a data colour in some figures
CONTACT_STYLE = dict(color="0.15", lw=1.1, ls="-")
#: why the base and middle curves start late (a reader stumbles on it otherwise)
OUTSIDE_NOTE = "A point's curve starts when it enters the patient: outside, it has no clearance."
OUTSIDE_NOTE_SHORT = "a point's curve starts when it\nenters the patient (no clearance\noutside)"


def shade_phases(ax: Axes, run: RunData) -> None:
    """Alternating bands behind the data, one per phase, named at the top of the axes."""
    for i, (name, t0, t1) in enumerate(run.phase_spans()):
        ax.axvspan(t0, t1, color=PHASE_SHADES[i % 2], zorder=0, lw=0)
        ax.text(0.5 * (t0 + t1), 1.0, name, transform=ax.get_xaxis_transform(), ha="center", va="bottom",
                fontsize=8, color="0.3", clip_on=False)


def clearance_figure(run: RunData) -> Figure:
    """Clearance (mm) of the body points at sigma = 0, M/2, M (gaps while a point is outside the
    patient) and the smallest clearance of the whole body inside; 0 = contact."""
    a = run.arrays
    fig = new_figure(*CLEARANCE_SIZE)
    ax = fig.add_subplot(1, 1, 1)
    shade_phases(ax, run)
    sig = a["point_clearance_sigma"]
    for j, (name, colour) in enumerate(zip(POINT_NAMES, POINT_COLOURS)):
        y = a["point_clearance"][:, j]
        inside = np.flatnonzero(np.isfinite(y))
        when = (", never inside" if not inside.size else "" if inside[0] == 0
                else f", inside from t = {a['t'][inside[0]]:.2f} s")
        ax.plot(a["t"], y * MM, color=colour, lw=1.6, label=f"{name} point (sigma = {sig[j]:g}){when}")
    body = np.where(np.isfinite(a["clearance"]), a["clearance"], np.nan) * MM
    ax.plot(a["t"], body, color="k", lw=1, ls="--", label="whole body (minimum)")
    ax.axhline(0.0, **CONTACT_STYLE, label="contact (0 mm)")
    ax.set_xlim(a["t"][0], a["t"][-1])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("clearance to the nearest organ [mm]")
    ax.set_title(f"{run.title}: clearance", pad=16)
    # beside the axes (inside, it hid the late curves), with why some curves start late
    fig.legend(loc="outside right upper", fontsize=8, title=OUTSIDE_NOTE_SHORT, title_fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def lengths_figure(run: RunData) -> Figure:
    """Top (M >= 2): ratio L_{m+1} / L_m of consecutive modules with the ratios the length
    limits allow (Fig. 6); bottom: module lengths (mm) with L0, the nominal and the largest length."""
    a, spec = run.arrays, run.spec
    lengths = a["module_lengths"]
    top = spec.rest_length * (1 + spec.max_elongation)
    nominal = spec.rest_length * (1 + spec.nominal_elongation)
    fig = new_figure(*LENGTHS_SIZE)
    rows = 2 if spec.modules > 1 else 1
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    if rows == 2:
        ax = axes[0]
        shade_phases(ax, run)
        for m in range(spec.modules - 1):
            ax.plot(a["t"], lengths[:, m + 1] / lengths[:, m], lw=1.6, label=f"L{m + 2} / L{m + 1}")
        for bound in (spec.rest_length / top, top / spec.rest_length):
            ax.axhline(bound, color="#c00000", ls="--", lw=1)
        ax.axhline(1.0, color="0.4", ls=":", lw=1)
        ax.set_ylabel("length ratio [-]")
        ax.set_title(f"{run.title}: module length ratio (dashed: the limits allow)", pad=16)
        ax.legend(loc="upper right", fontsize=8)
    ax = axes[-1]
    shade_phases(ax, run)
    for m in range(spec.modules):
        ax.plot(a["t"], lengths[:, m] * MM, lw=1.6, label=f"L{m + 1}")
    ax.axhline(spec.rest_length * MM, color="#c00000", ls="--", lw=1, label="limits L0, (1 + e_max) L0")
    ax.axhline(top * MM, color="#c00000", ls="--", lw=1)
    ax.axhline(nominal * MM, color="0.4", ls=":", lw=1, label="nominal")
    ax.set_ylabel("module length [mm]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="upper right", fontsize=8)
    for ax in axes:
        ax.set_xlim(a["t"][0], a["t"][-1])
        ax.grid(alpha=0.3)
    return fig
