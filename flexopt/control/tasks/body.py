"""Body tasks of paper Algorithm 3: pull the controlled points toward the learned targets, and
let them slide along their own backbone rather than sweep sideways (SI units)."""
from __future__ import annotations

import casadi as ca

from ..protocol import Task


class BodyTrackingTask(Task):
    """sqrt(w_i) J_i dq ~ sqrt(w_i) gain dt e_i for every controlled point i (eq. 11 with
    e_i = target_i - P_i, the sign that moves the point toward its target; eq. 11 as printed has
    the opposite one, :mod:`flexopt.control.targets`): the full pull toward the target outside the learned variability,
    none inside it (w_i = 1 - exp(-e' Sigma^-1 e / 2), the minimal intervention principle), m."""

    name = "body"
    compiled = True

    def qp_rows(self, ctx):
        body = ctx.body
        a, b = [], []
        for i in range(ctx.n_points):
            root = ca.sqrt(body.weight[i])
            a.append(root * ctx.J(i))
            b.append(root * ctx.gain_dt * body.error[i])
        return ca.vertcat(*a), ca.vertcat(*b)


class FollowTheLeaderTask(Task):
    """(I - t_i t_i') J_i dq ~ 0: inside its tube a body point may slide along its own backbone
    (t_i the unit tangent) but not sweep sideways, so the body retraces its path, into the
    patient as out of it, instead of folding, m."""

    name = "follow_the_leader"
    compiled = True

    def qp_rows(self, ctx):
        a = []
        for i in range(ctx.n_points):
            t = ctx.tangent[:, i]
            j_i = ctx.J(i)
            a.append(j_i - t @ (t.T @ j_i))
        return ca.vertcat(*a), ca.SX.zeros(3 * ctx.n_points)
