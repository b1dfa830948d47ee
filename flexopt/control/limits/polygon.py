"""Round limits as inscribed polygons: the carrier tilt |(pivot_x, pivot_y)| <= pivot and each
module's bending |(theta_x, theta_y)| <= max_bending (rad).

A regular polygon inscribed in the circle (conservative: inside the polygon is inside the circle),
turned so that one vertex lies in the direction of the current value: then the current value is
always admissible (the polygon holds the segment from the centre to each vertex), even on the
circle. Rows: n' (x + dx) <= radius cos(pi / sides) for each side's normal n, clipped at 0 (a
point on the circle sits on the vertex up to rounding). These rows, not the first-order rows of
the circle's g, are the limits' QP rows (their ``qp_rows``).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..protocol import Limit


def _polygon(ctx, index: tuple[int, int], radius, sides: int) -> tuple[list, list]:
    q, ix, iy = ctx.q, int(index[0]), int(index[1])
    phase = ca.atan2(q[iy], q[ix])
    rows, rhs = [], []
    for a in 2 * np.pi * np.arange(sides) / sides + np.pi / sides:
        nx, ny = ca.cos(phase + a), ca.sin(phase + a)
        row = ca.SX.zeros(1, ctx.n_dof)
        row[ix], row[iy] = nx, ny
        rows.append(row)
        rhs.append(ca.fmax(radius * np.cos(np.pi / sides) - nx * q[ix] - ny * q[iy], 0))
    return rows, rhs


def _radius(q, index) -> object:
    """|(q_i, q_j)| for numbers or CasADi symbols."""
    x, y = q[int(index[0])], q[int(index[1])]
    return (x * x + y * y) ** 0.5


class TiltLimit(Limit):
    """The carrier tilt about the port stays within the robot's ``pivot`` (rad). No rows on an
    arm: its joints tilt the shaft, within their own limits (the step bounds)."""

    name = "tilt"
    compiled = True

    def __init__(self, sides: int):
        self.sides = sides

    def constraint(self, robot, q):
        """|(pivot_x, pivot_y)| - max_pivot (rad; none on an arm)."""
        return [_radius(q, robot.layout.pivot) - robot.max_pivot] if robot.layout.pivot else []

    def qp_rows(self, ctx):
        if not ctx.layout.pivot:
            return ctx.no_rows()
        rows, rhs = _polygon(ctx, ctx.layout.pivot, ctx.param("max_pivot"), self.sides)
        return ca.vertcat(*rows), ca.vertcat(*rhs)


class BendingLimit(Limit):
    """Every module's bending angle stays within the robot's ``max_bending`` (rad)."""

    name = "bending"
    compiled = True

    def __init__(self, sides: int):
        self.sides = sides

    def constraint(self, robot, q):
        """|(theta_x, theta_y)| - max_bending of every module (rad)."""
        return [_radius(q, pair) - robot.max_bending for pair in robot.layout.bending]

    def qp_rows(self, ctx):
        rows, rhs = [], []
        for pair in ctx.layout.bending:
            g, h = _polygon(ctx, tuple(pair), ctx.param("max_bending"), self.sides)
            rows += g
            rhs += h
        return ca.vertcat(*rows), ca.vertcat(*rhs)

    def labels(self, layout, n_rows):
        return [f"bending{m + 1}" for m in range(layout.n_modules) for _ in range(self.sides)]
