"""Bounds on every coordinate of a step: the box of q and the per-step rates (SI units).

lb <= dq <= ub with lb = max(lower - q, -rate dt), ub = min(upper - q, rate dt): module lengths
in [L0, L_max], insertion within its range, bending and tilt components within their boxes, and
no coordinate faster than its rate (pivot and bending rad/s, insertion and lengths m/s; an arm's
joints within its URDF's position limits less ``carrier.position_margin`` and at most
``carrier.velocity_margin`` of its velocity limits, as ``Robot.lower``/``upper`` and
``Arm.held_velocity`` give them: the real arm's joint controller lags its command). A
coordinate already outside its box (noise on a measured q) is brought back in one step whatever
the rate: being inside the limits comes first (the current state must stay admissible, or the
QP is infeasible). Box bounds rather than rows: solvers take them natively,
so the limit's ``qp_rows`` gives (lb, ub), a block of kind "bounds" in the QP.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..protocol import Limit


class StepBounds(Limit):
    """The box of q, g = [lower - q, q - upper] <= 0, and the rates: the bounds (lb, ub) of dq."""

    name = "bounds"
    compiled = True

    def constraint(self, robot, q):
        return np.concatenate([robot.lower - q, q - robot.upper])

    def qp_rows(self, ctx) -> tuple[ca.SX, ca.SX]:
        """(lb, ub) of dq, symbolic in a StepContext."""
        n, q = ctx.n_dof, ctx.q
        lower, upper, rate = ctx.input("lower", n), ctx.input("upper", n), ctx.input("rate", n)
        lb0, ub0 = ca.fmax(lower - q, -rate), ca.fmin(upper - q, rate)
        out_low, out_high = lb0 > 0, ub0 < 0
        lb = ca.if_else(out_low, lower - q, ca.if_else(out_high, upper - q, lb0))
        ub = ca.if_else(out_low, lower - q, ca.if_else(out_high, upper - q, ub0))
        return ca.fmin(lb, ub), ub


def rate_bounds(layout, settings, dt: float) -> np.ndarray:
    """(n_dof,) largest |dq| per step of dt seconds, from the settings' rates (an arm's joints:
    velocity_margin of its URDF's velocity limits, Arm.held_velocity)."""
    rates = np.empty(layout.n_dof)
    if layout.arm is None:
        rates[list(layout.pivot)] = settings.pivot_rate
        rates[layout.insertion] = settings.insertion_rate
    else:
        rates[layout.arm_joints] = layout.arm.held_velocity
    rates[layout.bending.ravel()] = settings.bending_rate
    rates[layout.lengths] = settings.length_rate
    return rates * dt
