"""The slip of the port point along the body: bounded, while the trocar's rows hold (m).

The distance along the manipulator is counted as if the body outside ran straight from the
carrier's base (Layout.distance), so a bent module outside slides the point at distance 0 along
its tangent, off the port: a slacked explored rule bent the two modules outside a 4-module body
by 0.6 and 1.5 rad and that point slid 10 mm out (benchmarks/explored-near-port), which also
shifts every distance the learned model is read at. Its tangential offset s = t' P_t is bounded:

    g = |s| - trocar_slip <= 0,   rows  +-(s + t' (J_t - t d distance/dq) dq) <= trocar_slip,

two inequalities with a slack of the trocar's weight (priorities.SLACKED), in force with the
trocar while it is hard (priorities.WITH). An equality would be degenerate: s is of second order
in the outside bending, so its row vanishes on a straight outside body and is nearly 0 near it;
the bound binds only at an offset of trocar_slip, where its row is well away from 0. An offset
beyond the bound is to be brought back within it, not only kept from growing: s is convex in the
bending, so the linearised bound lets it overshoot a little at every step (about 1 um), and a
bound that only held it there let it creep to 1 mm over 200 steps.
"""
from __future__ import annotations

import casadi as ca

from ..protocol import Limit


class TrocarSlipLimit(Limit):
    """|t' P_t| <= trocar_slip (2 rows, m). Vacuous on an arm's shaft line (sigma_t < 0: its
    nearest point to the port has no tangential offset)."""

    name = "trocar_slip"
    compiled = True
    #: The rows can bind only where the step's first-order reach (the step bounds) takes the
    #: slide to its bound (a straight body outside has a row of 0): elsewhere the QP leaves them
    #: out, as their slack and the least-slack pass cost about 3 % of the step for nothing.
    skip_unreachable = True

    def qp_rows(self, ctx):
        rot, moving, port = ctx.port_point()
        tangent = rot[:, 2]
        on_body = ctx.param("sigma_t") >= 0
        row, slip = on_body * (tangent.T @ moving), on_body * (tangent.T @ port)
        room = ctx.param("trocar_slip")
        return ca.vertcat(row, -row), ca.vertcat(room - slip, room + slip)
