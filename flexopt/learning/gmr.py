"""Gaussian mixture regression (paper Appendix A, eqs. 13-16), vectorised over queries.

The model is conditioned on the input dimensions (for flexopt: L, the distance from the trocar in
m) and returns, per query, the single Gaussian N(mu, sigma) that matches the first two moments of
the conditional mixture (eq. 16): mu in the units of the output dimensions (m), sigma in their
square (m^2).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..errors import InputError
from ..validation import as_array


def _dims(name: str, dims: Any, dim: int) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(dims))
    if arr.ndim != 1 or arr.size == 0 or not np.issubdtype(arr.dtype, np.integer):
        raise InputError(f"{name} must be a non-empty sequence of integer indices, got {dims!r}")
    if np.any(arr < 0) or np.any(arr >= dim) or len(set(arr.tolist())) != arr.size:
        raise InputError(f"{name} must be distinct indices in [0, {dim}), got {arr.tolist()}")
    return arr.astype(int)


@dataclass(frozen=True)
class GMRModel:
    """Per-mixture quantities of GMR, computed once so that repeated queries are cheap.

    With Sigma_i^I = L_i L_i^T (Cholesky) and W_i = L_i^-1 (a solve with the factor, never the
    inverse of a covariance):  log N(x | mu_i^I, Sigma_i^I) = log_norm_i - |W_i (x - mu_i^I)|^2 / 2,
    regression_i = Sigma_i^OI (Sigma_i^I)^-1 (eq. 14) and
    cond_cov_i = Sigma_i^O - Sigma_i^OI (Sigma_i^I)^-1 Sigma_i^IO (eq. 14), the Schur complement
    computed as Sigma^O - Y^T Y with Y = W Sigma^IO, hence exactly symmetric.
    Build it with :meth:`from_mixture`; call it with the queries.
    """

    in_dims: np.ndarray       # (D_in,) indices of the input dimensions
    out_dims: np.ndarray      # (D_out,) indices of the output dimensions
    log_weight: np.ndarray    # (K,) log pi_i + log_norm_i (-inf for pi_i = 0)
    mu_in: np.ndarray         # (K, D_in)
    mu_out: np.ndarray        # (K, D_out)
    whiten: np.ndarray        # (K, D_in, D_in) W_i = L_i^-1
    regression: np.ndarray    # (K, D_out, D_in) Sigma^OI (Sigma^I)^-1
    cond_cov: np.ndarray      # (K, D_out, D_out) conditional covariance of each component
    reg: float                # variance added to the output covariance (units of output^2)

    @classmethod
    def from_mixture(cls, priors: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                     in_dims: Sequence[int] | int, out_dims: Sequence[int] | int, *,
                     reg: float = 1e-8) -> "GMRModel":
        """Precompute GMR for the mixture priors (K,) >= 0 (not all 0; normalised here), means
        (K, D), covariances (K, D, D) SPD. reg >= 0: variance added to the output covariance (the
        reference code uses 1e-8; m^2 for positions)."""
        means = as_array("means", means, (None, None))
        k, dim = means.shape
        if k == 0:
            raise InputError("means must hold at least one component")
        priors = as_array("priors", priors, (k,))
        covariances = as_array("covariances", covariances, (k, dim, dim))
        if np.any(priors < 0) or not np.sum(priors) > 0:
            raise InputError("priors must be >= 0 and not all 0")
        i_in, i_out = _dims("in_dims", in_dims, dim), _dims("out_dims", out_dims, dim)
        if set(i_in.tolist()) & set(i_out.tolist()):
            raise InputError("in_dims and out_dims must not overlap")
        if isinstance(reg, bool) or not (np.isfinite(reg) and reg >= 0):
            raise InputError(f"reg must be a finite variance >= 0, got {reg!r}")
        try:
            np.linalg.cholesky(covariances)
        except np.linalg.LinAlgError:
            raise InputError("covariances must be symmetric positive definite") from None
        if not np.allclose(covariances, np.swapaxes(covariances, 1, 2), rtol=1e-10, atol=0.0):
            raise InputError("covariances must be symmetric positive definite")
        return cls.from_trusted(priors, means, covariances, i_in, i_out, float(reg))

    @classmethod
    def from_trusted(cls, priors: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                     in_dims: np.ndarray, out_dims: np.ndarray, reg: float) -> "GMRModel":
        """:meth:`from_mixture` without the checks, for a mixture known to be valid (e.g. an
        OnlineGMM's, in the control loop): in_dims and out_dims integer arrays."""
        i_in, i_out = in_dims, out_dims
        s_in = covariances[:, i_in[:, None], i_in[None, :]]
        s_io = covariances[:, i_in[:, None], i_out[None, :]]
        s_out = covariances[:, i_out[:, None], i_out[None, :]]
        if i_in.size == 1:
            # the 1 x 1 Cholesky factor and its inverse (what the batched LAPACK calls return,
            # without their per-call overhead)
            chol = np.sqrt(s_in)
            whiten = 1.0 / chol
        else:
            chol = np.linalg.cholesky(s_in)
            whiten = np.linalg.solve(chol, np.broadcast_to(np.eye(i_in.size), chol.shape))
        y = whiten @ s_io                                   # (K, D_in, D_out)
        regression = np.swapaxes(np.swapaxes(whiten, 1, 2) @ y, 1, 2)
        cond_cov = s_out - np.swapaxes(y, 1, 2) @ y
        log_det = 2.0 * np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)
        with np.errstate(divide="ignore"):
            log_prior = np.log(priors / np.sum(priors))
        log_weight = log_prior - 0.5 * (log_det + i_in.size * np.log(2.0 * np.pi))
        return cls(i_in, i_out, log_weight, means[:, i_in], means[:, i_out], whiten, regression,
                   cond_cov, reg)

    def __call__(self, x_in: np.ndarray, *, return_weights: bool = False):
        """Condition on Q inputs x_in (Q, D_in), or (Q,) when D_in = 1.

        Returns (mu (Q, D_out), sigma (Q, D_out, D_out)) and, with return_weights, the
        responsibilities h (Q, K) of eq. 15 as a third value. h is computed by log-sum-exp, so it
        stays finite and sums to 1 however far x_in is from the data (the component nearest in the
        Mahalanobis sense, offset by its log prior and log-determinant, dominates).
        """
        d_in = self.in_dims.size
        if d_in == 1 and np.ndim(x_in) == 1:
            x = as_array("x_in", x_in, (None,))[:, None]
        else:
            x = as_array("x_in", x_in, (None, d_in))
        diff = x[:, None, :] - self.mu_in[None, :, :]                      # (Q, K, D_in)
        z = np.einsum("kij,qkj->qki", self.whiten, diff)
        log_w = self.log_weight[None, :] - 0.5 * np.einsum("qki,qki->qk", z, z)
        log_w -= np.max(log_w, axis=1, keepdims=True)
        h = np.exp(log_w)
        h /= np.sum(h, axis=1, keepdims=True)                              # eq. 15
        mu_k = self.mu_out[None] + np.einsum("koi,qki->qko", self.regression, diff)  # eq. 14
        mu = np.einsum("qk,qko->qo", h, mu_k)                              # eq. 16
        # Eq. 16's sum h (Sigma_i + mu_i mu_i^T) - mu mu^T cancels catastrophically far from the
        # origin; the same quantity as a sum of centred outer products does not.
        dm = mu_k - mu[:, None, :]
        k, d_out = self.cond_cov.shape[0], self.out_dims.size
        sigma = (h @ self.cond_cov.reshape(k, d_out * d_out)).reshape(-1, d_out, d_out)
        sigma += np.swapaxes(h[:, :, None] * dm, 1, 2) @ dm
        sigma += self.reg * np.eye(d_out)
        if return_weights:
            return mu, sigma, h
        return mu, sigma


def gmr(priors: np.ndarray, means: np.ndarray, covariances: np.ndarray, x_in: np.ndarray,
        in_dims: Sequence[int] | int, out_dims: Sequence[int] | int, *, reg: float = 1e-8,
        return_weights: bool = False):
    """Gaussian mixture regression, paper eqs. 13-16, for Q queries at once.

    priors (K,), means (K, D), covariances (K, D, D): the joint mixture (e.g. OnlineGMM's, with
    xi = [L, P] in m and m^2); x_in (Q, D_in) or (Q,) when D_in = 1: the input values (m);
    in_dims, out_dims: indices of the input and output dimensions (e.g. [0] and [1, 2, 3]).
    Returns mu (Q, D_out) (m) and sigma (Q, D_out, D_out) (m^2, including reg * I), plus the
    responsibilities h (Q, K) with return_weights. For repeated queries on an unchanged mixture
    build a :class:`GMRModel` once and call it.
    """
    model = GMRModel.from_mixture(priors, means, covariances, in_dims, out_dims, reg=reg)
    return model(x_in, return_weights=return_weights)
