"""The numbers of a whole control step as one compiled CasADi function (issue 6).

From (q, tip step, the online mixture padded to a capacity) it computes, in one call: the
kinematics of every controlled point, of the tip and of the body at the port (AD Jacobians), GMR
of the mixture over the LQR grid and at the controlled points (eqs. 13-16), the finite-horizon
LQR along the arc length (eqs. 3-8), the targets, covariance weights and displacements of
Algorithm 3, the reverse regression E[L | P_tip], and the QP's matrices: the normal equations of
the least-squares cost, the hard limits, the tube rows and the trocar rows. Python then selects
the rows that apply, calls daqp and checks the answer (:mod:`flexopt.control.qp`).

The numpy modules (targets, distance, limits, trocar, qp, the LQR of flexopt.learning) state the
same step readably; they are the reference that the tests hold this function to (1e-9), and the
path taken where this one does not apply (``infinite_horizon``, no C compiler: see
:mod:`flexopt.compiled`, which runs it in CasADi's virtual machine then).

Sizes are the function's only constants: modules M, controlled points N, mixture capacity K,
LQR grid capacity T and polygon sides. Everything else (body indices, model parameters,
settings, the grid's length and step) is an input, so one compiled library serves every robot
and setting of a size. Padding is exact: a component of prior 0 has responsibility exp(-inf) = 0,
and grid stages past the real grid have weight 0, through which the Riccati recursion passes
S = 0, v = 0 unchanged. Units: m, rad (lengths inside the LQR in units of L0, as lqr_track).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..compiled import Buffered, compile_c
from ..learning.lqr import backward_stage, dynamics
from ..robot import Robot, pcc
from ..robot.robot import StepKinematics
from .limits import StepLimits, limit_names, rate_bounds
from .settings import ControllerSettings
from .targets import GMR_REG, BodyTargets
from .trocar import TrocarTask

#: Order of the scalar parameters in the input ``params``.
PARAMS = ("gain_dt", "nominal_length", "radius", "length_scale", "R", "lateral_weight",
          "length_weight", "distance_weight", "damping", "tube_bound", "max_pivot", "max_bending",
          "gmr_reg")
_SYM6 = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _inv3(m: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(inverse, determinant) of a symmetric 3 x 3 matrix, by its adjugate."""
    a, b, c, d, e, f = (m[i, j] for i, j in _SYM6)
    cof = [d * f - e * e, c * e - b * f, b * e - c * d, a * f - c * c, b * c - a * e, a * d - b * b]
    det = a * cof[0] + b * cof[1] + c * cof[2]
    return ca.blockcat([[cof[0], cof[1], cof[2]], [cof[1], cof[3], cof[4]],
                        [cof[2], cof[4], cof[5]]]) / det, det


def _components(k: int) -> ca.Function:
    """Per-component GMR quantities of a mixture over xi = [L, P] with input L (GMRModel)."""
    priors, means, covs = ca.SX.sym("priors", 1, k), ca.SX.sym("means", 4, k), ca.SX.sym("covs", 16, k)
    s_in = covs[0, :]
    log_w = ca.log(priors / ca.sum2(priors)) - 0.5 * (ca.log(s_in) + np.log(2 * np.pi))
    regression = covs[1:4, :] / ca.repmat(s_in, 3, 1)          # Sigma^OI (Sigma^I)^-1
    cond = []
    for i, j in _SYM6:                                          # Sigma^O - Sigma^OI Sigma^IO / Sigma^I
        cond.append(covs[4 * (i + 1) + j + 1, :] - covs[i + 1, :] * covs[j + 1, :] / s_in)
    return ca.Function("gmr_components", [priors, means, covs],
                       [log_w, means[0, :], 1.0 / ca.sqrt(s_in), regression, means[1:4, :],
                        ca.vertcat(*cond)])


