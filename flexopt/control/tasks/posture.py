"""Posture tasks: module lengths toward nominal (paper §5: the middle of the elongation range)
and a small damping of the step (SI units)."""
from __future__ import annotations

import casadi as ca

from .base import Task


class ModuleLengthTask(Task):
    """dL_m ~ gain dt (L_nominal - L_m) for every module, m."""

    name = "lengths"

    def rows(self, ctx):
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

    def rows(self, ctx):
        scale = ca.SX.ones(ctx.n_dof)
        arm = set(range(ctx.layout.arm_joints.stop))
        for j in ctx.layout.angles:
            scale[int(j)] = ctx.param("arm_lever" if int(j) in arm else "length_scale")
        return ca.diag(scale), ca.SX.zeros(ctx.n_dof)
