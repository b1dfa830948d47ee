"""What one control step needs of the kinematics at q, in one compiled call: StepKinematics
(the body points, the tip, the carrier axis and the trocar's frame with their Jacobians) and the
buffered evaluator of the compiled step function (flexopt.robot.pcc.build_step_function) that
gives it. Units: m, rad; Jacobians per unit of q.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..compiled import Buffered
from . import pcc
from .configuration import Layout


@lru_cache(maxsize=256)
def _step_function(layout: Layout, sigma: tuple[float, ...], trocar_module: int) -> ca.Function:
    return pcc.build_step_function(layout, sigma, trocar_module)


@dataclass(frozen=True)
class StepKinematics:
    """What one control step needs of the kinematics at q (see :meth:`flexopt.robot.Robot.step_kinematics`).

    P (n, 3) positions (m) and J (n, 3, n_dof) Jacobians of the requested body points; tip (3,)
    and tip_jacobian (3, n_dof); axis (3,) the unit carrier axis; trocar_rotation (3, 3),
    trocar_point (3,) and trocar_jacobian (3, n_dof) at the requested trocar body index; tangent
    (n, 3) the unit backbone tangents at the body points; tip_rotation (3, 3) the tip's frame
    (its z axis the tangent at the tip) and tip_angular_jacobian (3, n_dof) its angular
    Jacobian (rad per unit of q, world axes: the frame turns by the rotation vector W dq).
    Jacobians in m per unit of q.
    """

    P: np.ndarray
    J: np.ndarray
    tip: np.ndarray
    tip_jacobian: np.ndarray
    axis: np.ndarray
    trocar_rotation: np.ndarray
    trocar_point: np.ndarray
    trocar_jacobian: np.ndarray
    tangent: np.ndarray
    tip_rotation: np.ndarray
    tip_angular_jacobian: np.ndarray


class StepEvaluator:
    """The step function of one body-point set and trocar module, evaluated through buffers."""

    def __init__(self, layout: Layout, sigma: tuple[float, ...], trocar_module: int):
        self._fun = Buffered(_step_function(layout, sigma, trocar_module))
        self.n, self.n_dof = len(sigma), layout.n_dof

    def __call__(self, q: np.ndarray, u_t: float, *carrier: np.ndarray) -> StepKinematics:
        n, n_dof = self.n, self.n_dof
        p, jac, tip, jac_tip, axis, rot_t, p_t, jac_t, tangent, rot_tip, w_tip = self._fun(q, u_t, *carrier)
        return StepKinematics(p.reshape(n, 3).copy(), jac.reshape(n_dof, n, 3).transpose(1, 2, 0).copy(),
                              tip.copy(), jac_tip.reshape(n_dof, 3).T.copy(), axis.copy(),
                              rot_t.reshape(3, 3).T.copy(), p_t.copy(), jac_t.reshape(n_dof, 3).T.copy(),
                              tangent.reshape(n, 3).copy(), rot_tip.reshape(3, 3).T.copy(),
                              w_tip.reshape(n_dof, 3).T.copy())
