"""The learned reference of a step: GMR of the online mixture along the body and the LQR curve.

From the mixture over xi = [L, P] (padded to a capacity K) one compiled function computes GMR
(eqs. 13-16) over a grid of distances s from the trocar to the tip and at the controlled points'
desired distances, the LQR curve along the arc length that tracks the GMR mean with weight
Sigma^-1 from the trocar along the carrier axis (eqs. 3-8, finite horizon; or the paper's
stationary eq. 9 per stage), and the reverse regression E[L | P_tip]. The same curve is the
retraction's path (:class:`LearnedPath`, paper §6.2). Lengths inside the LQR are measured in
units of L0 so that R keeps the paper's meaning (as :func:`flexopt.lqr_track`).

Padding is exact: a component of prior 0 has responsibility exp(-inf) = 0, and grid stages past
the real grid have weight 0, through which the Riccati recursion passes S = 0, v = 0 unchanged.
Units: m, m^2.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ..learning.lqr import LQRResult, backward_stage, dynamics

#: Variance added to the GMR output covariance, m^2 (as flexopt.gmr's default).
GMR_REG = 1e-8
#: Iterations of the doubling algorithm for the stationary Riccati solution of eq. 9: it
#: converges quadratically (to 1e-13 in 5-9 iterations for standard deviations of 0.4-50 L0).
DOUBLING_ITERATIONS = 24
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
    on the position (the tip-distance task, flexopt.control.tasks.tip_distance)."""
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
def model_function(k: int, t: int, n: int, stationary: bool = False) -> ca.Function:
    """GMR, LQR and E[L | P_tip] for mixture capacity K, grid capacity T and N controlled points;
    ``stationary``: the paper's eq. 9 (a stationary gain per stage) instead of the finite horizon.

    Inputs (by name): priors (1, K), means (4, K), covs (16, K) (each component's covariance,
    flat), grid (2,) = [number of grid points n <= T, step ds (m)], delta (N,) the points'
    distances (m), axis (3,) the carrier axis, tip (3,) m, gmr_reg (m^2), length_scale L0 (m),
    R. Outputs: see MODEL_OUTPUTS.
    """
    priors, means, covs = ca.MX.sym("priors", 1, k), ca.MX.sym("means", 4, k), ca.MX.sym("covs", 16, k)
    grid, delta, axis, tip = ca.MX.sym("grid", 2), ca.MX.sym("delta", n), ca.MX.sym("axis", 3), ca.MX.sym("tip", 3)
    reg, ell, r_weight = ca.MX.sym("gmr_reg"), ca.MX.sym("length_scale"), ca.MX.sym("R")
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
    x0 = ca.vertcat(ca.MX(3, 1), axis)
    if stationary:
        xs, us = _lqr_stationary(t)(q_w, mu[:, :t] / ell, hh, r_weight, x0)
    else:
        q_mu = ca.horzcat(*[q_w[:, 3 * i:3 * i + 3] @ mu[:, i] for i in range(t)]) / ell
        xs, us = _lqr(t)(q_w, q_mu, hh, r_weight, x0)
    xs = xs * ca.repmat(ca.vertcat(ell * ca.DM.ones(3, 1), ca.DM.ones(3, 1)), 1, t)
    us = ca.horzcat(us / ell, ca.MX(3, 1))
    on_curve = _on_curve(t, n)(xs, us, delta, n_grid, ds)
    names_in = ["priors", "means", "covs", "grid", "delta", "axis", "tip", "gmr_reg", "length_scale", "R"]
    return ca.Function("flexopt_model", [priors, means, covs, grid, delta, axis, tip, reg, ell, r_weight],
                       [ca.densify(v) for v in (on_curve, sig[:, t:], prec[:, t:], learned, xs[:3, :],
                                                 xs[3:, :], us, mu[:, :t])],
                       names_in, list(MODEL_OUTPUTS))


#: Outputs of model_function: the LQR curve at the points' distances (3, N) m, the GMR covariance
#: there and its inverse (9, N), E[L | P_tip] (1,) m, the curve on the grid (3, T) m, its tangent
#: dx/ds (3, T) and second derivative (3, T) 1/m (0 at the last point), and the GMR mean on the
#: grid (3, T) m.
MODEL_OUTPUTS = ("on_curve", "sig", "prec", "learned", "curve", "curve_dx", "curve_u", "gmr_mean")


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




