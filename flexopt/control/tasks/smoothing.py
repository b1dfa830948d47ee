"""Smooth steps: the step stays near the previous one (a soft penalty on the second difference of
q), for motions the controller plans itself (the retraction), where a change of regime (a body
crossing the port, the tip's last stretch) would otherwise start a coordinate at its full rate in
one step. A user task (QPController.add_task): rows D (dq - previous) ~ 0, D = L0 on angles and
1 on lengths (m), as the damping task's (an arm's joints: the lever of the shaft and the body).
``previous`` is the last step taken (rad and m), set by whoever applies the steps; no rows while
it is None. Units: m.
"""
from __future__ import annotations

import numpy as np


class StepSmoothingTask:
    """weight ||D (dq - previous)||^2 (``weight`` dimensionless, against the body rows)."""

    name = "smoothing"

    def __init__(self, weight: float, previous: np.ndarray | None = None):
        if not weight > 0:
            raise ValueError(f"weight must be > 0, got {weight!r}")
        self.weight = float(weight)
        self.previous = previous

    def residual(self, robot, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(A (n_dof, n_dof), b (n_dof,)) in m, or None without a previous step."""
        if self.previous is None:
            return None
        scale = step_scale(robot)
        return np.diag(scale), scale * self.previous


class ConfigurationTask:
    """weight ||D (q + dq - target)||^2: the configuration toward ``target`` (n_dof,) rad and m,
    set by whoever moves it (the retraction's recorded route, flexopt.sim.retrace); no rows while
    it is None. D as StepSmoothingTask's (m)."""

    name = "configuration"

    def __init__(self, weight: float, target: np.ndarray | None = None):
        if not weight > 0:
            raise ValueError(f"weight must be > 0, got {weight!r}")
        self.weight = float(weight)
        self.target = target

    def residual(self, robot, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(A (n_dof, n_dof), b (n_dof,)) in m, or None without a target."""
        if self.target is None:
            return None
        scale = step_scale(robot)
        return np.diag(scale), scale * (self.target - q)


def step_scale(robot) -> np.ndarray:
    """D (n_dof,): a step's coordinates in metres (L0 on angles, 1 on lengths; an arm's joints:
    the lever of the shaft and the body at nominal length)."""
    layout = robot.layout
    scale = np.ones(robot.n_dof)
    scale[layout.angles] = robot.rest_length
    if robot.arm is not None:
        scale[:layout.n_carrier] = robot.arm.shaft_length + robot.n_modules * robot.nominal_length
    return scale