def _query(k: int) -> ca.Function:
    """GMR at one input x (eqs. 14-16): mean (3,), covariance (3, 3) including reg I, and its
    inverse; responsibilities by log-sum-exp."""
    x, reg = ca.SX.sym("x"), ca.SX.sym("reg")
    log_w, mu_in, whiten = ca.SX.sym("log_w", 1, k), ca.SX.sym("mu_in", 1, k), ca.SX.sym("whiten", 1, k)
    regression, mu_out, cond = ca.SX.sym("regression", 3, k), ca.SX.sym("mu_out", 3, k), ca.SX.sym("cond", 6, k)
    diff = x - mu_in
    z = whiten * diff
    lw = log_w - 0.5 * z * z
    h = ca.exp(lw - ca.mmax(lw))
    h = h / ca.sum2(h)
    mu_k = mu_out + regression * ca.repmat(diff, 3, 1)
    mu = mu_k @ h.T
    dm = mu_k - ca.repmat(mu, 1, k)
    c6 = cond @ h.T
    entries = {ij: c6[n] + ca.sum2(h * dm[ij[0], :] * dm[ij[1], :]) for n, ij in enumerate(_SYM6)}
    sig = ca.SX(3, 3)
    for (i, j), val in entries.items():
        sig[i, j] = val
        sig[j, i] = val
    sig = sig + reg * ca.SX.eye(3)
    return ca.Function("gmr_query", [x, log_w, mu_in, whiten, regression, mu_out, cond, reg],
                       [mu, ca.vec(sig), ca.vec(_inv3(sig)[0])])


def _learned_distance(k: int) -> ca.Function:
    """E[L | P = tip] (flexopt.control.distance.learned_distance), one query."""
    tip, priors = ca.SX.sym("tip", 3), ca.SX.sym("priors", 1, k)
    means, covs = ca.SX.sym("means", 4, k), ca.SX.sym("covs", 16, k)
    log_w, value = [], []
    for c in range(k):
        cov = ca.reshape(covs[:, c], 4, 4)
        inv, det = _inv3(cov[1:, 1:])
        diff = tip - means[1:, c]
        white = inv @ diff
        log_w.append(ca.log(priors[c]) - 0.5 * (ca.log(det) + ca.dot(diff, white)))
        value.append(means[0, c] + ca.dot(cov[0, 1:].T, white))
    log_w = ca.vertcat(*log_w)
    h = ca.exp(log_w - ca.mmax(log_w))
    return ca.Function("learned_distance", [tip, priors, means, covs],
                       [ca.dot(h, ca.vertcat(*value)) / ca.sum1(h)])


def _kinematics(m: int, n: int) -> ca.Function:
    """Points, Jacobians, tangents at N body indices given as inputs, the tip, the carrier axis and
    the trocar rows at body index sigma_t (TrocarTask: N' (J_t - t dL/dq) and N' p_t)."""
    n_dof = 3 + 3 * m
    q, sigma, sigma_t = ca.SX.sym("q", n_dof), ca.SX.sym("sigma", n), ca.SX.sym("sigma_t")
    frames = [pcc.frame_expr(q, sigma[i], m) for i in range(n)]
    rot_t, p_t = pcc.frame_expr(q, sigma_t, m)
    ends = pcc.module_ends(q, m)
    tip, axis = ends[m][1], ends[0][0][:, 2]
    points = ca.horzcat(*[f[1] for f in frames])
    jac = ca.jacobian(ca.vertcat(ca.vec(points), tip, p_t), q)
    n3 = 3 * n
    # d(distance of sigma_t)/dq: the insertion, every whole module before it, the fraction of its own
    ddist = ca.SX.zeros(1, n_dof)
    ddist[2] = 1.0
    for j in range(m):
        ddist[5 + 3 * j] = ca.fmin(ca.fmax(sigma_t - j, 0), 1)
    moving = jac[n3 + 3:, :] - rot_t[:, 2] @ ddist
    normals = rot_t[:, :2]
    return ca.Function("kinematics", [q, sigma, sigma_t],
                       [points, jac[:n3, :], tip, jac[n3:n3 + 3, :], axis,
                        ca.horzcat(*[f[0][:, 2] for f in frames]), p_t, normals.T @ moving,
                        normals.T @ p_t, rot_t, jac[n3 + 3:, :]])


