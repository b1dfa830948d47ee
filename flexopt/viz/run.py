"""A saved run read back for plotting: ``trajectory.npz`` + ``metrics.json`` of a run folder.

Plotting only ever reads these files, never the control loop. The run files carry the robot model
and the controller settings of the run (``robot`` and ``settings``, JSON), which the learned-shape
overlays need; a caller may override them.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..control import ControllerSettings
from ..errors import ConfigError
from ..robot import RobotSpec
from ..control.zone_log import ZoneSpan
from ..sim.forbidden import saved_spans
from ..sim.geometry import Obstacle
from ..sim.history import unpack_history

RETRACT_SUFFIX = "-retract"


@dataclass
class RunData:
    """The arrays of ``trajectory.npz`` (SI units, see flexopt.sim.metrics.write_run), the parsed
    organs, ``metrics.json``, the robot model and the controller settings of the run."""

    path: Path
    arrays: dict[str, np.ndarray]
    obstacles: list[Obstacle]
    metrics: dict[str, Any]
    spec: RobotSpec
    settings: ControllerSettings

    @property
    def phase_names(self) -> list[str]:
        return [str(p) for p in self.arrays["phase_names"]]

    @property
    def title(self) -> str:
        """"problem with controller", as in the run summary."""
        return f"{self.metrics.get('problem', self.path.name)} with {self.metrics.get('controller', '?')}"

    @property
    def retract_phase(self) -> int | None:
        """Index of the retraction phase (name ending in "-retract"), None without one."""
        hits = [i for i, n in enumerate(self.phase_names) if n.endswith(RETRACT_SUFFIX)]
        return hits[0] if hits else None

    def phase_spans(self) -> list[tuple[str, float, float]]:
        """(name, first t, last t) in s of every phase that has steps."""
        t, phase = self.arrays["t"], self.arrays["phase"]
        return [(name, float(t[phase == i][0]), float(t[phase == i][-1]))
                for i, name in enumerate(self.phase_names) if np.any(phase == i)]

    @property
    def zones(self) -> list[ZoneSpan]:
        """The forbidden zones given during the run and when they held (``zone_*`` keys; [] for a
        run without zones or written before they were saved)."""
        return saved_spans(self.arrays)

    @property
    def mixture_history(self) -> list:
        """[(steps taken, {gmm_priors, gmm_means, gmm_covariances})] snapshots of the controller's
        mixture (flexopt.sim.history); [] for a run file written before they were recorded."""
        return unpack_history(self.arrays)

    def shape_step(self) -> int:
        """The step whose configuration the learned-shape overlays use: the last one, or with a
        retraction the last step before it (afterwards the body has left the patient)."""
        r = self.retract_phase
        before = np.flatnonzero(self.arrays["phase"] < r) if r is not None else np.array([], int)
        return int(before[-1]) if before.size else len(self.arrays["t"]) - 1

    def instants(self, count: int = 5, last: int | None = None) -> np.ndarray:
        """About ``count`` step indices (up to step ``last``, default the final one) to draw the
        body at: the end of every phase, topped up with evenly spaced steps, sorted and unique."""
        n = len(self.arrays["t"]) if last is None else last + 1
        phase = self.arrays["phase"][:n]
        ends = [int(np.flatnonzero(phase == i)[-1]) for i in range(len(self.phase_names)) if np.any(phase == i)]
        picked = set(ends[-count:])
        for k in np.linspace(0, n - 1, count).round().astype(int):
            if len(picked) >= count:
                break
            picked.add(int(k))
        return np.array(sorted(picked))


def load_run(run_dir: str | Path, spec: RobotSpec | None = None,
             settings: ControllerSettings | Mapping[str, Any] | None = None) -> RunData:
    """Read a run folder; ``spec`` and ``settings`` override the run's own robot and settings.
    Raises ConfigError when the folder is not a run."""
    path = Path(run_dir)
    npz, js = path / "trajectory.npz", path / "metrics.json"
    if not npz.is_file():
        raise ConfigError(f"{path}: not a run folder (no trajectory.npz); make one with flexopt run")
    with np.load(npz) as data:
        arrays = {k: data[k] for k in data.files}
    missing = [k for k in ("robot", "settings", "obstacles") if k not in arrays]
    if missing:
        raise ConfigError(f"{npz}: has no {', '.join(missing)} (written by an older flexopt): run it again")
    metrics = json.loads(js.read_text()) if js.is_file() else {}
    obstacles = [Obstacle(tuple(o["center"]), tuple(o["semi_axes"]), tuple(o["rotation"]))
                 for o in json.loads(str(arrays["obstacles"]))]
    if spec is None:
        spec = RobotSpec.from_dict(json.loads(str(arrays["robot"])), source=f"{npz}: robot")
    carrier = len(arrays["arm_joint_names"]) if "arm_joint_names" in arrays else 3  # an arm's joints, or the ideal 3
    modules = (arrays["q"].shape[1] - carrier) // 3
    if spec.modules != modules:
        raise ConfigError(f"{path}: the run has {modules} modules but the model {spec.name} has {spec.modules}")
    if not isinstance(settings, ControllerSettings):
        saved = json.loads(str(arrays["settings"]))
        settings = ControllerSettings.from_dict({**saved, **dict(settings or {})}, source=f"{npz}: settings")
    return RunData(path, arrays, obstacles, metrics, spec, settings)
