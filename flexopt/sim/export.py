"""A run's per-step table as CSV (``flexopt export RUN_DIR --csv``): one row per control step,
scalar columns and the small vectors flattened (SI units: m, rad, s).

Columns, in order (M modules):

- ``step`` (0, 1, ...), ``t`` [s] (time at the end of the step), ``phase`` (index), ``phase_name``,
  ``status`` (the controller's step status),
- ``q_pivot_x, q_pivot_y`` [rad], ``q_insertion`` [m] (on a carrier arm instead ``q_JOINT`` [rad]
  for each of its joints, by their URDF names), then per module m = 1 .. M
  ``q_theta_x{m}, q_theta_y{m}`` [rad], ``q_L{m}`` [m]: the configuration after the step,
- ``tip_x, tip_y, tip_z`` and ``tip_ref_x, tip_ref_y, tip_ref_z`` [m], ``tip_error`` [m]
  (their distance),
- ``module_length_{m}`` [m] and ``bending_{m}`` [rad] for m = 1 .. M,
- ``clearance`` [m] (the whole body inside the patient; negative = collision),
  ``clearance_base, clearance_middle, clearance_tip`` [m] (the points sigma = 0, M/2, M),
- ``trocar_error`` [m], ``limit_request`` (0/1: the command was clamped), ``step_time`` [s].

An empty cell is undefined: no body inside the patient yet, or that point still outside. Numbers
are written with Python's shortest round-trip repr, so reading them back gives the saved floats.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..robot.configuration import IDEAL_CARRIER

CSV_NAME = "trajectory.csv"


def csv_columns(modules: int, carrier: tuple[str, ...] = IDEAL_CARRIER) -> list[str]:
    """The column names of the table of a run of a robot with ``modules`` modules on the carrier
    of coordinates ``carrier`` (the ideal one, or an arm's joint names)."""
    q = [f"q_{name}" for name in carrier]
    for m in range(1, modules + 1):
        q += [f"q_theta_x{m}", f"q_theta_y{m}", f"q_L{m}"]
    return (["step", "t", "phase", "phase_name", "status"] + q
            + [f"tip_{c}" for c in "xyz"] + [f"tip_ref_{c}" for c in "xyz"] + ["tip_error"]
            + [f"module_length_{m}" for m in range(1, modules + 1)] + [f"bending_{m}" for m in range(1, modules + 1)]
            + ["clearance", "clearance_base", "clearance_middle", "clearance_tip", "trocar_error",
               "limit_request", "step_time"])


def _cell(x) -> str:
    if isinstance(x, (str, np.str_)):
        return str(x)
    x = float(x)
    return "" if math.isnan(x) else repr(x)


def export_csv(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Write the per-step table of the run in ``run_dir`` to ``out`` (default
    RUN_DIR/trajectory.csv); returns its path. ConfigError when the folder is not a run."""
    run = Path(run_dir)
    npz = run / "trajectory.npz"
    if not npz.is_file():
        raise ConfigError(f"{run}: not a run folder (no trajectory.npz); make one with flexopt run")
    with np.load(npz) as data:
        a = {k: data[k] for k in ("t", "q", "tip", "tip_ref", "module_lengths", "bending", "phase",
                                  "phase_names", "clearance", "point_clearance", "trocar_error",
                                  "limit_request", "step_time", "status")}
        carrier = tuple(str(n) for n in data["arm_joint_names"]) if "arm_joint_names" in data else IDEAL_CARRIER
    names = [str(n) for n in a["phase_names"]]
    modules = (a["q"].shape[1] - len(carrier)) // 3
    tip_error = np.linalg.norm(a["tip"] - a["tip_ref"], axis=1)
    path = Path(out) if out is not None else run / CSV_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(csv_columns(modules, carrier))
        for k in range(len(a["t"])):
            phase = int(a["phase"][k])
            row = [k, a["t"][k], phase, names[phase], a["status"][k], *a["q"][k], *a["tip"][k], *a["tip_ref"][k],
                   tip_error[k], *a["module_lengths"][k], *a["bending"][k], a["clearance"][k],
                   *a["point_clearance"][k], a["trocar_error"][k], int(a["limit_request"][k]), a["step_time"][k]]
            writer.writerow([str(x) if isinstance(x, int) else _cell(x) for x in row])
    return path