def _lqr_stationary(t: int) -> ca.Function:
    """Eq. 9 on T grid points (dimensionless, D = 3): at each stage the stationary Riccati
    solution for that stage's weight (the structured doubling algorithm, DOUBLING_ITERATIONS
    iterations), its gain K toward [mu_k, 0] (no feedforward), and the rollout from x0
    (lqr_track(..., infinite_horizon=True), which solves the same equations with scipy)."""
    d = 3
    a_k, g_k, h_k = ca.SX.sym("A", 2 * d, 2 * d), ca.SX.sym("G", 2 * d, 2 * d), ca.SX.sym("H", 2 * d, 2 * d)
    w_inv = ca.inv(ca.SX.eye(2 * d) + g_k @ h_k)
    doubling = ca.Function("sda", [a_k, g_k, h_k], [a_k @ w_inv @ a_k, g_k + a_k @ w_inv @ g_k @ a_k.T,
                                                     h_k + a_k.T @ h_k @ w_inv @ a_k])
    # one iteration as a loop body: unrolled, the generated C took 20x longer to compile
    iterate = doubling.mapaccum("sda_loop", DOUBLING_ITERATIONS, [0, 1, 2], [0, 1, 2])
    q, mu_k, h, r = ca.MX.sym("Q", d, d), ca.MX.sym("mu", d), ca.MX.sym("h"), ca.MX.sym("R")
    a, b = dynamics(h, d)
    zero = ca.MX(d, d)
    _, _, s_mat = iterate(a, b @ b.T / (r * h), ca.blockcat([[q, zero], [zero, zero]]))
    s_mat = s_mat[:, -2 * d:]
    gain = ca.solve(b.T @ s_mat @ b + r * h * ca.MX.eye(d), b.T @ s_mat @ a)
    stage = ca.Function("lqr_stationary_stage", [q, mu_k, h, r], [gain, gain[:, :d] @ mu_k])
    h = ca.SX.sym("h")
    a, b = dynamics(h, d)
    x, g, kv = ca.SX.sym("x", 2 * d), ca.SX.sym("K", d, 2 * d), ca.SX.sym("kv", d)
    u = kv - g @ x
    fwd = ca.Function("lqr_forward", [x, g, kv, h], [a @ x + b @ u, u])

    qw, mu, hh, rr = ca.MX.sym("Q", d, d * t), ca.MX.sym("mu", d, t), ca.MX.sym("h"), ca.MX.sym("R")
    x0 = ca.MX.sym("x0", 2 * d)
    gains, ffs = stage.map(t - 1)(qw[:, :d * (t - 1)], mu[:, :t - 1], hh, rr)
    xs, us = fwd.mapaccum("lqr_forward_loop", t - 1, [0], [0])(x0, gains, ffs, hh * ca.MX.ones(1, t - 1))
    return ca.Function("lqr_stationary", [qw, mu, hh, rr, x0], [ca.horzcat(x0, xs), us])


@dataclass(frozen=True)
class LearnedPath:
    """The learned mean path from the port to a distance along the manipulator (paper §6.2): the
    LQR-smoothed GMR curve of the model function, as a function of the distance L from the trocar
    (m) -> point (m). Beyond its end it stays at the end point; for L < 0 it is the carrier axis
    outside the port."""

    curve: LQRResult | None
    axis: np.ndarray

    def __call__(self, distance: float) -> np.ndarray:
        if self.curve is None or distance < 0:
            return distance * self.axis
        return self.curve.at(distance)

    def direction(self, distance: float) -> np.ndarray:
        """The unit tangent of the path at ``distance`` (m), pointing away from the port (the
        carrier axis outside it, or where the curve does not turn)."""
        if self.curve is None or distance < 0:
            return self.axis.copy()
        tangent = self.curve.tangent_at(distance)
        norm = float(np.linalg.norm(tangent))
        return tangent / norm if norm > 1e-9 else self.axis.copy()
