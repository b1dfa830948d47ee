"""Figures of saved runs: paper-style PNGs, a GIF animation and a self-contained
interactive HTML view. Plotting only reads run folders (trajectory.npz, metrics.json), never the
control loop; matplotlib renders on an Agg canvas, so it works headless."""
from .comparison import plot_comparison
from .plot import plot_run
from .run import RunData, load_run

__all__ = ["RunData", "load_run", "plot_comparison", "plot_run"]
