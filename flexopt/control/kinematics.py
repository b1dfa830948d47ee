"""The kinematics of a control step as CasADi functions (sizes: the layout and the controlled and
safety body indices): the points, their AD Jacobians and tangents, the tip, the carrier axis, and
the frame, point and Jacobian of the body at the port (index sigma_t, an input). Outputs
row-major (context.row_major), named as :class:`~flexopt.control.context.StepContext` reads
them. Units: m, rad.
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca

from ..robot import pcc
from ..robot.configuration import Layout
from .context import row_major


@lru_cache(maxsize=64)
def _kinematics(layout: Layout, sigma: tuple[float, ...], safety: tuple[float, ...]):
    """The symbols and outputs of kinematics_function and safety_function, built once."""
    q, sigma_t = ca.SX.sym("q", layout.n_dof), ca.SX.sym("sigma_t")
    extra = pcc.carrier_input(layout)
    n = len(sigma)
    points, jac, tip, jac_tip, axis, rot_t, p_t, jac_t, tangent, rot_tip, w_tip = pcc.build_step_function(
        layout, sigma + safety, None)(q, sigma_t, *extra)
    outputs = {"P": points[:, :n], "J": row_major(jac[:3 * n, :]), "tip": tip, "J_tip": row_major(jac_tip),
               "axis": axis, "tangent": tangent[:, :n], "p_t": p_t, "R_t": row_major(rot_t),
               "J_t": row_major(jac_t), "R_tip": row_major(rot_tip), "W_tip": row_major(w_tip)}
    safe = {"P_safety": points[:, n:], "J_safety": row_major(jac[3 * n:, :])} if safety else {}
    return [q, sigma_t, *extra], ["q", "sigma_t"] + ["carrier"] * len(extra), outputs, safe


@lru_cache(maxsize=64)
def kinematics_function(layout: Layout, sigma: tuple[float, ...], safety: tuple[float, ...] = ()) -> ca.Function:
    """Points, Jacobians and tangents at the body indices sigma, the tip, the carrier axis, and at
    the body index sigma_t (an input) the frame, position and Jacobian. Outputs row-major, named
    as StepContext reads them: P (N, 3), J (3N, n_dof), tip, J_tip (3, n_dof), axis, tangent
    (N, 3), p_t, R_t (3, 3), J_t (3, n_dof), R_tip (3, 3), W_tip (3, n_dof). With ``safety``
    body indices (the point limits'), the expressions are those of one graph with the safety
    points (the module frames shared), whose own outputs are :func:`safety_function`'s: a step
    evaluates them only when a point limit is in force. On an arm the input ``carrier``
    follows, and sigma_t < 0 means the shaft's point nearest the trocar
    (pcc.build_step_function)."""
    inputs, names, outputs, _ = _kinematics(layout, sigma, safety)
    return ca.Function("flexopt_kinematics", inputs, [ca.densify(v) for v in outputs.values()], names, list(outputs))


@lru_cache(maxsize=64)
def safety_function(layout: Layout, sigma: tuple[float, ...], safety: tuple[float, ...]) -> ca.Function:
    """The safety points' P_safety (S, 3) and J_safety (3S, n_dof), row-major, at the body
    indices ``safety``: the outputs that kinematics_function(layout, sigma, safety) leaves out,
    from the same expressions (the same numbers as one function with all of them). Inputs as
    kinematics_function's (sigma_t does not enter them)."""
    inputs, names, _, safe = _kinematics(layout, sigma, safety)
    return ca.Function("flexopt_safety", inputs, [ca.densify(v) for v in safe.values()], names, list(safe))
