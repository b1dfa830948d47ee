"""The online model at the start: the initial mixture of the robot's initial backbone (paper
§5.1, Algorithm 2), K = one component per module, from which OnlineGMM (Algorithm 1) learns.
Data points xi = [L, P] (m), covariances in m^2.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputError
from ..validation import as_array
from .dpmeans import OnlineGMM

#: Absolute floor (m^2) added to the diagonal of every initial covariance so that a group whose
#: L (or any coordinate) has zero spread, e.g. a group of one point, still gives an SPD matrix.
COVARIANCE_FLOOR = 1e-12


def initial_mixture(xi: np.ndarray, n_components: int, sigma0: np.ndarray, *,
                    floor: float = COVARIANCE_FLOOR) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Initial mixture of the backbone, paper Algorithm 2 (its M-step with hard assignments).

    xi (N, D): backbone points [L_n, P_n] (m) ordered along the backbone. They are split into
    ``n_components`` contiguous groups whose sizes differ by at most one (one group per module);
    each group gives prior = size / N, mean = group mean and covariance = biased sample covariance
    + sigma0 + floor * I. sigma0 (D, D) PSD in m^2: recommended blkdiag(0, r0^2 I3) with r0 the body
    radius in m (a standard deviation of one radius across the body, none along L: a
    variance added to L flattens the GMR slope of P against L). ``floor`` (m^2) keeps a group with no
    spread (e.g. a single point) SPD. Deterministic. Returns (priors (K,), means (K, D) in m,
    covariances (K, D, D) in m^2).
    """
    xi = as_array("xi", xi, (None, None))
    n, dim = xi.shape
    if isinstance(n_components, bool) or not isinstance(n_components, (int, np.integer)) \
            or not 1 <= n_components <= n:
        raise InputError(f"n_components must be an integer in [1, {n}] (number of points), "
                         f"got {n_components!r}")
    sigma0 = as_array("sigma0", sigma0, (dim, dim))
    if not np.allclose(sigma0, sigma0.T) or np.min(np.linalg.eigvalsh(sigma0)) < 0:
        raise InputError("sigma0 must be symmetric positive semi-definite")
    if not (np.isfinite(floor) and floor >= 0):
        raise InputError(f"floor must be >= 0 (m^2), got {floor!r}")
    groups = np.array_split(np.arange(n), n_components)
    priors = np.array([len(g) / n for g in groups])
    means = np.stack([xi[g].mean(axis=0) for g in groups])
    covariances = np.empty((n_components, dim, dim))
    for i, g in enumerate(groups):
        e = xi[g] - means[i]
        covariances[i] = e.T @ e / len(g) + sigma0 + floor * np.eye(dim)
    return priors, means, covariances


def initial_model(robot: Any, q: np.ndarray, *, lam: float | None = None,
                  spacing: float | None = None, sigma_hat: np.ndarray | float | None = None,
                  exact_counts: bool = False) -> OnlineGMM:
    """The online model at the start (paper §5.1, Algorithm 2) for a robot in configuration q.

    Uses only ``robot.backbone(q, spacing) -> (points (S, 3) m, s (S,) m)``, ``robot.n_modules``,
    ``robot.radius`` (r, m) and ``robot.rest_length`` (L0, m). Data points xi = [s, P] (D = 4);
    K = n_modules contiguous groups with sigma0 = blkdiag(0, r^2 I3) (m^2); N = S.
    Defaults: lam = L0, spacing = r / 2, sigma_hat = r^2 I4 (m^2: a new tip component starts one
    body radius wide in position and in L; its L entry must be > 0 for the covariance to be SPD).
    """
    radius = float(robot.radius)
    lam = float(robot.rest_length) if lam is None else lam
    spacing = radius / 2.0 if spacing is None else spacing
    points, s = robot.backbone(q, spacing)
    points = as_array("robot.backbone points", points, (None, 3))
    s = as_array("robot.backbone s", s, (points.shape[0],))
    xi = np.column_stack([s, points])
    sigma0 = np.diag([0.0, radius ** 2, radius ** 2, radius ** 2])
    sigma_hat = radius ** 2 * np.eye(4) if sigma_hat is None else sigma_hat
    priors, means, covariances = initial_mixture(xi, int(robot.n_modules), sigma0)
    counts = np.array([len(g) for g in np.array_split(np.arange(len(s)), int(robot.n_modules))],
                      dtype=float)
    return OnlineGMM.from_mixture(priors, means, covariances, len(s), lam, sigma_hat,
                                  exact_counts=exact_counts, counts=counts)
