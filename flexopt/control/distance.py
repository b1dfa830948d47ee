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

import numpy as np

from ..robot import Robot
from .targets import BodyTargets


def distance_task(robot: Robot, targets: BodyTargets, gain_dt: float) -> tuple[np.ndarray, float]:
    """(row (n_dof,), dL m): row . dq = d L_tip (insertion plus every module length) should make
    dL = gain dt (E[L | P_tip] - L_tip), from the targets of this step."""
    row = np.zeros(robot.n_dof)
    row[2] = 1.0
    row[robot.length_indices] = 1.0
    return row, gain_dt * (targets.learned_tip_distance - targets.tip_distance)