def _lqr(t: int) -> ca.Function:
    """The finite-horizon LQR of lqr_track over T grid points (dimensionless, D = 3): backward
    recursion and rollout as loops over one stage each (compact code, fast to compile)."""
    d = 3
    s_mat, v, q, q_mu = ca.SX.sym("S", 2 * d, 2 * d), ca.SX.sym("v", 2 * d), ca.SX.sym("Q", d, d), ca.SX.sym("Qmu", d)
    h, r = ca.SX.sym("h"), ca.SX.sym("R")
    a, b = dynamics(h, d)
    gain, ff, s_new, v_new = backward_stage(s_mat, v, a, b, r * h * ca.SX.eye(d), q, q_mu)
    back = ca.Function("lqr_backward", [s_mat, v, q, q_mu, h, r], [s_new, v_new, gain, ff])
    x, g, kv = ca.SX.sym("x", 2 * d), ca.SX.sym("K", d, 2 * d), ca.SX.sym("kv", d)
    u = kv - g @ x
    fwd = ca.Function("lqr_forward", [x, g, kv, h], [a @ x + b @ u, u])

    qw, qmu, hh, rr = ca.MX.sym("Q", d, d * t), ca.MX.sym("Qmu", d, t), ca.MX.sym("h"), ca.MX.sym("R")
    x0 = ca.MX.sym("x0", 2 * d)
    q_last = qw[:, d * (t - 1):]
    s0 = ca.blockcat([[q_last, ca.MX(d, d)], [ca.MX(d, d), ca.MX(d, d)]])
    v0 = ca.vertcat(qmu[:, t - 1], ca.MX(d, 1))
    rev = list(range(t - 2, -1, -1))
    q_rev = ca.horzcat(*[qw[:, d * k:d * (k + 1)] for k in rev])
    ones = ca.MX.ones(1, t - 1)
    _, _, gains, ffs = back.mapaccum("lqr_backward_loop", t - 1, [0, 1], [0, 1])(
        s0, v0, q_rev, qmu[:, rev], hh * ones, rr * ones)
    gains = ca.horzcat(*[gains[:, 2 * d * i:2 * d * (i + 1)] for i in range(t - 2, -1, -1)])
    ffs = ffs[:, list(range(t - 2, -1, -1))]
    xs, us = fwd.mapaccum("lqr_forward_loop", t - 1, [0], [0])(x0, gains, ffs, hh * ones)
    return ca.Function("lqr", [qw, qmu, hh, rr, x0], [ca.horzcat(x0, xs), us])


