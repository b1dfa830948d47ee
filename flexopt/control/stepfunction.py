"""The numbers of a whole control step as compiled CasADi functions (issue 6).

From (q, the online mixture padded to a capacity) three compiled calls compute: the kinematics
of every controlled point, of the tip and of the body at the port (AD Jacobians); GMR of the
mixture over the LQR grid and at the controlled points (eqs. 13-16), the finite-horizon LQR along
the arc length (eqs. 3-8) and the reverse regression E[L | P_tip]; then the targets, covariance
weights and displacements of Algorithm 3 and the QP's matrices: the least-squares rows, the hard
limits, the tube rows and the trocar rows. Python selects the rows that apply, calls daqp and
checks the answer (:mod:`flexopt.control.qp`). Three functions rather than one because each
depends on fewer sizes: the kinematics and the QP rows on the robot's (M, N), the model on the
capacities (K, T), so a growing mixture recompiles only the small middle one.

The numpy modules (targets, distance, limits, trocar, qp, the LQR of flexopt.learning) state the
same step readably; they are the reference that the tests hold this function to (1e-9), and the
path taken where this one does not apply (``infinite_horizon``, no C compiler: see
:mod:`flexopt.compiled`, which runs it in CasADi's virtual machine then).

Sizes are the functions' only constants: modules M, controlled points N, mixture capacity K,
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
from .timing import StepTimer
from .trocar import TrocarTask

#: Order of the scalar parameters in the input ``params`` of the targets-and-QP function.
PARAMS = ("gain_dt", "nominal_length", "radius", "length_scale", "lateral_weight", "length_weight",
          "distance_weight", "damping", "tube_bound", "max_pivot", "max_bending")
_SYM6 = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _inv3(m: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(inverse, determinant) of a symmetric 3 x 3 matrix, by its adjugate."""
    a, b, c, d, e, f = (m[i, j] for i, j in _SYM6)
    cof = [d * f - e * e, c * e - b * f, b * e - c * d, a * f - c * c, b * c - a * e, a * d - b * b]
    det = a * cof[0] + b * cof[1] + c * cof[2]
    return ca.blockcat([[cof[0], cof[1], cof[2]], [cof[1], cof[3], cof[4]],
                        [cof[2], cof[4], cof[5]]]) / det, det


def _component() -> ca.Function:
    """One component's GMR quantities for the input L (GMRModel.from_trusted): log weight, mean
    and whitening of L, regression Sigma^OI (Sigma^I)^-1, mean and conditional covariance of P
    (its 6 entries); and for E[L | P = tip] the log weight and value of the component conditioned
    on the position (flexopt.control.distance.learned_distance)."""
    prior, mean, flat, tip = ca.SX.sym("prior"), ca.SX.sym("mean", 4), ca.SX.sym("cov", 16), ca.SX.sym("tip", 3)
    cov = ca.reshape(flat, 4, 4)
    s_in = cov[0, 0]
    log_w = ca.log(prior) - 0.5 * (ca.log(s_in) + np.log(2 * np.pi))
    cond = [cov[i + 1, j + 1] - cov[i + 1, 0] * cov[j + 1, 0] / s_in for i, j in _SYM6]
    inv, det = _inv3(cov[1:, 1:])
    diff = tip - mean[1:]
    white = inv @ diff
    return ca.Function("gmr_component", [prior, mean, flat, tip],
                       [log_w, mean[0], 1.0 / ca.sqrt(s_in), cov[1:, 0] / s_in, mean[1:], ca.vertcat(*cond),
                        ca.log(prior) - 0.5 * (ca.log(det) + ca.dot(diff, white)),
                        mean[0] + ca.dot(cov[1:, 0], white)])


