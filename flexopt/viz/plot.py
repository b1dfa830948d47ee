"""Everything ``flexopt plot`` writes for one saved run."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Mapping

from ..control import ControllerSettings
from ..robot import RobotSpec
from .actuators import pressures_figure, reach_figure
from .canvas import save_png
from .run import load_run
from .scene import scene_figure
from .series import clearance_figure, lengths_figure
from .history import history_figure
from .retraction import port_figure, retraction_figure
from .shape import learned_shape

SCENE, CLEARANCE, LENGTHS, RETRACTION = "scene.png", "clearance.png", "length_ratio.png", "retraction.png"
PORT = "retraction_port.png"
PRESSURES, REACH = "pressures.png", "reach.png"
HISTORY = "mixture_history.png"
ANIMATION, VIDEO, VIEW = "animation.gif", "animation.mp4", "view.html"


def plot_run(run_dir: str | Path, out_dir: str | Path | None = None, *, html: bool = True,
             animate: bool = False, spec: RobotSpec | None = None,
             settings: ControllerSettings | Mapping[str, Any] | None = None) -> list[Path]:
    """Write the figures of the run in ``run_dir`` into ``out_dir`` (default: the run folder):
    scene.png, clearance.png, length_ratio.png, retraction.png and retraction_port.png (runs with
    a retract phase), pressures.png and reach.png (runs of a model with an actuation block),
    mixture_history.png (runs that recorded it),
    view.html (``html``), animation.gif and animation.mp4 (``animate``; without an MP4 encoder a
    one-line note on stderr says why there is no MP4). Returns the written paths."""
    run = load_run(run_dir, spec, settings)
    out = Path(out_dir) if out_dir is not None else run.path
    shape = learned_shape(run)
    written = [save_png(scene_figure(run, shape), out / SCENE),
               save_png(clearance_figure(run), out / CLEARANCE),
               save_png(lengths_figure(run), out / LENGTHS)]
    if run.retract_phase is not None:
        written.append(save_png(retraction_figure(run, shape), out / RETRACTION))
        written.append(save_png(port_figure(run), out / PORT))
    if "pressures" in run.arrays and run.spec.actuation is not None:
        written.append(save_png(pressures_figure(run), out / PRESSURES))
        written.append(save_png(reach_figure(run), out / REACH))
    if run.mixture_history:
        written.append(save_png(history_figure(run), out / HISTORY))
    if html:
        from .html import write_view

        written.append(write_view(run, out / VIEW, shape))
    if animate:
        from .animation import ffmpeg_exe, write_gif, write_mp4

        written.append(write_gif(run, out / ANIMATION))
        exe = ffmpeg_exe()
        if exe is None:
            print(f"flexopt: {VIDEO} skipped: no MP4 encoder (pip install imageio-ffmpeg)", file=sys.stderr)
        else:
            written.append(write_mp4(run, out / VIDEO, exe=exe))
    return written