def _targets_and_qp(m: int, n: int, t: int, sides: int) -> ca.Function:
    """Algorithm 3's targets, weights and displacements at the controlled points, then the QP's
    matrices (targets.body_targets, qp.least_squares_rows, distance.distance_task,
    limits.step_limits and qp.tube_rows in numpy)."""
    n_dof = 3 + 3 * m
    sym = ca.SX.sym
    q, P, J = sym("q", n_dof), sym("P", 3, n), sym("J", 3 * n, n_dof)
    tangent, axis, delta, tip_distance = sym("tangent", 3, n), sym("axis", 3), sym("delta", n), sym("L_tip")
    mu_b, sig_b, prec_b = sym("mu_b", 3, n), sym("sig_b", 9, n), sym("prec_b", 9, n)
    xs, us, n_grid, ds, learned = sym("xs", 6, t), sym("us", 3, t), sym("n_grid"), sym("ds"), sym("learned")
    params, lower, upper, rate = sym("params", len(PARAMS)), sym("lower", n_dof), sym("upper", n_dof), sym("rate", n_dof)
    p = {name: params[i] for i, name in enumerate(PARAMS)}
    g_dt, r = p["gain_dt"], p["radius"]

    # the LQR curve at each point's distance (LQRResult.at: clamped, exact quadratic between samples)
    s_q = ca.fmin(ca.fmax(delta, 0), (n_grid - 1) * ds)
    k_q = ca.fmin(ca.floor(s_q / ds), n_grid - 1)
    rows, rhs, tube_rows, tube_rhs = [], [], [], []
    targets, covs, errors, mahas, weights, disps = [], [], [], [], [], []
    for i in range(n):
        tt = s_q[i] - k_q[i] * ds
        on_curve = sum(ca.if_else(k_q[i] == k, xs[:3, k] + xs[3:, k] * tt + 0.5 * us[:, k] * tt * tt, 0)
                       for k in range(t))
        inside = delta[i] > 0
        target = ca.if_else(inside, on_curve, delta[i] * axis)
        cov = ca.if_else(inside, sig_b[:, i], ca.vec(r * r * ca.SX.eye(3)))
        prec = ca.reshape(ca.if_else(inside, prec_b[:, i], ca.vec(ca.SX.eye(3) / (r * r))), 3, 3)
        e = target - P[:, i]
        white = prec @ e
        maha = ca.sqrt(ca.dot(e, white))
        w = 1 - ca.exp(-0.5 * maha * maha)
        j_i = J[3 * i:3 * i + 3, :]
        rows += [ca.sqrt(w) * j_i]
        rhs += [ca.sqrt(w) * g_dt * e]
        tube_rows.append((-white / ca.fmax(maha, 1e-300)).T @ j_i)
        tube_rhs.append(p["tube_bound"] - maha)
        targets.append(target), covs.append(cov), errors.append(e), mahas.append(maha), weights.append(w)
        disps.append(g_dt * w * e)
    for i in range(n):  # follow the leader
        ti = tangent[:, i]
        rows.append(ca.sqrt(p["lateral_weight"]) * (ca.SX.eye(3) - ti @ ti.T) @ J[3 * i:3 * i + 3, :])
        rhs.append(ca.SX.zeros(3))
    lengths = [5 + 3 * j for j in range(m)]
    sel = ca.SX.zeros(m, n_dof)
    for j, col in enumerate(lengths):
        sel[j, col] = 1.0
    rows.append(ca.sqrt(p["length_weight"]) * sel)
    rhs.append(ca.sqrt(p["length_weight"]) * g_dt * (p["nominal_length"] - q[lengths]))
    scale = ca.SX.ones(n_dof)
    for j in [0, 1] + [3 + 3 * j for j in range(m)] + [4 + 3 * j for j in range(m)]:
        scale[j] = p["length_scale"]
    rows.append(ca.sqrt(p["damping"]) * ca.diag(scale))
    rhs.append(ca.SX.zeros(n_dof))
    dist_row = ca.SX.zeros(1, n_dof)
    for col in [2] + lengths:
        dist_row[col] = 1.0
    rows.append(ca.sqrt(p["distance_weight"]) * dist_row)
    rhs.append(ca.sqrt(p["distance_weight"]) * g_dt * (learned - tip_distance))
    a_ls, b_ls = ca.vertcat(*rows), ca.vertcat(*rhs)

    # box and rate bounds, then the inscribed polygons of the tilt and bending circles
    lb0, ub0 = ca.fmax(lower - q, -rate), ca.fmin(upper - q, rate)
    out_low, out_high = lb0 > 0, ub0 < 0
    lb1 = ca.if_else(out_low, lower - q, ca.if_else(out_high, upper - q, lb0))
    ub1 = ca.if_else(out_low, lower - q, ca.if_else(out_high, upper - q, ub0))
    g_rows, g_rhs = [], []
    angles = 2 * np.pi * np.arange(sides) / sides + np.pi / sides
    for (ix, iy), radius in [((0, 1), p["max_pivot"])] + [((3 + 3 * j, 4 + 3 * j), p["max_bending"])
                                                         for j in range(m)]:
        phase = ca.atan2(q[iy], q[ix])
        for a in angles:
            nx, ny = ca.cos(phase + a), ca.sin(phase + a)
            row = ca.SX.zeros(1, n_dof)
            row[ix], row[iy] = nx, ny
            g_rows.append(row)
            g_rhs.append(ca.fmax(radius * np.cos(np.pi / sides) - nx * q[ix] - ny * q[iy], 0))
    return ca.Function("targets_and_qp",
                       [q, P, J, tangent, axis, delta, tip_distance, mu_b, sig_b, prec_b, xs,
                        us, n_grid, ds, learned, params, lower, upper, rate],
                       [ca.horzcat(*targets), ca.horzcat(*covs), ca.horzcat(*errors), ca.vertcat(*mahas),
                        ca.vertcat(*weights), ca.horzcat(*disps), a_ls.T, b_ls, a_ls.T @ a_ls, a_ls.T @ b_ls,
                        ca.fmin(lb1, ub1), ub1, ca.vertcat(*g_rows).T, ca.vertcat(*g_rhs),
                        ca.vertcat(*tube_rows).T, ca.vertcat(*tube_rhs)])


