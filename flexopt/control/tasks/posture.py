"""Posture tasks: module lengths toward nominal (paper §5: the middle of the elongation range)
and a small damping of the step (SI units)."""
from __future__ import annotations

import casadi as ca

from ..protocol import Task


class ModuleLengthTask(Task):
    """dL_m ~ gain dt (L_nominal - L_m) for every module, m."""

    name = "lengths"
    compiled = True

    def qp_rows(self, ctx):
        layout = ctx.layout
        sel = ca.SX.zeros(layout.n_modules, ctx.n_dof)
        for m, col in enumerate(layout.lengths):
            sel[m, int(col)] = 1.0
        lengths = ca.vertcat(*[ctx.q[int(col)] for col in layout.lengths])
        return sel, ctx.gain_dt * (ctx.param("nominal_length") - lengths)


class DampingTask(Task):
    """D dq ~ 0 with D = L0 on angles and 1 on lengths: the step measured in metres. An arm's
    joint swings the shaft and the whole body behind it: D = ``arm_lever`` there (the shaft plus
    the body at nominal length, m), or the redundant arm (7 joints for a shaft that needs 4)
    would move through its self-motions at full speed for a negligible cost."""

    name = "damping"
    compiled = True

    def qp_rows(self, ctx):
        scale = step_scale(ctx.layout, ca.SX.ones(ctx.n_dof), ctx.param("length_scale"), lambda: ctx.param("arm_lever"))
        return ca.diag(scale), ca.SX.zeros(ctx.n_dof)


def step_scale(layout, ones, length_scale, arm_lever):
    """D (n_dof,), a step's coordinates in metres: ``ones`` (a vector of ones, numpy or CasADi)
    with ``length_scale`` (L0, m) on every angle and ``arm_lever()`` (m) on an arm's joints
    (called only on an arm); the one definition of the damping task's D, evaluated in numpy by
    the step's state (stepfunction.CompiledStep.step_scale)."""
    arm = set(range(layout.arm_joints.stop))
    lever = arm_lever() if arm else None
    for j in layout.angles:
        ones[int(j)] = lever if int(j) in arm else length_scale
    return ones


class BendingSpreadTask(Task):
    """d theta_m ~ -gain dt theta_m for every module's bending vector, weighted by
    sqrt(L0 / L_m) L0: the gradient step of the arcs' bending energy sum_m theta_m^2 / L_m (the
    integral of the squared curvature), in metres. Alone it straightens the body; under the hard
    tip task it moves bending from the module that carries a bend to the ones that do not, so that
    the shape with the least curvature everywhere is preferred."""

    name = "shape"
    compiled = True

    def qp_rows(self, ctx):
        layout = ctx.layout
        sel = ca.SX.zeros(2 * layout.n_modules, ctx.n_dof)
        rhs = []
        l0 = ctx.param("length_scale")
        for m in range(layout.n_modules):
            theta_x, theta_y, length = layout.module_coordinates(ctx.q, m)
            scale = l0 * ca.sqrt(l0 / length)
            for k, (col, value) in enumerate(zip(layout.bending[m], (theta_x, theta_y))):
                sel[2 * m + k, int(col)] = scale
                rhs.append(-ctx.gain_dt * scale * value)
        return sel, ca.vertcat(*rhs)
