"""The tip-distance task: where the tip is, how far along the manipulator it should be.

The online mixture encodes xi = [L, P] jointly, so besides the paper's regression of positions on
the distance L (Algorithm 3) it also gives the reverse one, E[L | P_tip] (GMR, eqs. 13-16 with
inputs and outputs swapped): the distance from the trocar at which the demonstrated tip passed
where the tip now is. Driving the robot's own tip distance L_tip = insertion + sum L_m toward it,
in the null space of the tip task, makes the body slide out through the port when the tip comes
back along its path (retraction) instead of piling up inside: the body-point targets are placed
by L_tip and cannot tell a folded body from a long path. Units: m.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..learning import gmr
from ..robot import Robot


@dataclass
class DistanceTask:
    """Row ``row`` (n_dof,) with row . dq = d L_tip, and the displacement ``dL`` (m) it should make
    toward the learned distance ``learned`` (m, variance ``variance`` m^2)."""

    row: np.ndarray
    dL: float
    learned: float
    variance: float


def distance_task(robot: Robot, q: np.ndarray, tip: np.ndarray, priors: np.ndarray, means: np.ndarray,
                  covariances: np.ndarray, gain_dt: float) -> DistanceTask:
    """The task at q: dL = gain dt (E[L | P_tip] - L_tip)."""
    row = np.zeros(robot.n_dof)
    row[2] = 1.0
    row[robot.length_indices] = 1.0
    mu, var = gmr(priors, means, covariances, tip[None], [1, 2, 3], [0])
    learned = float(mu[0, 0])
    return DistanceTask(row, gain_dt * (learned - float(row @ q)), learned, float(var[0, 0, 0]))
