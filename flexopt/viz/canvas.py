"""Headless figures: every figure is a bare matplotlib Figure on an Agg canvas (no pyplot, no
GUI backend, whatever MPLBACKEND says), written at an exact pixel size."""
from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DPI = 100
MM = 1e3  # figures show lengths in mm; the run files hold metres


def new_figure(width_px: int, height_px: int, dpi: int = DPI) -> Figure:
    """A Figure of exactly width_px x height_px pixels when saved at ``dpi``."""
    fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: Path) -> Path:
    """Write the PNG at the figure's own size (no tight bounding box: the size stays exact)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=fig.dpi)
    return path
