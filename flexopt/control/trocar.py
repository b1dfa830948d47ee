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
from ..robot.robot import StepKinematics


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


def trocar_sigma(robot: Robot, q: np.ndarray) -> float | None:
    """The body index at the port, or None when no soft body crosses it (the base is inside, so
    the rigid shaft pivots about it, or the tip has not entered yet)."""
    insertion = q[2]
    if insertion >= 0:
        return None
    # edges e_m = insertion + L_1 + ... + L_m (as Robot.sigma_at_distance), scanned for the one
    # past the port, then interpolated as np.interp does: a scalar loop, it runs every step
    done = 0.0
    before = insertion
    for m in range(robot.n_modules):
        done += q[5 + 3 * m]
        after = insertion + done
        if after > 0.0:
            return float((1.0 / (after - before)) * (0.0 - before) + m)
        if after == 0.0 and m + 1 < robot.n_modules:  # exactly at an inner module end
            return float(m + 1)
        before = after
    return None

def trocar_task(robot: Robot, q: np.ndarray, kinematics: StepKinematics | None = None
                ) -> TrocarTask | None:
    """The trocar task at q, or None when no soft body crosses the port. ``kinematics``: the
    step's kinematics at q evaluated with trocar_sigma = :func:`trocar_sigma`, if the caller has
    them (else they are computed)."""
    sigma = trocar_sigma(robot, q)
    if sigma is None:
        return None
    if kinematics is None:
        kinematics = robot.step_kinematics(q, [], sigma)
    rot, point = kinematics.trocar_rotation, kinematics.trocar_point
    tangent = rot[:, 2]
    jac = kinematics.trocar_jacobian
    m = min(int(sigma), robot.n_modules - 1)
    u = sigma - m
    ddist = np.zeros(robot.n_dof)
    ddist[2] = 1.0
    ddist[robot.length_indices[:m]] = 1.0
    ddist[robot.length_indices[m]] = u
    moving = jac - np.outer(tangent, ddist)
    normals = rot[:, :2]  # orthonormal to the tangent
    return TrocarTask(sigma, point, normals.T @ moving, normals.T @ point)