#: Outputs of the step function, in order (numpy layouts after CompiledStep's reshapes).
OUTPUTS = ("P", "J", "tip", "J_tip", "axis", "tangent", "trocar_point", "trocar_rows", "trocar_offset",
           "delta", "curve", "gmr_mean", "target", "covariance", "error", "mahalanobis", "weight", "V",
           "A_ls", "b_ls", "AtA", "Atb", "lb", "ub", "G", "h", "tube_G", "tube_h", "learned_distance",
           "trocar_rotation", "trocar_jacobian")


@lru_cache(maxsize=64)
def step_function(m: int, n: int, k: int, t: int, sides: int) -> ca.Function:
    """The step function for M modules, N controlled points, mixture capacity K, grid capacity T
    and polygons of ``sides`` sides (uncompiled; see :func:`compiled_step_function`).

    Inputs: q (n_dof,), sigma (N,), sigma_t (1,) body index at the port
    (any valid index when no body crosses it), priors (K,), means (4, K), covs (16, K) (each
    component's covariance, flat), grid (2,) = [number of grid points n <= T, step ds (m)],
    params (len(PARAMS),), lower, upper, rate (n_dof,) the box and the largest step of q.
    Outputs: see :data:`OUTPUTS` (numpy layouts after :class:`CompiledStep` reshapes them).
    """
    n_dof = 3 + 3 * m
    q = ca.MX.sym("q", n_dof)
    sigma, sigma_t = ca.MX.sym("sigma", n), ca.MX.sym("sigma_t")
    priors, means, covs = ca.MX.sym("priors", 1, k), ca.MX.sym("means", 4, k), ca.MX.sym("covs", 16, k)
    grid, params = ca.MX.sym("grid", 2), ca.MX.sym("params", len(PARAMS))
    lower, upper, rate = ca.MX.sym("lower", n_dof), ca.MX.sym("upper", n_dof), ca.MX.sym("rate", n_dof)
    p = {name: params[i] for i, name in enumerate(PARAMS)}
    ell = p["length_scale"]

    P, J, tip, J_tip, axis, tangent, p_t, J_t, off_t, rot_t, jac_t = _kinematics(m, n)(q, sigma, sigma_t)
    tip_distance = q[2] + sum(q[5 + 3 * j] for j in range(m))
    delta = tip_distance - p["nominal_length"] * (m - sigma)
    n_grid, ds = grid[0], grid[1]
    comp = _components(k)(priors, means, covs)
    queries = ca.horzcat(ds * ca.DM(np.arange(t)).T, delta.T)
    mu, sig, prec = _query(k).map(t + n, [False] + [True] * 7, [False] * 3, {})(queries, *comp, p["gmr_reg"])
    h = ds / ell
    q_w = ca.horzcat(*[ca.reshape(prec[:, i], 3, 3) * (i < n_grid) for i in range(t)]) * (ell ** 2 * h)
    q_mu = ca.horzcat(*[q_w[:, 3 * i:3 * i + 3] @ mu[:, i] for i in range(t)]) / ell
    xs, us = _lqr(t)(q_w, q_mu, h, p["R"], ca.vertcat(ca.MX(3, 1), axis))
    learned = _learned_distance(k)(tip, priors, means, covs)
    outs = _targets_and_qp(m, n, t, sides)(
        q, P, J, tangent, axis, delta, tip_distance, mu[:, t:],
        sig[:, t:], prec[:, t:], xs * ca.vertcat(ell * ca.DM.ones(3, 1), ca.DM.ones(3, 1)),
        ca.horzcat(us / ell, ca.MX(3, 1)), n_grid, ds, learned,
        params, lower, upper, rate)
    names_in = ["q", "sigma", "sigma_t", "priors", "means", "covs", "grid", "params",
                "lower", "upper", "rate"]
    return ca.Function("flexopt_step", [q, sigma, sigma_t, priors, means, covs, grid, params,
                                        lower, upper, rate],
                       [P, J.T, tip, J_tip.T, axis, tangent, p_t, J_t.T, off_t, delta, xs[:3, :] * ell,
                        mu[:, :t], *outs, learned, rot_t.T, jac_t.T], names_in, list(OUTPUTS))


