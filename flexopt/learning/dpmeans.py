"""Online DP-means Gaussian mixture of the explored space (paper §4.2, Algorithm 1); its
initialisation from the robot's initial backbone (Algorithm 2) is flexopt.learning.initial.

A data point is xi = [L, P] (D = 4): L the signed distance from the trocar measured along the
manipulator (m, negative outside the patient) and P the position (m) in the trocar frame. Both are
lengths in metres, so the Euclidean distance in the full D-dimensional space used for assignment
(paper eq. 2) is meaningful. Means are in m, covariances in m^2, priors are dimensionless.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import InputError
from ..validation import as_array

#: numpy's float64 (native byte order): one instance, compared by identity
_FLOAT64 = np.dtype(np.float64)

#: Points of up to this dimension are merged in Python floats (OnlineGMM.update), larger ones
#: with numpy: the same numbers either way.
SMALL_DIM = 8

_STATE_KEYS = ("lam", "sigma_hat", "exact_counts", "n_points", "priors", "means", "covariances",
               "counts")


def _check_lam(lam: Any) -> float:
    if isinstance(lam, bool) or not isinstance(lam, (int, float, np.integer, np.floating)):
        raise InputError(f"lam must be a positive length in m, got {lam!r}")
    lam = float(lam)
    if not (np.isfinite(lam) and lam > 0):
        raise InputError(f"lam must be a positive length in m, got {lam!r}")
    return lam


def _check_spd(name: str, mat: np.ndarray) -> None:
    """Refuse a non-symmetric or non positive-definite matrix (or stack of matrices)."""
    scale = max(float(np.max(np.abs(mat), initial=0.0)), 1e-300)
    if not np.allclose(mat, np.swapaxes(mat, -1, -2), rtol=0.0, atol=1e-12 * scale):
        raise InputError(f"{name} must be symmetric")
    try:
        np.linalg.cholesky(mat)
    except np.linalg.LinAlgError:
        raise InputError(f"{name} must be positive definite") from None


def _check_sigma_hat(sigma_hat: Any) -> np.ndarray:
    """sigma_hat as a 0-d array (s meaning s*I, m^2) or a (D, D) SPD matrix (m^2)."""
    if np.ndim(sigma_hat) == 0:
        arr = as_array("sigma_hat", sigma_hat, ())
        if not arr > 0:
            raise InputError(f"sigma_hat must be > 0 (a variance in m^2), got {float(arr):g}")
        return arr.copy()
    arr = as_array("sigma_hat", sigma_hat, (None, None))
    if arr.shape[0] != arr.shape[1] or arr.shape[0] == 0:
        raise InputError(f"sigma_hat must be a square (D, D) matrix, got shape {arr.shape}")
    _check_spd("sigma_hat", arr)
    return arr.copy()


class OnlineGMM:
    """Online DP-means Gaussian mixture, paper Algorithm 1.

    Each point x (D,) joins the component whose mean is nearest in Euclidean distance, unless that
    distance exceeds ``lam`` (m), in which case it starts a new component with mean x and
    covariance ``sigma_hat`` (paper eq. 2: d_{K+1} = lambda; a distance equal to lam joins).

    Two update rules, chosen by ``exact_counts``; both merge the point into component k as

        mu_k <- a mu_k + b x
        Sigma_k <- a (Sigma_k + (mu_k_old - mu_k)(mu_k_old - mu_k)^T)
                   + b (sigma_hat + (x - mu_k)(x - mu_k)^T),        a + b = 1,

    which is the pooled mean and covariance of the old component (weight a) and of the point
    spread by sigma_hat (weight b):

    * ``exact_counts=False`` (default): the semantics of the authors' reference code.
      With N the number of points including x and pi_k the prior before the update,
      pi* = pi_k + 1/N, a = pi_k / pi*, b = 1 / (N pi*), pi_k <- pi*; a new component gets
      pi = 1/N (Algorithm 1 prints 1/K; the reference code uses 1/N); then all priors are divided by
      their sum. Because pi_k was normalised over N - 1 points while 1/N counts N, the mean is not an
      exact running mean (stream 0, 0.1, 5 gives priors [0.75, 0.25], not [2/3, 1/3]).
    * ``exact_counts=True``: every component keeps a count n_k of its points; a = (n_k - 1)/n_k,
      b = 1/n_k after incrementing n_k, a new component starts at n = 1, and pi_k = n_k / sum(n).
      Then mu_k is exactly the mean of the n_k points of component k and
      Sigma_k = sigma_hat + (1/n_k) sum_i (x_i - mu_k)(x_i - mu_k)^T (the biased scatter plus
      sigma_hat: a MAP-regularised estimate). A component of an initial mixture with n0 points,
      mean m0 and covariance S0 counts as n0 pseudo-points of covariance S0:
      mu = (n0 m0 + sum x_i)/n and
      Sigma = (n0 (S0 + (m0 - mu)(m0 - mu)^T) + sum_i (sigma_hat + (x_i - mu)(x_i - mu)^T)) / n.

    ``update`` costs O(K D + D^2); the arrays are preallocated with a capacity that doubles when it
    is full. The properties return copies (the model cannot be changed through them).
    """

    def __init__(self, lam: float, sigma_hat: np.ndarray | float, *, exact_counts: bool = False,
                 capacity: int | None = None):
        """lam: splitting distance (m; the paper uses the module rest length L0). sigma_hat:
        covariance (m^2) of a new component, a (D, D) SPD matrix or a scalar s meaning s*I with D
        taken from the first point. capacity: initial number of component slots (default 16)."""
        self._lam = _check_lam(lam)
        self._sigma_hat_arg = _check_sigma_hat(sigma_hat)
        self._exact = bool(exact_counts)
        if capacity is not None and (isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer))
                                     or capacity < 1):
            raise InputError(f"capacity must be a positive integer, got {capacity!r}")
        self._capacity0 = 16 if capacity is None else int(capacity)
        self._n = 0
        self._k = 0
        self._dim: int | None = None
        self._sigma_hat: np.ndarray | None = None
        if self._sigma_hat_arg.ndim == 2:
            self._allocate(self._sigma_hat_arg.shape[0])

    # ----------------------------------------------------------------------------- storage
    def _allocate(self, dim: int) -> None:
        self._dim = dim
        self._sigma_hat = (self._sigma_hat_arg if self._sigma_hat_arg.ndim == 2
                           else float(self._sigma_hat_arg) * np.eye(dim))
        self._sigma_hat_rows = self._sigma_hat.tolist()  # for the update's Python arithmetic
        cap = self._capacity0
        self._pi = np.zeros(cap)
        self._counts = np.zeros(cap)
        self._mu = np.zeros((cap, dim))
        self._cov = np.zeros((cap, dim, dim))

    def _grow(self) -> None:
        cap = 2 * self._pi.shape[0]
        for name in ("_pi", "_counts", "_mu", "_cov"):
            old = getattr(self, name)
            new = np.zeros((cap,) + old.shape[1:])
            new[: self._k] = old[: self._k]
            setattr(self, name, new)

    # ----------------------------------------------------------------------------- learning
    def update(self, x: np.ndarray) -> int:
        """Add one point x (D,) (m); return the index of the component it joined or created."""
        if self._dim is None:
            x = as_array("x", x, (None,))
            if x.shape[0] == 0:
                raise InputError("x must have at least one coordinate, got shape (0,)")
            self._allocate(x.shape[0])
        elif not (type(x) is np.ndarray and x.dtype is _FLOAT64 and x.shape == (self._dim,)
                  and np.isfinite(x).all()):  # the control loop's x passes as it is (as as_array)
            x = as_array("x", x, (self._dim,))
        self._n += 1
        n, k_count = self._n, self._k
        # Python floats for the scalars (the same IEEE arithmetic as numpy's, without its
        # per-operation overhead: this runs at every control step)
        if k_count:
            diff = self._mu[:k_count] - x
            d2 = np.einsum("kd,kd->k", diff, diff)
            k = int(d2.argmin())
            create = math.sqrt(d2[k]) > self._lam
        else:
            create = True
        if create:
            if k_count == self._pi.shape[0]:
                self._grow()
            k = k_count
            self._k += 1
            self._mu[k] = x
            self._cov[k] = self._sigma_hat
            self._counts[k] = 1.0
            self._pi[k] = 1.0 / n
        else:
            count = float(self._counts[k]) + 1.0
            self._counts[k] = count
            if self._exact:
                a = (count - 1.0) / count
                b = 1.0 / count
            else:
                prior = float(self._pi[k])
                pi_star = prior + 1.0 / n
                a = prior / pi_star
                b = 1.0 / (n * pi_star)
                self._pi[k] = pi_star
            if self._dim <= SMALL_DIM:
                # element by element in Python floats: numpy's operations in numpy's order (the
                # same numbers), without the overhead of a dozen array operations on 4 x 4
                mu_old, xs = self._mu[k].tolist(), x.tolist()
                mu_new = [a * m + b * v for m, v in zip(mu_old, xs)]
                d_old = [m - w for m, w in zip(mu_old, mu_new)]
                d_x = [v - w for v, w in zip(xs, mu_new)]
                self._mu[k] = mu_new
                self._cov[k] = [[a * (c + di * dj) + b * (s + ei * ej)
                                 for c, s, dj, ej in zip(c_row, s_row, d_old, d_x)]
                                for c_row, s_row, di, ei in zip(self._cov[k].tolist(), self._sigma_hat_rows,
                                                                d_old, d_x)]
            else:
                mu_old = self._mu[k].copy()
                mu_new = a * mu_old + b * x
                d_old = mu_old - mu_new
                d_x = x - mu_new
                self._mu[k] = mu_new
                # outer products as broadcasts (np.outer's numbers)
                self._cov[k] = (a * (self._cov[k] + d_old[:, None] * d_old)
                                + b * (self._sigma_hat + d_x[:, None] * d_x))
        kk = self._k
        if self._exact:
            counts = self._counts[:kk]
            self._pi[:kk] = counts / counts.sum()
        else:
            priors = self._pi[:kk]
            priors /= priors.sum()
        return k

    # ----------------------------------------------------------------------------- read-out
    @property
    def lam(self) -> float:
        """Splitting distance lambda (m)."""
        return self._lam

    @property
    def sigma_hat(self) -> np.ndarray | None:
        """Covariance (D, D) of a new component (m^2); None before the first point if given as a scalar."""
        return None if self._sigma_hat is None else self._sigma_hat.copy()

    @property
    def exact_counts(self) -> bool:
        """True if the exact-count update rule is used (see the class docstring)."""
        return self._exact

    @property
    def n_points(self) -> int:
        """Number of points N seen so far (including the points the initial mixture stands for)."""
        return self._n

    @property
    def n_components(self) -> int:
        """Current number of components K."""
        return self._k

    @property
    def dim(self) -> int | None:
        """Dimension D of a point, None before the first point if sigma_hat was a scalar."""
        return self._dim

    def _view(self, name: str, tail: tuple[int, ...]) -> np.ndarray:
        if self._dim is None:
            return np.zeros((0,) + tail)
        return getattr(self, name)[: self._k].copy()

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(priors (K,), means (K, D), covariances (K, D, D)) as views of the model's own arrays,
        without the copies of the properties: for a caller that reads them before the next
        update and never writes into them (the control step copies them into its buffers)."""
        if self._dim is None:
            return np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0, 0))
        k = self._k
        return self._pi[:k], self._mu[:k], self._cov[:k]

    @property
    def priors(self) -> np.ndarray:
        """Priors pi (K,), summing to 1 (copy)."""
        return self._view("_pi", ())

    @property
    def counts(self) -> np.ndarray:
        """Number of points (K,) assigned to each component, initial pseudo-points included (copy)."""
        return self._view("_counts", ())

    @property
    def means(self) -> np.ndarray:
        """Means (K, D) in m (copy)."""
        return self._view("_mu", (0,))

    @property
    def covariances(self) -> np.ndarray:
        """Covariances (K, D, D) in m^2 (copy)."""
        return self._view("_cov", (0, 0))

    def __repr__(self) -> str:
        mode = "exact_counts" if self._exact else "reference"
        return (f"OnlineGMM(K={self._k}, N={self._n}, D={self._dim}, lam={self._lam:g}, "
                f"mode={mode})")

    # ----------------------------------------------------------------------------- construction
    @classmethod
    def from_mixture(cls, priors: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                     n_points: int, lam: float, sigma_hat: np.ndarray | float, *,
                     exact_counts: bool = False, counts: np.ndarray | None = None,
                     capacity: int | None = None) -> "OnlineGMM":
        """Start from an existing mixture (e.g. flexopt.learning.initial_mixture) standing for ``n_points``.

        priors (K,) >= 0 summing to 1 (renormalised exactly), means (K, D) in m, covariances
        (K, D, D) SPD in m^2. ``counts`` (K,) are the points per component for the exact-count rule;
        default priors * n_points. capacity defaults to max(16, 2 K).
        """
        means = as_array("means", means, (None, None))
        k, dim = means.shape
        if k == 0 or dim == 0:
            raise InputError(f"means must have at least one component and one coordinate, got {means.shape}")
        priors = as_array("priors", priors, (k,))
        covariances = as_array("covariances", covariances, (k, dim, dim))
        if np.any(priors < 0) or abs(np.sum(priors) - 1.0) > 1e-9:
            raise InputError("priors must be >= 0 and sum to 1")
        _check_spd("covariances", covariances)
        if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 1:
            raise InputError(f"n_points must be a positive integer, got {n_points!r}")
        if counts is None:
            counts = priors * n_points
        counts = as_array("counts", counts, (k,))
        if np.any(counts <= 0):
            raise InputError("counts must be > 0")
        sigma_hat = _check_sigma_hat(sigma_hat)
        if sigma_hat.ndim == 2 and sigma_hat.shape[0] != dim:
            raise InputError(f"sigma_hat must have shape ({dim}, {dim}), got {sigma_hat.shape}")
        model = cls(lam, sigma_hat, exact_counts=exact_counts,
                    capacity=max(16, 2 * k) if capacity is None else max(int(capacity), k))
        if model._dim is None:
            model._allocate(dim)
        model._k = k
        model._n = int(n_points)
        model._pi[:k] = priors / np.sum(priors)
        model._mu[:k] = means
        model._cov[:k] = covariances
        model._counts[:k] = counts
        return model

    # ----------------------------------------------------------------------------- persistence
    def to_dict(self) -> dict[str, Any]:
        """Exact state as plain values: lam (float, m), sigma_hat (array, m^2: shape () if still the
        scalar given, else (D, D)), exact_counts (bool), n_points (int), priors (K,), means (K, D),
        covariances (K, D, D), counts (K,). Arrays are copies."""
        sigma_hat = self._sigma_hat_arg if self._sigma_hat is None else self._sigma_hat
        return {"lam": self._lam, "sigma_hat": sigma_hat.copy(), "exact_counts": self._exact,
                "n_points": self._n, "priors": self.priors, "means": self.means,
                "covariances": self.covariances, "counts": self.counts}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "OnlineGMM":
        """Rebuild the model from :meth:`to_dict`'s output; numbers are restored bit for bit."""
        missing = [key for key in _STATE_KEYS if key not in data]
        if missing:
            raise InputError(f"state is missing {', '.join(missing)}")
        n_points = int(np.asarray(data["n_points"]))
        exact = bool(np.asarray(data["exact_counts"]))
        means = np.asarray(data["means"], dtype=float)
        if means.shape[0] == 0:
            if n_points != 0:
                raise InputError("state has n_points > 0 but no components")
            return cls(float(np.asarray(data["lam"])), data["sigma_hat"], exact_counts=exact)
        model = cls.from_mixture(data["priors"], means, data["covariances"], n_points,
                                 float(np.asarray(data["lam"])), data["sigma_hat"],
                                 exact_counts=exact, counts=data["counts"])
        # from_mixture renormalises the priors; restore the stored bits exactly.
        model._pi[: model._k] = np.asarray(data["priors"], dtype=float)
        return model

    def save(self, path: str | Path) -> Path:
        """Write the exact state to an .npz file (suffix added if missing); return the path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        np.savez(path, **self.to_dict())
        return path

    @classmethod
    def load(cls, path: str | Path) -> "OnlineGMM":
        """Read a model written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as data:
            return cls.from_dict({key: data[key] for key in data.files})