def _query(k: int) -> ca.Function:
    """GMR at one input x (eqs. 14-16) from the K components' quantities: mean (3,), covariance
    (3, 3) including reg I, and its inverse; responsibilities by log-sum-exp."""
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
    sig = ca.SX(3, 3)
    for n, (i, j) in enumerate(_SYM6):
        sig[i, j] = sig[j, i] = c6[n] + ca.sum2(h * dm[i, :] * dm[j, :])
    sig = sig + reg * ca.SX.eye(3)
    return ca.Function("gmr_query", [x, log_w, mu_in, whiten, regression, mu_out, cond, reg],
                       [mu, ca.vec(sig), ca.vec(_inv3(sig)[0])])


@lru_cache(maxsize=64)
def model_function(k: int, t: int, n: int) -> ca.Function:
    """GMR, LQR and E[L | P_tip] for mixture capacity K, grid capacity T and N controlled points.

    Inputs: priors (1, K), means (4, K), covs (16, K) (each component's covariance, flat), grid
    (2,) = [number of grid points n <= T, step ds (m)], delta (N,) the points' distances (m),
    axis (3,) the carrier axis, tip (3,) m, params (3,) = [GMR reg (m^2), length scale L0 (m), R].
    Outputs: see MODEL_OUTPUTS.
    """
    priors, means, covs = ca.MX.sym("priors", 1, k), ca.MX.sym("means", 4, k), ca.MX.sym("covs", 16, k)
    grid, delta, axis, tip = ca.MX.sym("grid", 2), ca.MX.sym("delta", n), ca.MX.sym("axis", 3), ca.MX.sym("tip", 3)
    params = ca.MX.sym("params", 3)
    reg, ell, r_weight = params[0], params[1], params[2]
    n_grid, ds = grid[0], grid[1]
    log_w, mu_in, whiten, regression, mu_out, cond, lw_pos, value = _component().map(
        k, [False, False, False, True], [False] * 8, {})(priors, means, covs, tip)
    log_w = log_w - ca.log(ca.sum2(priors))
    h = ca.exp(lw_pos - ca.mmax(lw_pos))
    learned = ca.dot(h, value) / ca.sum2(h)
    queries = ca.horzcat(ds * ca.DM(np.arange(t)).T, delta.T)
    mu, sig, prec = _query(k).map(t + n, [False] + [True] * 7, [False] * 3, {})(
        queries, log_w, mu_in, whiten, regression, mu_out, cond, reg)
    hh = ds / ell
    # Sigma_k^-1 ell^2 ds~ on the real grid, 0 on the padding (LQR stage weights of lqr_track)
    mask = ca.DM(np.arange(t)).T < n_grid
    q_w = ca.reshape(prec[:, :t] * ca.repmat(mask, 9, 1), 3, 3 * t) * (ell ** 2 * hh)
    q_mu = ca.horzcat(*[q_w[:, 3 * i:3 * i + 3] @ mu[:, i] for i in range(t)]) / ell
    xs, us = _lqr(t)(q_w, q_mu, hh, r_weight, ca.vertcat(ca.MX(3, 1), axis))
    xs = xs * ca.repmat(ca.vertcat(ell * ca.DM.ones(3, 1), ca.DM.ones(3, 1)), 1, t)
    us = ca.horzcat(us / ell, ca.MX(3, 1))
    on_curve = _on_curve(t, n)(xs, us, delta, n_grid, ds)
    return ca.Function("flexopt_model", [priors, means, covs, grid, delta, axis, tip, params],
                       [ca.densify(v) for v in (on_curve, sig[:, t:], prec[:, t:], learned, xs[:3, :],
                                                 mu[:, :t])],
                       ["priors", "means", "covs", "grid", "delta", "axis", "tip", "params"],
                       list(MODEL_OUTPUTS))


#: Outputs of model_function: the LQR curve at the points' distances (3, N) m, the GMR covariance
#: there and its inverse (9, N), E[L | P_tip] (1,) m, the curve on the grid (3, T) m and the GMR
#: mean on the grid (3, T) m.
MODEL_OUTPUTS = ("on_curve", "sig", "prec", "learned", "curve", "gmr_mean")


