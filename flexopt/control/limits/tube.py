"""The learned variability tube: each controlled point stays within ``tube_bound`` Mahalanobis
distances of its target (the GMR covariance at its desired distance, paper eqs. 5, 16).

g_i = m_i - tube_bound <= 0, m_i the Mahalanobis distance of the point from its target (e_i =
target - P_i). Its QP rows (``qp_rows``) are linearised at the step's learned reference:
m_i + n_i' J_i dq <= tube_bound with n_i = dm_i/dP_i = -Sigma_i^-1 e_i / m_i. A row is meaningful
near its bound only, so the QP takes the rows of the points inside the patient at >= half the
bound (``active``); each has a slack of weight ``tube_weight`` (priorities), since a tube learned
from the tip alone may be narrower than the body can follow. Dimensionless.
"""
from __future__ import annotations

import casadi as ca

from ..protocol import Limit


class TubeLimit(Limit):
    """G_i dq <= h_i per controlled point; ``active(ctx)`` flags the rows that enter the QP."""

    name = "tube"
    compiled = True

    def qp_rows(self, ctx):
        body, bound = ctx.body, ctx.param("tube_bound")
        rows, rhs = [], []
        for i in range(ctx.n_points):
            m = body.mahalanobis[i]
            rows.append((-body.white[i] / ca.fmax(m, 1e-300)).T @ ctx.J(i))
            rhs.append(bound - m)
        return ca.vertcat(*rows), ca.vertcat(*rhs)

    def active(self, ctx) -> ca.SX:
        """(N,) 1 where a point's row enters the QP, else 0 (none when tube_bound <= 0): the
        step function's output ``tube.active``, by which the QP selects the rows."""
        bound = ctx.param("tube_bound")
        return ca.vertcat(*[ca.logic_and(ca.logic_and(bound > 0, ctx.body.mahalanobis[i] >= 0.5 * bound),
                                         ctx.delta[i] > 0) for i in range(ctx.n_points)])

    def labels(self, layout, n_rows):
        return [f"tube{i}" for i in range(n_rows)]
