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

from typing import TYPE_CHECKING

import numpy as np

from ..robot import Robot

if TYPE_CHECKING:  # targets uses learned_distance: import the type only
    from .targets import BodyTargets


def learned_distance(priors: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                     tip: np.ndarray) -> float:
    """E[L | P = tip] (m) of a mixture over xi = [L, P] (eqs. 14-16 with the position as input).

    The same numbers as ``flexopt.gmr(priors, means, covariances, tip[None], [1, 2, 3], [0])``,
    written out for one query and 3 x 3 input blocks (inverse by the adjugate, log-sum-exp
    responsibilities): it runs every control step, and the general batched path costs ~150 us
    of numpy call overheads for this single point. The mixture must be valid (an OnlineGMM's).
    """
    s = covariances[:, 1:, 1:]
    a, b, c = s[:, 0, 0], s[:, 0, 1], s[:, 0, 2]
    d, e, f = s[:, 1, 1], s[:, 1, 2], s[:, 2, 2]
    cof = np.stack([d * f - e * e, c * e - b * f, b * e - c * d,
                    a * f - c * c, b * c - a * e, a * d - b * b], axis=1)
    det = a * cof[:, 0] + b * cof[:, 1] + c * cof[:, 2]
    inv = cof[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3) / det[:, None, None]
    diff = tip[None, :] - means[:, 1:]
    white = np.einsum("kij,kj->ki", inv, diff)
    with np.errstate(divide="ignore"):
        log_w = np.log(priors) - 0.5 * (np.log(det) + np.einsum("ki,ki->k", diff, white))
    h = np.exp(log_w - log_w.max())
    h /= h.sum()
    return float(h @ (means[:, 0] + np.einsum("ki,ki->k", covariances[:, 0, 1:], white)))


def distance_task(robot: Robot, targets: BodyTargets, gain_dt: float) -> tuple[np.ndarray, float]:
    """(row (n_dof,), dL m): row . dq = d L_tip (insertion plus every module length) should make
    dL = gain dt (E[L | P_tip] - L_tip), from the targets of this step."""
    row = np.zeros(robot.n_dof)
    row[2] = 1.0
    row[robot.length_indices] = 1.0
    return row, gain_dt * (targets.learned_tip_distance - targets.tip_distance)
