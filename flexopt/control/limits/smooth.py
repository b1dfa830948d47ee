"""A bounded second difference: the step of a module's lengths and bending may change from the
previous step by at most max(fraction * rate * dt, |previous|) per coordinate (no chattering in
the retraction). A coordinate can thus never reverse at its full rate in one step
(the second difference stays within one step's rate), while stopping (dq_j = 0) is always
admitted: the rows never make the QP infeasible by themselves. Its QP rows are numbers at each
step (``qp_rows(state)``); ``previous`` is the last step taken (rad and m), set by whoever applies
the steps (no rows while it is None). Units: rad, m, s.
"""
from __future__ import annotations

import numpy as np

from ..protocol import Limit
from .bounds import rate_bounds
from .port import SLACK


class StepChangeLimit(Limit):
    """|dq_j - previous_j| <= max(fraction rate_j dt, |previous_j|) on every module's lengths and
    bending coordinates; ``settings`` give the rates (ControllerSettings)."""

    name = "step_change"

    def __init__(self, settings, fraction: float = 0.25, previous: np.ndarray | None = None):
        if not 0 < fraction <= 1:
            raise ValueError(f"fraction must be in (0, 1], got {fraction!r}")
        self.settings, self.fraction, self.previous = settings, float(fraction), previous

    def qp_rows(self, state) -> tuple[np.ndarray, np.ndarray]:
        robot, dt = state.robot, state.dt
        layout = robot.layout
        cols = np.concatenate([layout.bending.ravel(), layout.lengths]).astype(int)
        if self.previous is None:
            return np.zeros((0, robot.n_dof)), np.zeros(0)
        prev = self.previous[cols]
        room = np.maximum(self.fraction * rate_bounds(layout, self.settings, dt)[cols], np.abs(prev)) + SLACK
        g = np.zeros((2 * len(cols), robot.n_dof))
        g[np.arange(len(cols)), cols] = 1.0
        g[len(cols) + np.arange(len(cols)), cols] = -1.0
        return g, np.concatenate([prev + room, room - prev])
