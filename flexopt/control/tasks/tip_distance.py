"""The tip-distance task: where the tip is, how far along the manipulator it should be.

The online mixture encodes xi = [L, P] jointly, so besides the paper's regression of positions on
the distance L (Algorithm 3) it also gives the reverse one, E[L | P_tip] (GMR, eqs. 13-16 with
inputs and outputs swapped: :mod:`flexopt.control.reference`): the distance from the trocar at
which the demonstrated tip passed where the tip now is. Driving the robot's own tip distance
toward it, in the null space of the tip task, makes the body slide out through the port when the
tip comes back along its path (retraction) instead of piling up inside: the body-point targets
are placed by the tip distance and cannot tell a folded body from a long path. Units: m.
"""
from __future__ import annotations

import casadi as ca

from ..protocol import Task


class TipDistanceTask(Task):
    """d L_tip ~ gain dt (E[L | P_tip] - L_tip): L_tip = insertion plus every module length."""

    name = "tip_distance"
    compiled = True

    def qp_rows(self, ctx):
        row = ca.horzcat(*ctx.distance_row(float(ctx.layout.n_modules)))
        return row, ctx.gain_dt * (ctx.learned_distance - ctx.tip_distance)
