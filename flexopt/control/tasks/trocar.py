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

The slip of the port point along the body is bounded by a limit of its own
(:class:`flexopt.control.limits.slip.TrocarSlipLimit`), in force with these rows while they are hard.
"""
from __future__ import annotations

from ..protocol import Task


class TrocarTask(Task):
    """Keep the body at the port on the trocar point (2 rows, m)."""

    name = "trocar"
    compiled = True
    #: The QP takes the rows scaled to unit norm: near the base of module 1 the port point barely
    #: moves (rows of 1e-7 m/rad), and a solver's tolerance on such a row is no tolerance at all.
    unit_rows = True

    def present(self, state) -> bool:
        """Whether the rows apply: a soft body crosses the port (on an arm: always)."""
        return state.crossing

    def qp_rows(self, ctx):
        rot, moving, port = ctx.port_point()
        normals = rot[:, :2]
        return normals.T @ moving, -normals.T @ port
