"""The remote centre of motion of a carrier arm, while the soft body crosses the port (m).

While the rigid shaft crosses the port (or nothing does), the trocar task's rows act on the
shaft's line and hold it on the trocar point, hard (:mod:`.trocar`). Once the soft body crosses
the port, the trocar rows hold the body there instead, and nothing but this task keeps the shaft
pointing at the port: the arm could tilt the shaft away and let the body bend back to the port
outside the patient. That is legal, but it breaks what the distances mean: on an arm the
insertion is the base's projection on the shaft's axis (Layout.insertion_of), the arc length from
the port only while the shaft's line passes through it. A soft task, not a hard one: at the
moment the base crosses the port the two pairs of rows coincide, and as equalities they would be
degenerate there.

Rows N' (J_v - [c - p_f]x J_w) dq ~ -N' c, with c = p_f - (p_f . z) z the point of the shaft's
line nearest the trocar, N the flange's x and y axes (the line's normals), J the flange Jacobian.
No rows on the ideal carrier (its pivot is the remote centre by construction).
"""
from __future__ import annotations

import casadi as ca

from ..protocol import Task


class RemoteCentreTask(Task):
    """The shaft's line through the trocar point (2 rows on an arm, m)."""

    name = "rcm"
    compiled = True

    def qp_rows(self, ctx):
        if ctx.layout.arm is None:
            return ctx.no_rows()
        arm = ctx.arm
        z, normals = arm.R[:, 2], arm.R[:, :2]
        nearest = arm.p - (arm.p.T @ z) * z
        moving = arm.J[:3, :] - ca.skew(nearest - arm.p) @ arm.J[3:, :]
        return ctx.on_arm_joints(normals.T @ moving), -normals.T @ nearest
