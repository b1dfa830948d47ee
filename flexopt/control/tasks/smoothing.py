"""Steps the simulator plans itself (the retraction), as user tasks (QPController.add_task) on the
step measured in metres: rows D dq ~ D wanted, D = L0 on angles and 1 on lengths (m), as the
damping task's (an arm's joints: the lever of the shaft and the body).

- Smooth steps: the step stays near the previous one (a soft penalty on the second difference of
  q), where a change of regime (a body crossing the port, the tip's last stretch) would otherwise
  start a coordinate at its full rate in one step. ``previous`` is the last step taken (rad and
  m), set by whoever applies the steps.
- A configuration target: the configuration toward ``target`` (rad and m), set by whoever moves
  it (the retraction's recorded route, flexopt.sim.retrace).

No rows while the value is None. Units: m.
"""
from __future__ import annotations

import numpy as np


class _StepTask:
    """weight ||D (dq - wanted(q))||^2 (``weight`` dimensionless, against the body rows)."""

    def __init__(self, weight: float):
        if not weight > 0:
            raise ValueError(f"weight must be > 0, got {weight!r}")
        self.weight = float(weight)

    def wanted(self, q: np.ndarray) -> np.ndarray | None:
        raise NotImplementedError

    def residual(self, robot, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(A (n_dof, n_dof), b (n_dof,)) in m, or None while there is nothing to want."""
        wanted = self.wanted(q)
        if wanted is None:
            return None
        scale = step_scale(robot)
        return np.diag(scale), scale * wanted


class StepSmoothingTask(_StepTask):
    """weight ||D (dq - previous)||^2."""

    name = "smoothing"

    def __init__(self, weight: float, previous: np.ndarray | None = None):
        super().__init__(weight)
        self.previous = previous

    def wanted(self, q: np.ndarray) -> np.ndarray | None:
        return self.previous


class ConfigurationTask(_StepTask):
    """weight ||D (q + dq - target)||^2: the configuration toward ``target`` (n_dof,)."""

    name = "configuration"

    def __init__(self, weight: float, target: np.ndarray | None = None):
        super().__init__(weight)
        self.target = target

    def wanted(self, q: np.ndarray) -> np.ndarray | None:
        return None if self.target is None else self.target - q


def step_scale(robot) -> np.ndarray:
    """D (n_dof,): a step's coordinates in metres (L0 on angles, 1 on lengths; an arm's joints:
    the lever of the shaft and the body at nominal length)."""
    layout = robot.layout
    scale = np.ones(robot.n_dof)
    scale[layout.angles] = robot.rest_length
    if robot.arm is not None:
        scale[:layout.n_carrier] = robot.arm.shaft_length + robot.n_modules * robot.nominal_length
    return scale
