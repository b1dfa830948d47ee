"""The carrier arm stays outside the patient: a half-space rule on points of its links (m).

The patient lies in z > 0 of the trocar frame (the port is the origin, z points into it). The
watched points of the arm (the wrist's joint origins and the flange, :class:`flexopt.robot.arm.Arm`)
keep z <= 0: rows Jz_i dq_arm <= -z_i, with their heights z_i and height Jacobians Jz_i from
Pinocchio (the ``carrier`` input). Linear in dq like every limit; the step bounds keep each step
small enough for the linearisation (a rotation of the wrist of at most a joint's velocity times
dt). No rows on the ideal carrier.
"""
from __future__ import annotations

from ..protocol import Limit


class OutsideLimit(Limit):
    """g_i = z_i <= 0, rows z_i + Jz_i dq <= 0 for every watched point of the arm (m), from the
    step's carrier numbers (its ``qp_rows``)."""

    name = "outside"
    compiled = True

    def qp_rows(self, ctx):
        if ctx.layout.arm is None:
            return ctx.no_rows()
        return ctx.on_arm_joints(ctx.arm.Jz), -ctx.arm.z

    def labels(self, layout, n_rows):
        return [f"outside{i}" for i in range(n_rows)]
