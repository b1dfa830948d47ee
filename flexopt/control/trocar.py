"""The trocar constraint: while part of the soft body is outside, the body passes through the port.

The body point at distance 0 from the trocar (along the manipulator) is at sigma_t(q); as q moves,
the material point there changes too, so its velocity is
    d/dq P(q, sigma_t(q)) = J(sigma_t) - t (d distance / d q),
with t = dP/dsigma / (dL/dsigma) the unit tangent (the arc length per unit sigma is L_m). Only its
two components normal to the tangent are constrained: along the tangent the point slides through
the port by definition. Units: m.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robot import Robot


@dataclass
class TrocarTask:
    """Linear model of the body at the port: residual(dq) = N' (P_t + Jt dq), both rows in m."""

    sigma: float
    point: np.ndarray
    jacobian: np.ndarray  # (2, n_dof): N' Jt
    offset: np.ndarray  # (2,): N' P_t

    def residual(self, dq: np.ndarray) -> float:
        """Distance (m) of the body from the port axis after dq, to first order."""
        return float(np.linalg.norm(self.offset + self.jacobian @ dq))


def trocar_task(robot: Robot, q: np.ndarray) -> TrocarTask | None:
    """The trocar task at q, or None when no soft body crosses the port (the base is inside, so
    the rigid shaft pivots about it, or the tip has not entered yet)."""
    tip = robot.distance_from_trocar(q, float(robot.n_modules))
    if q[2] >= 0 or tip <= 0:
        return None
    sigma = float(robot.sigma_at_distance(q, 0.0))
    rot, point = robot.frame(q, sigma)
    tangent = rot[:, 2]
    jac = robot.point_jacobian(q, sigma)
    m = min(int(sigma), robot.n_modules - 1)
    u = sigma - m
    ddist = np.zeros(robot.n_dof)
    ddist[2] = 1.0
    ddist[robot.length_indices[:m]] = 1.0
    ddist[robot.length_indices[m]] = u
    moving = jac - np.outer(tangent, ddist)
    normals = rot[:, :2]  # orthonormal to the tangent
    return TrocarTask(sigma, point, normals.T @ moving, normals.T @ point)