def _on_curve(t: int, n: int) -> ca.Function:
    """The LQR curve at the distances delta (LQRResult.at: clamped to [0, (n - 1) ds], the exact
    quadratic x_k + dx_k t + u_k t^2 / 2 between samples, u = 0 from the last real sample on)."""
    xs, us, delta = ca.SX.sym("xs", 6, t), ca.SX.sym("us", 3, t), ca.SX.sym("delta", n)
    n_grid, ds = ca.SX.sym("n_grid"), ca.SX.sym("ds")
    s_q = ca.fmin(ca.fmax(delta, 0), (n_grid - 1) * ds)
    k_q = ca.fmin(ca.floor(s_q / ds), n_grid - 1)
    cols = []
    for i in range(n):
        tt = s_q[i] - k_q[i] * ds
        cols.append(sum(ca.if_else(k_q[i] == k, xs[:3, k] + xs[3:, k] * tt + 0.5 * us[:, k] * tt * tt, 0)
                        for k in range(t)))
    return ca.Function("lqr_at", [xs, us, delta, n_grid, ds], [ca.horzcat(*cols)])


@lru_cache(maxsize=64)
def kinematics_function(m: int, sigma: tuple[float, ...]) -> ca.Function:
    """Points, Jacobians and tangents at the body indices sigma, the tip, the carrier axis, and at
    the body index sigma_t (the input) the frame, position, Jacobian and the trocar rows
    (TrocarTask: N' (J_t - t dL/dq) and N' p_t). Outputs: see KINEMATICS_OUTPUTS."""
    n_dof = 3 + 3 * m
    q, sigma_t = ca.SX.sym("q", n_dof), ca.SX.sym("sigma_t")
    points, jac, tip, jac_tip, axis, rot_t, p_t, jac_t, tangent = pcc.build_step_function(m, sigma, None)(q, sigma_t)
    # d(distance of sigma_t)/dq: the insertion, every whole module before it, the fraction of its own
    ddist = ca.SX.zeros(1, n_dof)
    ddist[2] = 1.0
    for j in range(m):
        ddist[5 + 3 * j] = ca.fmin(ca.fmax(sigma_t - j, 0), 1)
    moving = jac_t - rot_t[:, 2] @ ddist
    normals = rot_t[:, :2]
    return ca.Function("flexopt_kinematics", [q, sigma_t],
                       [ca.densify(v) for v in (
                           points, jac.T, tip, jac_tip.T, axis, tangent, p_t, (normals.T @ moving).T,
                           normals.T @ p_t, rot_t.T, jac_t.T)],
                       ["q", "sigma_t"], list(KINEMATICS_OUTPUTS))


#: Outputs of kinematics_function (numpy layouts after CompiledStep's reshapes).
KINEMATICS_OUTPUTS = ("P", "J", "tip", "J_tip", "axis", "tangent", "trocar_point", "trocar_rows",
                      "trocar_offset", "trocar_rotation", "trocar_jacobian")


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


