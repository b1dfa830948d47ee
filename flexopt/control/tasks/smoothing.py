"""Steps the simulator plans itself (the retraction), as tasks on the step measured in metres: rows
D dq ~ D wanted, D the damping task's (tasks.posture.step_scale: L0 on angles and 1 on lengths,
m; an arm's joints: the lever of the shaft and the body), read from the step state.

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

from ..protocol import Task


class _StepTask(Task):
    """weight ||D (dq - wanted(q))||^2 (``weight`` dimensionless, against the body rows); the
    value the rows want is the attribute named by ``holds`` (None: no rows)."""

    holds = ""

    def __init__(self, weight: float, value: np.ndarray | None = None):
        if not weight > 0:
            raise ValueError(f"weight must be > 0, got {weight!r}")
        self.weight = float(weight)
        setattr(self, self.holds, value)

    def wanted(self, q: np.ndarray) -> np.ndarray | None:
        raise NotImplementedError

    def qp_rows(self, state) -> tuple[np.ndarray, np.ndarray] | None:
        """(A (n_dof, n_dof), b (n_dof,)) in m, or None while there is nothing to want."""
        wanted = self.wanted(state.q)
        if wanted is None:
            return None
        scale = state.step_scale
        return np.diag(scale), scale * wanted


class StepSmoothingTask(_StepTask):
    """weight ||D (dq - previous)||^2: ``StepSmoothingTask(weight, previous)``."""

    name, holds = "smoothing", "previous"

    def wanted(self, q: np.ndarray) -> np.ndarray | None:
        return self.previous


class ConfigurationTask(_StepTask):
    """weight ||D (q + dq - target)||^2: the configuration toward ``target`` (n_dof,),
    ``ConfigurationTask(weight, target)``."""

    name, holds = "configuration", "target"

    def wanted(self, q: np.ndarray) -> np.ndarray | None:
        target = self.target
        return None if target is None else target - q
