"""Everything ``flexopt plot`` writes for one saved run."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from ..control import ControllerSettings
from ..robot import RobotSpec
from .canvas import save_png
from .run import load_run
from .scene import scene_figure
from .series import clearance_figure, lengths_figure
from .retraction import retraction_figure
from .shape import learned_shape

SCENE, CLEARANCE, LENGTHS, RETRACTION = "scene.png", "clearance.png", "length_ratio.png", "retraction.png"
ANIMATION, VIEW = "animation.gif", "view.html"


def plot_run(run_dir: str | Path, out_dir: str | Path | None = None, *, html: bool = True,
             animate: bool = False, spec: RobotSpec | None = None,
             settings: ControllerSettings | Mapping[str, Any] | None = None) -> list[Path]:
    """Write the figures of the run in ``run_dir`` into ``out_dir`` (default: the run folder):
    scene.png, clearance.png, length_ratio.png, retraction.png (runs with a retract phase),
    view.html (``html``) and animation.gif (``animate``). Returns the written paths."""
    run = load_run(run_dir, spec, settings)
    out = Path(out_dir) if out_dir is not None else run.path
    shape = learned_shape(run)
    written = [save_png(scene_figure(run, shape), out / SCENE),
               save_png(clearance_figure(run), out / CLEARANCE),
               save_png(lengths_figure(run), out / LENGTHS)]
    if run.retract_phase is not None:
        written.append(save_png(retraction_figure(run, shape), out / RETRACTION))
    if html:
        from .html import write_view

        written.append(write_view(run, out / VIEW, shape))
    if animate:
        from .animation import write_gif

        written.append(write_gif(run, out / ANIMATION))
    return written