@lru_cache(maxsize=64)
def targets_function(m: int, n: int, sides: int) -> ca.Function:
    """Algorithm 3's targets, weights and displacements at the N controlled points of an M-module
    robot, then the QP's rows (targets.body_targets, qp.least_squares_rows,
    distance.distance_task, limits.step_limits and qp.tube_rows in numpy).

    Inputs: q, P (3, N), J_T (n_dof, 3 N) the transposed Jacobian of the points, tangent (3, N), axis (3,), delta (N,), L_tip (1,),
    on_curve (3, N) the LQR curve at the points' distances, sig_b and prec_b (9, N) the GMR
    covariance there and its inverse, learned (1,) = E[L | P_tip], params (see PARAMS), lower,
    upper and rate (n_dof,). Outputs: see TARGET_OUTPUTS.
    """
    n_dof = 3 + 3 * m
    sym = ca.SX.sym
    q, P, J_T = sym("q", n_dof), sym("P", 3, n), sym("J_T", n_dof, 3 * n)
    J = J_T.T
    tangent, axis, delta, tip_distance = sym("tangent", 3, n), sym("axis", 3), sym("delta", n), sym("L_tip")
    curve, sig_b, prec_b, learned = sym("on_curve", 3, n), sym("sig_b", 9, n), sym("prec_b", 9, n), sym("learned")
    params, lower, upper, rate = sym("params", len(PARAMS)), sym("lower", n_dof), sym("upper", n_dof), sym("rate", n_dof)
    p = {name: params[i] for i, name in enumerate(PARAMS)}
    g_dt, r = p["gain_dt"], p["radius"]

    rows, rhs, tube_rows, tube_rhs = [], [], [], []
    targets, covs, errors, mahas, weights, disps = [], [], [], [], [], []
    for i in range(n):
        inside = delta[i] > 0
        target = ca.if_else(inside, curve[:, i], delta[i] * axis)
        cov = ca.if_else(inside, sig_b[:, i], ca.vec(r * r * ca.SX.eye(3)))
        prec = ca.reshape(ca.if_else(inside, prec_b[:, i], ca.vec(ca.SX.eye(3) / (r * r))), 3, 3)
        e = target - P[:, i]
        white = prec @ e
        maha = ca.sqrt(ca.dot(e, white))
        w = 1 - ca.exp(-0.5 * maha * maha)
        j_i = J[3 * i:3 * i + 3, :]
        rows.append(ca.sqrt(w) * j_i)
        rhs.append(ca.sqrt(w) * g_dt * e)
        tube_rows.append((-white / ca.fmax(maha, 1e-300)).T @ j_i)
        tube_rhs.append(p["tube_bound"] - maha)
        for out, value in zip((targets, covs, errors, mahas, weights, disps),
                              (target, cov, e, maha, w, g_dt * w * e)):
            out.append(value)
    for i in range(n):  # follow the leader
        ti = tangent[:, i]
        j_i = J[3 * i:3 * i + 3, :]
        rows.append(ca.sqrt(p["lateral_weight"]) * (j_i - ti @ (ti.T @ j_i)))  # (I - t t') J_i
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
    return ca.Function("flexopt_targets",
                       [q, P, J_T, tangent, axis, delta, tip_distance, curve, sig_b, prec_b, learned, params,
                        lower, upper, rate],
                       [ca.densify(v) for v in (
                           ca.horzcat(*targets), ca.horzcat(*covs), ca.horzcat(*errors), ca.vertcat(*mahas),
                           ca.vertcat(*weights), ca.horzcat(*disps), a_ls.T, b_ls, ca.fmin(lb1, ub1), ub1,
                           ca.vertcat(*g_rows).T, ca.vertcat(*g_rhs), ca.vertcat(*tube_rows).T,
                           ca.vertcat(*tube_rhs))],
                       ["q", "P", "J_T", "tangent", "axis", "delta", "L_tip", "on_curve", "sig_b", "prec_b",
                        "learned", "params", "lower", "upper", "rate"], list(TARGET_OUTPUTS))


#: Outputs of targets_function (numpy layouts after CompiledStep's reshapes).
TARGET_OUTPUTS = ("target", "covariance", "error", "mahalanobis", "weight", "V", "A_ls", "b_ls",
                  "lb", "ub", "G", "h", "tube_G", "tube_h")


