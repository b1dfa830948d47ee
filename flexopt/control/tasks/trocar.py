"""The trocar constraint: while part of the soft body is outside, the body passes through the port.

The body point at distance 0 from the trocar (along the manipulator) is at body index sigma_t(q);
as q moves, the material point there changes too, so its velocity is
    d/dq P(q, sigma_t(q)) = J(sigma_t) - t (d distance / d q),
with t the unit tangent there (the arc length per unit sigma is L_m). Only its two components
normal to the tangent are constrained: along the tangent the point slides through the port by
definition. Rows N' (J_t - t d distance/dq) dq = -N' P_t, m (N the two normals of the frame at
sigma_t). An equality of the hard level, relaxed to a heavy penalty when infeasible
(:mod:`flexopt.control.priorities`). Absent while no soft body crosses the port
(Layout.trocar_sigma is None): then the rigid shaft pivots about it by construction. On an arm
nothing holds the shaft on the port by construction: then the same rows act on the point of the
shaft's line nearest the trocar (the kinematics give it for sigma_t < 0, with the flange's
frame): its two normal components vanish, the remote centre of motion.

The slip along the tangent. The distance along the manipulator is counted as if the body outside
ran straight from the carrier's base (Layout.distance), so a bent module outside slides the point
at distance 0 along its tangent, off the port: a slacked explored rule bent the two modules outside
a 4-module body by 0.6 and 1.5 rad and that point slid 10 mm out (benchmarks/explored-near-port),
which also shifts every distance the learned model is read at. Its tangential offset s = t' P_t
is bounded, |s + t' (J_t - t d distance/dq) dq| <= trocar_slip (:meth:`slip_rows`: two
inequalities with a slack of the trocar's weight, priorities.SLACKED; with the trocar while it is
hard, left out when it is relaxed). An equality would be degenerate: s is of second order in the
outside bending, so its row vanishes on a straight outside body and is nearly 0 near it; the
bound binds only at an offset of trocar_slip, where its row is well away from 0. An offset beyond
the bound is to be brought back within it, not only kept from growing: s is convex in the
bending, so the linearised bound lets it overshoot a little at every step (about 1 um), and a
bound that only held it there let it creep to 1 mm over 200 steps.
"""
from __future__ import annotations

import casadi as ca

from .base import Task


class TrocarTask(Task):
    """Keep the body at the port on the trocar point (2 rows, m)."""

    name = "trocar"

    def rows(self, ctx):
        rot, moving, port = _port_point(ctx)
        normals = rot[:, :2]
        return normals.T @ moving, -normals.T @ port

    def slip_rows(self, ctx) -> tuple[ca.SX, ca.SX]:
        """(G, h), 2 rows in m: the tangential offset of the port point within trocar_slip (m;
        the module docstring). Vacuous on an arm's shaft line (sigma_t < 0: its nearest point to
        the port has no tangential offset)."""
        rot, moving, port = _port_point(ctx)
        tangent = rot[:, 2]
        on_body = ctx.param("sigma_t") >= 0
        row, slip = on_body * (tangent.T @ moving), on_body * (tangent.T @ port)
        room = ctx.param("trocar_slip")
        return ca.vertcat(row, -row), ca.vertcat(room - slip, room + slip)


def _port_point(ctx) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The frame R_t at the port point, the point's velocity J_t - t d distance / dq (3, n_dof)
    and its position p_t (3,), m."""
    rot = ctx.input("R_t", 3, 3)
    moving = ctx.input("J_t", 3, ctx.n_dof) - rot[:, 2] @ ca.horzcat(*ctx.distance_row(ctx.param("sigma_t")))
    return rot, moving, ctx.input("p_t", 3)