@lru_cache(maxsize=64)
def compiled_step_function(m: int, n: int, k: int, t: int, sides: int) -> ca.Function:
    """:func:`step_function` as compiled C (cached on disk; see :func:`flexopt.compiled.compile_c`)."""
    return compile_c(step_function(m, n, k, t, sides))


def capacities(n_components: int, n_grid: int) -> tuple[int, int]:
    """The padded sizes (K, T) that serve K components and a grid of T points: powers of two from
    8 for the mixture, multiples of 16 for the grid (few sizes to compile, at most 2x the work)."""
    return max(8, 1 << (n_components - 1).bit_length()), 16 * -(-n_grid // 16)


@dataclass
class StepNumbers:
    """Everything one evaluation gives, in numpy layouts (copies): the kinematics and targets as
    the numpy path's dataclasses, the trocar task (None when no body crosses the port), the step
    limits, the least-squares cost (rows A, b in m and their normal equations A'A, A'b) and the
    tube rows of every controlled point (tube_G dq <= tube_h, before the slack)."""

    kinematics: StepKinematics
    targets: BodyTargets
    trocar: TrocarTask | None
    limits: StepLimits
    rows: tuple[np.ndarray, np.ndarray]
    normal: tuple[np.ndarray, np.ndarray]
    tube: tuple[np.ndarray, np.ndarray]


class CompiledStep:
    """The step function of one controller (robot, settings, controlled points), with the mixture
    padded to the current capacity. Not thread-safe (buffers): one per controller."""

    def __init__(self, robot: Robot, settings: ControllerSettings, sigma: np.ndarray,
                 nominal_length: float):
        self.robot, self.settings = robot, settings
        self.sigma = np.asarray(sigma, float)
        self.nominal_length = nominal_length
        self.ds = settings.ds or robot.rest_length / 5
        values = dict(gain_dt=0.0, nominal_length=nominal_length, radius=robot.radius,
                      length_scale=robot.rest_length, R=settings.R, lateral_weight=settings.lateral_weight,
                      length_weight=settings.length_weight, distance_weight=settings.distance_weight,
                      damping=settings.damping, tube_bound=settings.tube_bound,
                      max_pivot=robot.max_pivot, max_bending=robot.max_bending, gmr_reg=GMR_REG)
        self._params = np.array([values[name] for name in PARAMS])
        self._names = limit_names(robot, settings.polygon_sides)
        self._evaluators: dict[tuple[int, int], Buffered] = {}

    def _evaluator(self, k: int, t: int) -> Buffered:
        if (k, t) not in self._evaluators:
            fun = compiled_step_function(self.robot.n_modules, len(self.sigma), k, t,
                                         self.settings.polygon_sides)
            self._evaluators[(k, t)] = Buffered(fun)
        return self._evaluators[(k, t)]

    def __call__(self, q: np.ndarray, dt: float, sigma_t: float | None, priors: np.ndarray,
                 means: np.ndarray, covariances: np.ndarray, reverse: bool) -> StepNumbers:
        """The numbers of the step at q (rad, m) over dt (s), with the body at the port at index
        sigma_t (None: no body crosses it) and the mixture (priors, means (K, 4), covariances
        (K, 4, 4)) of a valid model; ``reverse``: fill the targets' learned_tip_distance."""
        robot, s = self.robot, self.settings
        m, n = robot.n_modules, len(self.sigma)
        tip_distance = float(q[2] + q[robot.length_indices].sum())
        delta = tip_distance - self.nominal_length * (m - self.sigma)
        active = tip_distance > 0 and bool(np.any(delta > 0))
        n_grid = max(2, int(np.ceil(tip_distance / self.ds)) + 1) if active else 2
        ds = tip_distance / (n_grid - 1) if active else self.ds
        k_count = len(priors)
        k_cap, t_cap = capacities(k_count, n_grid)
        fun = self._evaluator(k_cap, t_cap)
        args = fun.args
        args[0][:] = q
        args[1][:] = self.sigma
        args[2][0] = 0.0 if sigma_t is None else sigma_t
        args[3][:k_count] = priors
        args[3][k_count:] = 0.0
        args[4].reshape(k_cap, 4)[:k_count] = means
        covs = args[5].reshape(k_cap, 16)
        covs[:k_count] = covariances.reshape(k_count, 16)
        covs[k_count:] = np.eye(4).ravel()
        args[6][:] = (n_grid, ds)
        self._params[0] = min(s.gain * dt, 1.0)
        args[7][:] = self._params
        args[8][:] = robot.lower
        args[9][:] = robot.upper
        args[10][:] = rate_bounds(robot, s, dt)
        fun._eval()
        o = dict(zip(OUTPUTS, fun.out))
        n_dof = robot.n_dof
        P = o["P"].reshape(n, 3).copy()
        J = o["J"].reshape(n, 3, n_dof).copy()
        tangent = o["tangent"].reshape(n, 3).copy()
        kin = StepKinematics(P, J, o["tip"].copy(), o["J_tip"].reshape(3, n_dof).copy(), o["axis"].copy(),
                             o["trocar_rotation"].reshape(3, 3).copy(), o["trocar_point"].copy(),
                             o["trocar_jacobian"].reshape(3, n_dof).copy(), tangent)
        if active:
            curve_s = np.linspace(0.0, tip_distance, n_grid)
            curve = o["curve"].reshape(t_cap, 3)[:n_grid].copy()
            mean_path = o["gmr_mean"].reshape(t_cap, 3)[:n_grid].copy()
        else:
            curve_s, curve, mean_path = np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3))
        targets = BodyTargets(self.sigma, o["delta"].copy(), P, J, o["target"].reshape(n, 3).copy(),
                              o["covariance"].reshape(n, 3, 3).copy(), o["error"].reshape(n, 3).copy(),
                              o["mahalanobis"].copy(), o["weight"].copy(), o["V"].reshape(n, 3).copy(),
                              curve_s, curve, mean_path, tangent, tip_distance,
                              float(o["learned_distance"][0]) if reverse else None)
        trocar = None
        if sigma_t is not None:
            trocar = TrocarTask(sigma_t, kin.trocar_point, o["trocar_rows"].reshape(2, n_dof).copy(),
                                o["trocar_offset"].copy())
        limits = StepLimits(o["lb"].copy(), o["ub"].copy(), o["G"].reshape(-1, n_dof).copy(),
                            o["h"].copy(), self._names)
        rows = (o["A_ls"].reshape(-1, n_dof).copy(), o["b_ls"].copy())
        normal = (o["AtA"].reshape(n_dof, n_dof).copy(), o["Atb"].copy())
        tube = (o["tube_G"].reshape(n, n_dof).copy(), o["tube_h"].copy())
        return StepNumbers(kin, targets, trocar, limits, rows, normal, tube)
