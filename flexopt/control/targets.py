"""Body targets of paper Algorithm 3, shared by the ``qp`` and ``pinv`` controllers (SI units).

For each controlled body point i (body index sigma_i):
  delta_i = L_inside - L_nominal (M - sigma_i)   desired distance from the trocar (Alg. 3), m;
  (mu(s), Sigma(s)) = GMR of the online mixture at distance s (eqs. 13-16);
  the LQR curve x(s), s in [0, L_inside], tracks mu with weight Sigma^-1 from the trocar along the
  carrier axis (eqs. 3-8), a minimal-curvature body shape;
  target_i = x(delta_i), tube covariance Sigma_i = Sigma(delta_i);
  e_i = target_i - P_i (the sign that works: reference notes §8; eq. 11 as printed has the
  opposite one), weight w_i = 1 - exp(-e_i' Sigma_i^-1 e_i / 2): small inside the learned
  variability, full outside it; displacement V_i = gain dt w_i e_i, m.
Points still outside the patient (delta_i <= 0) target the carrier axis at their distance, with
covariance r^2 I (reference notes §8: the fading initial mixture otherwise pulls them inside).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..learning import GMRModel, lqr_track
from ..robot import Robot
from ..robot.robot import StepKinematics
from .distance import learned_distance
from .settings import ControllerSettings
from .timing import StepTimer


@dataclass
class BodyTargets:
    """Per controlled point i: sigma (N,), delta (N,) m, position P (N, 3) m, Jacobian J
    (N, 3, n_dof), target (N, 3) m, covariance (N, 3, 3) m^2, error e = target - P (N, 3) m,
    Mahalanobis distance (N,), weight w (N,), displacement V (N, 3) m; and the LQR curve
    (curve_s (S,) m, curve (S, 3) m) with the GMR mean path (gmr_mean (S, 3) m); the unit
    backbone tangents at the points (tangent (N, 3)); the tip's distance from the trocar along
    the manipulator (tip_distance, m) and, when asked for, the one the model learned for the tip's
    position, E[L | P_tip] by GMR the other way round (learned_tip_distance, m; else None)."""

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


#: GMR of the mixture over xi = [L, P]: input L, outputs P; reg as gmr()'s default (m^2).
_IN, _OUT = np.array([0]), np.array([1, 2, 3])
GMR_REG = 1e-8


def default_body_points(n_modules: int) -> np.ndarray:
    """The middle and the end of every module but the tip: 0.5, 1, ..., M - 0.5."""
    return np.arange(1, 2 * n_modules) / 2.0


def desired_distances(robot: Robot, q: np.ndarray, sigma: np.ndarray, nominal_length: float) -> np.ndarray:
    """delta_i = L_inside - L_nominal (M - sigma_i) (Algorithm 3), m."""
    tip = robot.distance_from_trocar(q, float(robot.n_modules))
    return tip - nominal_length * (robot.n_modules - sigma)


def body_targets(robot: Robot, q: np.ndarray, priors: np.ndarray, means: np.ndarray,
                 covariances: np.ndarray, settings: ControllerSettings, dt: float,
                 sigma: np.ndarray, nominal_length: float, *, timer: StepTimer | None = None,
                 kinematics: StepKinematics | None = None, reverse: bool = False) -> BodyTargets:
    """Targets, tube covariances and displacements of the controlled points (Algorithm 3).
    ``timer``: optional clock of the parts (kinematics, gmr, lqr, targets); ``kinematics``: the
    step's kinematics at q for these sigma, if the caller has them already; ``reverse``: also
    E[L | P_tip] (the tip-distance task of the qp controller). The mixture (priors,
    means, covariances) must be valid, as an OnlineGMM's always is: it is not checked here."""
    if kinematics is None:
        kinematics = robot.step_kinematics(q, sigma)
    P, J, axis = kinematics.P, kinematics.J, kinematics.axis
    # the signed distance of the tip from the trocar (Robot.distance_from_trocar at sigma = M)
    tip_distance = float(q[2] + np.ones(robot.n_modules) @ q[robot.length_indices])
    delta = tip_distance - nominal_length * (robot.n_modules - sigma)
    if timer:
        timer.lap("kinematics")
    target = delta[:, None] * axis[None, :]
    cov = np.repeat((robot.radius ** 2 * np.eye(3))[None], len(sigma), axis=0)
    inside = delta > 0
    ds = settings.ds or robot.rest_length / 5
    curve_s = np.zeros(1)
    curve = np.zeros((1, 3))
    mean_path = np.zeros((1, 3))
    if tip_distance > 0 and np.any(inside):
        n = max(2, int(np.ceil(tip_distance / ds)) + 1)
        curve_s = np.linspace(0.0, tip_distance, n)
        queries = np.concatenate([curve_s, delta[inside]])
        mu, sig = GMRModel.from_trusted(priors, means, covariances, _IN, _OUT, GMR_REG)(queries)
        if timer:
            timer.lap("gmr")
        x0 = np.concatenate([np.zeros(3), axis])
        lqr = lqr_track(mu[:n], sig[:n], curve_s[1] - curve_s[0], R=settings.R, x0=x0,
                        length_scale=robot.rest_length, infinite_horizon=settings.infinite_horizon)
        if timer:
            timer.lap("lqr")
        curve, mean_path = lqr.x, mu[:n]
        target[inside] = lqr.at(delta[inside])
        cov[inside] = sig[n:]
    error = target - P
    maha = np.sqrt(np.einsum("ni,ni->n", error, np.linalg.solve(cov, error[..., None])[..., 0]))
    weight = 1.0 - np.exp(-0.5 * maha ** 2)
    V = (min(settings.gain * dt, 1.0) * weight)[:, None] * error
    if timer:
        timer.lap("targets")
    learned = None
    if reverse:
        learned = learned_distance(priors, means, covariances, kinematics.tip)
        if timer:
            timer.lap("gmr")
    return BodyTargets(sigma, delta, P, J, target, cov, error, maha, weight, V, curve_s, curve, mean_path,
                       kinematics.tangent, tip_distance, learned)