def capacities(n_components: int, n_grid: int) -> tuple[int, int]:
    """The padded sizes (K, T) that serve K components and a grid of T points: powers of two from
    8 for the mixture, multiples of 16 for the grid (few sizes to compile, at most 2x the work)."""
    return max(8, 1 << (n_components - 1).bit_length()), 16 * -(-n_grid // 16)


@lru_cache(maxsize=128)
def _compiled(builder, *sizes: int) -> ca.Function:
    return compile_c(builder(*sizes))


@dataclass
class StepNumbers:
    """Everything one evaluation gives, in numpy layouts (copies): the kinematics and targets as
    the numpy path's dataclasses, the trocar task (None when no body crosses the port), the step
    limits, the least-squares cost (rows A, b in m) and the
    tube rows of every controlled point (tube_G dq <= tube_h, before the slack)."""

    kinematics: StepKinematics
    targets: BodyTargets
    trocar: TrocarTask | None
    limits: StepLimits
    rows: tuple[np.ndarray, np.ndarray]
    tube: tuple[np.ndarray, np.ndarray]


class CompiledStep:
    """The step functions of one controller (robot, settings, controlled points), with the mixture
    padded to the current capacity. The three functions are chained through shared buffers (the
    kinematics' outputs are the others' inputs), so a step copies only what it returns.
    Not thread-safe (buffers): one per controller."""

    def __init__(self, robot: Robot, settings: ControllerSettings, sigma: np.ndarray,
                 nominal_length: float):
        self.robot, self.settings = robot, settings
        self.sigma = np.asarray(sigma, float)
        self.nominal_length = nominal_length
        self.ds = settings.ds or robot.rest_length / 5
        m, n = robot.n_modules, len(self.sigma)
        self._lengths = robot.length_indices
        self._offsets = nominal_length * (m - self.sigma)
        values = dict(gain_dt=0.0, nominal_length=nominal_length, radius=robot.radius,
                      length_scale=robot.rest_length, lateral_weight=settings.lateral_weight,
                      length_weight=settings.length_weight, distance_weight=settings.distance_weight,
                      damping=settings.damping, tube_bound=settings.tube_bound,
                      max_pivot=robot.max_pivot, max_bending=robot.max_bending)
        self._kin = Buffered(_compiled(kinematics_function, m, tuple(self.sigma.tolist())))
        self._kin_out = ko = dict(zip(KINEMATICS_OUTPUTS, self._kin.out))
        self._delta, self._tip_distance = np.zeros(n), np.zeros(1)
        self._targets = Buffered(_compiled(targets_function, m, n, settings.polygon_sides), args={
            0: self._kin.args[0], 1: ko["P"], 2: ko["J"], 3: ko["tangent"], 4: ko["axis"],
            5: self._delta, 6: self._tip_distance})
        args = self._targets.args
        args[11][:] = [values[name] for name in PARAMS]
        args[12][:], args[13][:] = robot.lower, robot.upper
        self._model_params = np.array([GMR_REG, robot.rest_length, settings.R])
        self._models: dict[tuple[int, int], Buffered] = {}
        self._names = limit_names(robot, settings.polygon_sides)
        self._rates: tuple[float, np.ndarray] | None = None

    def _model(self, k: int, t: int) -> Buffered:
        if (k, t) not in self._models:
            ko = self._kin_out
            ta = self._targets.args  # the model's outputs are the targets' inputs 7 - 10
            model = Buffered(_compiled(model_function, k, t, len(self.sigma)),
                             args={4: self._delta, 5: ko["axis"], 6: ko["tip"]},
                             out={0: ta[7], 1: ta[8], 2: ta[9], 3: ta[10]})
            model.args[7][:] = self._model_params
            model.args[2].reshape(k, 16)[:] = np.eye(4).ravel()  # padding: any SPD covariance
            self._models[(k, t)] = model
        return self._models[(k, t)]

    def prepare(self, max_components: int) -> None:
        """Compile (or load) now every model size that mixtures of up to ``max_components``
        components can need on this robot, so that no compilation happens inside a control loop
        (a new size otherwise compiles, about a second, at the step that first needs it)."""
        robot = self.robot
        longest = max(robot.upper[2], 0.0) + robot.n_modules * robot.max_length
        k_max, t_max = capacities(max_components, max(2, int(np.ceil(longest / self.ds)) + 1))
        k = 8
        while k <= k_max:  # the capacities: 8, 16, ... (capacities())
            for t in range(16, t_max + 1, 16):
                self._model(k, t)
            k *= 2

    def __call__(self, q: np.ndarray, dt: float, sigma_t: float | None, priors: np.ndarray,
                 means: np.ndarray, covariances: np.ndarray, reverse: bool,
                 timer: StepTimer | None = None) -> StepNumbers:
        """The numbers of the step at q (rad, m) over dt (s), with the body at the port at index
        sigma_t (None: no body crosses it) and the mixture (priors, means (K, 4), covariances
        (K, 4, 4)) of a valid model; ``reverse``: fill the targets' learned_tip_distance;
        ``timer``: clock the three calls (kinematics, gmr_lqr, targets; each with its inputs)."""
        robot, s = self.robot, self.settings
        n, n_dof = len(self.sigma), robot.n_dof
        tip_distance = float(q[2] + q[self._lengths].sum())
        delta = self._delta
        np.subtract(tip_distance, self._offsets, out=delta)
        self._tip_distance[0] = tip_distance
        active = tip_distance > 0 and bool((delta > 0).any())
        n_grid = max(2, int(np.ceil(tip_distance / self.ds)) + 1) if active else 2
        ds = tip_distance / (n_grid - 1) if active else self.ds
        k_count = len(priors)
        k_cap, t_cap = capacities(k_count, n_grid)
        model = self._model(k_cap, t_cap)

        kin, targets = self._kin, self._targets
        kin.args[0][:] = q
        kin.args[1][0] = 0.0 if sigma_t is None else sigma_t
        kin.evaluate()
        if timer:
            timer.lap("kinematics")
        ma = model.args
        ma[0][:k_count] = priors
        ma[0][k_count:] = 0.0  # log 0 = -inf: no responsibility
        ma[1].reshape(k_cap, 4)[:k_count] = means
        ma[2].reshape(k_cap, 16)[:k_count] = covariances.reshape(k_count, 16)
        ma[3][:] = (n_grid, ds)
        model.evaluate()
        if timer:
            timer.lap("gmr_lqr")
        targets.args[11][0] = min(s.gain * dt, 1.0)
        if self._rates is None or self._rates[0] != dt:
            self._rates = (dt, rate_bounds(robot, s, dt))
        targets.args[14][:] = self._rates[1]
        targets.evaluate()

        ko = dict(zip(KINEMATICS_OUTPUTS, kin.snapshot()))
        P, J, tangent = ko["P"].reshape(n, 3), ko["J"].reshape(n, 3, n_dof), ko["tangent"].reshape(n, 3)
        step_kin = StepKinematics(P, J, ko["tip"], ko["J_tip"].reshape(3, n_dof), ko["axis"],
                                  ko["trocar_rotation"].reshape(3, 3), ko["trocar_point"],
                                  ko["trocar_jacobian"].reshape(3, n_dof), tangent)
        trocar = None
        if sigma_t is not None:
            trocar = TrocarTask(sigma_t, ko["trocar_point"], ko["trocar_rows"].reshape(2, n_dof),
                                ko["trocar_offset"])
        mo = dict(zip(MODEL_OUTPUTS, model.snapshot()))
        if active:
            curve_s = ds * np.arange(n_grid)
            curve_s[-1] = tip_distance  # as np.linspace(0, tip_distance, n_grid)
            curve = mo["curve"].reshape(t_cap, 3)[:n_grid]
            mean_path = mo["gmr_mean"].reshape(t_cap, 3)[:n_grid]
        else:
            curve_s, curve, mean_path = np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3))
        o = dict(zip(TARGET_OUTPUTS, targets.snapshot()))
        body = BodyTargets(self.sigma, delta.copy(), P, J, o["target"].reshape(n, 3),
                           o["covariance"].reshape(n, 3, 3), o["error"].reshape(n, 3), o["mahalanobis"],
                           o["weight"], o["V"].reshape(n, 3), curve_s, curve, mean_path, tangent,
                           tip_distance, float(targets.args[10][0]) if reverse else None)
        limits = StepLimits(o["lb"], o["ub"], o["G"].reshape(-1, n_dof), o["h"], self._names)
        a_ls, b_ls = o["A_ls"].reshape(-1, n_dof), o["b_ls"]
        tube = (o["tube_G"].reshape(n, n_dof), o["tube_h"])
        numbers = StepNumbers(step_kin, body, trocar, limits, (a_ls, b_ls), tube)
        if timer:
            timer.lap("targets")
        return numbers
