"""Body targets of paper Algorithm 3, shared by the ``qp`` and ``pinv`` controllers (SI units).

For each controlled body point i (body index sigma_i):
  delta_i = L_inside - L_nominal (M - sigma_i)   desired distance from the trocar (Alg. 3), m;
  (mu(s), Sigma(s)) = GMR of the online mixture at distance s (eqs. 13-16);
  the LQR curve x(s), s in [0, L_inside], tracks mu with weight Sigma^-1 from the trocar along the
  carrier axis (eqs. 3-8), a minimal-curvature body shape (:mod:`flexopt.control.reference`);
  target_i = x(delta_i), tube covariance Sigma_i = Sigma(delta_i);
  e_i = target_i - P_i (the sign that moves P_i toward its target; eq. 11 as printed has the
  opposite one, which moves it away), weight w_i = 1 - exp(-e_i' Sigma_i^-1 e_i / 2): small
  inside the learned variability, full outside it; displacement V_i = gain dt w_i e_i, m.
Points still outside the patient (delta_i <= 0) target the carrier axis at their distance, with
covariance r^2 I (otherwise the initial mixture, fading as the model learns, pulls them inside).
Written once, symbolically (:func:`body_target_terms`); the compiled step evaluates it.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..robot.configuration import Layout


@dataclass
class BodyTargets:
    """Per controlled point i: sigma (N,), delta (N,) m, position P (N, 3) m, Jacobian J
    (N, 3, n_dof), target (N, 3) m, covariance (N, 3, 3) m^2, error e = target - P (N, 3) m,
    Mahalanobis distance (N,), weight w (N,), displacement V (N, 3) m; and the LQR curve
    (curve_s (S,) m, curve (S, 3) m) with the GMR mean path (gmr_mean (S, 3) m); the unit
    backbone tangents at the points (tangent (N, 3)); the tip's distance from the trocar along
    the manipulator (tip_distance, m) and the one the model learned for the tip's position,
    E[L | P_tip] by GMR the other way round (learned_tip_distance, m; None when not computed)."""

    sigma: np.ndarray
    delta: np.ndarray
    P: np.ndarray
    J: np.ndarray
    target: np.ndarray
    covariance: np.ndarray
    error: np.ndarray
    mahalanobis: np.ndarray
    weight: np.ndarray
    V: np.ndarray
    curve_s: np.ndarray
    curve: np.ndarray
    gmr_mean: np.ndarray
    tangent: np.ndarray
    tip_distance: float
    learned_tip_distance: float | None


def default_body_points(n_modules: int) -> np.ndarray:
    """The middle and the end of every module but the tip: 0.5, 1, ..., M - 0.5."""
    return np.arange(1, 2 * n_modules) / 2.0


def desired_distances(layout: Layout, q: np.ndarray, sigma: np.ndarray, nominal_length: float) -> np.ndarray:
    """delta_i = L_inside - L_nominal (M - sigma_i) (Algorithm 3), m."""
    return layout.tip_distance(q) - nominal_length * (layout.n_modules - sigma)


@dataclass
class BodyTargetTerms:
    """The symbolic targets of every controlled point (lists over the points, CasADi SX):
    target (3,), covariance (3, 3), precision (3, 3), error e (3,), whitened error Sigma^-1 e,
    Mahalanobis distance, weight w and displacement V = gain dt w e."""

    target: list
    covariance: list
    precision: list
    error: list
    white: list
    mahalanobis: list
    weight: list
    V: list


def body_target_terms(ctx) -> BodyTargetTerms:
    """Algorithm 3's targets at the controlled points of ``ctx`` (a StepContext)."""
    r = ctx.param("radius")
    delta, P, curve = ctx.delta, ctx.P, ctx.on_curve
    terms = BodyTargetTerms([], [], [], [], [], [], [], [])
    for i in range(ctx.n_points):
        inside = delta[i] > 0
        sig, prec = ctx.reference_covariance(i)
        target = ca.if_else(inside, curve[:, i], delta[i] * ctx.axis)
        cov = ca.if_else(inside, sig, r * r * ca.SX.eye(3))
        prec = ca.if_else(inside, prec, ca.SX.eye(3) / (r * r))
        e = target - P[:, i]
        white = prec @ e
        maha = ca.sqrt(ca.dot(e, white))
        w = 1 - ca.exp(-0.5 * maha * maha)
        for out, value in zip((terms.target, terms.covariance, terms.precision, terms.error, terms.white,
                               terms.mahalanobis, terms.weight, terms.V),
                              (target, cov, prec, e, white, maha, w, ctx.gain_dt * w * e)):
            out.append(value)
    return terms
