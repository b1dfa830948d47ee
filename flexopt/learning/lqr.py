"""Tracking LQR along the arc length s (paper §4.3, eqs. 3-9).

The curve x(s) (D-dimensional positions, m) is a double integrator in s: x'' = u, state
X = [x, x'] with x' = dx/ds (dimensionless) and u = d^2x/ds^2 (1/m, a curvature), discretised
exactly for u constant over each step ds:

    X_{k+1} = A X_k + B u_k,   A = [[I, ds I], [0, I]],   B = [[ds^2/2 I], [ds I]].

Scalings (both documented on :func:`lqr_track`): the stage costs are weighted by ds so that the
discrete cost approximates an integral over s and the optimum does not depend on ds to first order;
lengths are measured in units of ``length_scale`` so that R is dimensionless.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np
from scipy.linalg import solve, solve_discrete_are

from ..compiled import Buffered
from ..errors import InputError
from ..validation import as_array


@dataclass(frozen=True)
class LQRResult:
    """Optimal curve sampled along the arc length.

    s (T,) arc lengths s_k = s0 + k ds (m); x (T, D) positions (m); dx (T, D) tangents dx/ds
    (dimensionless); u (T-1, D) second derivatives d^2x/ds^2 (1/m), constant over [s_k, s_{k+1}];
    gains (T-1, D, 2D) feedback gains in physical units, u_k = -gains_k [x_k, dx_k] + feedforward
    (columns for x in 1/m^2, for dx in 1/m).
    """

    s: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    u: np.ndarray
    gains: np.ndarray

    def at(self, s_query: float | np.ndarray) -> np.ndarray:
        """Positions (m) at arc lengths s_query (scalar -> (D,), array (Q,) -> (Q, D)).

        Between samples the curve is the exact solution of the discrete dynamics,
        x_k + dx_k t + u_k t^2 / 2 with t = s - s_k (the cubic Hermite interpolant of x and dx, which
        this quadratic satisfies); s is clamped to [s_0, s_{T-1}].
        """
        k, t, u = self._locate(s_query)
        return self.x[k] + self.dx[k] * t + 0.5 * u * t * t

    def tangent_at(self, s_query: float | np.ndarray) -> np.ndarray:
        """Tangents dx/ds (dimensionless) at arc lengths s_query, the derivative of :meth:`at`
        (dx_k + u_k t; clamped as :meth:`at`)."""
        k, t, u = self._locate(s_query)
        return self.dx[k] + u * t

    def _locate(self, s_query):
        """(sample index k, t = s - s_k, u_k) of clamped arc lengths."""
        sq = np.clip(np.asarray(s_query, dtype=float), self.s[0], self.s[-1])
        k = np.clip(np.searchsorted(self.s, sq, side="right") - 1, 0, self.s.size - 1)
        # A zero control after the last sample makes s_{T-1} (and beyond) return x_{T-1} exactly.
        u = np.vstack([self.u, np.zeros((1, self.u.shape[1]))])
        return k, (sq - self.s[k])[..., None], u[k]


@dataclass(frozen=True)
class _Problem:
    """The problem in dimensionless units (lengths divided by the length scale)."""

    a: np.ndarray        # (2D, 2D)
    b: np.ndarray        # (2D, D)
    q_w: np.ndarray      # (T, D, D) stage weights Sigma_k^-1 length_scale^2 ds~
    mu: np.ndarray       # (T, D) reference / length_scale
    r_w: np.ndarray      # (D, D) R ds~
    x0: np.ndarray       # (2D,) [x0 / length_scale, dx0]
    scale: float
    s: np.ndarray        # (T,) physical arc lengths (m)

    @property
    def dim(self) -> int:
        return self.mu.shape[1]

    def q_bar(self) -> np.ndarray:
        """(T, 2D, 2D) blkdiag(Q_k, 0): the tangent is not tracked."""
        t, d = self.mu.shape
        out = np.zeros((t, 2 * d, 2 * d))
        out[:, :d, :d] = self.q_w
        return out

    def result(self, xs: np.ndarray, us: np.ndarray, gains: np.ndarray) -> LQRResult:
        d, ell = self.dim, self.scale
        gains = gains.copy()
        gains[:, :, :d] /= ell ** 2
        gains[:, :, d:] /= ell
        return LQRResult(self.s, xs[:, :d] * ell, xs[:, d:].copy(), us / ell, gains)


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not (np.isfinite(value) and value > 0):
        raise InputError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def _problem(mu: Any, sigma: Any, ds: Any, R: Any, x0: Any, length_scale: Any,
             s0: Any) -> _Problem:
    mu = as_array("mu", mu, (None, None))
    t, d = mu.shape
    if t < 2 or d < 1:
        raise InputError(f"mu must have shape (T, D) with T >= 2 and D >= 1, got {mu.shape}")
    sigma = as_array("sigma", sigma, (t, d, d))
    ds = _positive("ds", ds)
    ell = _positive("length_scale", length_scale)
    s0 = float(as_array("s0", s0, ()))
    try:
        chol = np.linalg.cholesky(sigma)
    except np.linalg.LinAlgError:
        raise InputError("sigma must be symmetric positive definite at every step") from None
    # Q_k = Sigma_k^-1 = L^-T L^-1 from the Cholesky factor: symmetric and PSD by construction.
    l_inv = np.linalg.solve(chol, np.broadcast_to(np.eye(d), sigma.shape))
    q = np.swapaxes(l_inv, 1, 2) @ l_inv
    if np.ndim(R) == 0:
        r = _positive("R", R) * np.eye(d)
    else:
        r = as_array("R", R, (d, d))
        try:
            np.linalg.cholesky(r)
        except np.linalg.LinAlgError:
            raise InputError("R must be symmetric positive definite") from None
        if not np.allclose(r, r.T):
            raise InputError("R must be symmetric positive definite")
    if x0 is None:
        x0 = np.concatenate([mu[0], np.zeros(d)])
    x0 = as_array("x0", x0, (2 * d,))
    h = ds / ell
    eye, zero = np.eye(d), np.zeros((d, d))
    a = np.block([[eye, h * eye], [zero, eye]])
    b = np.vstack([0.5 * h * h * eye, h * eye])
    return _Problem(a, b, q * (ell ** 2 * h), mu / ell, r * h,
                    np.concatenate([x0[:d] / ell, x0[d:]]), ell, s0 + ds * np.arange(t))


def _rollout(p: _Problem, feedback: np.ndarray, feedforward: np.ndarray):
    """x_{k+1} = A x_k + B u_k with u_k = -K_k x_k + k_k."""
    t = p.mu.shape[0]
    xs = np.empty((t, 2 * p.dim))
    us = np.empty((t - 1, p.dim))
    xs[0] = p.x0
    for k in range(t - 1):
        us[k] = feedforward[k] - feedback[k] @ xs[k]
        xs[k + 1] = p.a @ xs[k] + p.b @ us[k]
    return xs, us


def dynamics(h, d: int) -> tuple[ca.SX, ca.SX]:
    """(A, B) of the double integrator in units of the length scale, step h = ds~ (symbolic:
    CasADi SX or MX, as h)."""
    kind = ca.MX if isinstance(h, ca.MX) else ca.SX
    eye, zero = kind.eye(d), kind.zeros(d, d)
    return ca.blockcat([[eye, h * eye], [zero, eye]]), ca.vertcat(0.5 * h * h * eye, h * eye)


def backward_stage(s_mat, v, a, b, r, q, q_mu):
    """One step of the backward recursion from (S_{k+1}, v_{k+1}) with stage weight Q_k (D, D) and
    Q_k mu_k (D,) (symbolic): returns (K_k, Kff_k v_{k+1}, S_k, v_k) as in :func:`lqr_track`.
    The one statement of the recursion, shared by this module and the compiled control step."""
    d = q.shape[0]
    zero = ca.SX.zeros(d, d)
    kff = ca.solve(b.T @ s_mat @ b + r, b.T)
    gain = kff @ s_mat @ a
    closed = a - b @ gain
    s_new = a.T @ s_mat @ closed + ca.blockcat([[q, zero], [zero, zero]])
    s_new = 0.5 * (s_new + s_new.T)
    v_new = closed.T @ v + ca.vertcat(q_mu, ca.SX.zeros(d))
    return gain, kff @ v, s_new, v_new


@lru_cache(maxsize=128)
def _riccati_function(t: int, d: int) -> ca.Function:
    """The finite-horizon recursion and rollout of :func:`lqr_track` for T = t, D = d as one
    compiled CasADi function, the same algebra step for step (a Python loop of small numpy
    products costs ~20 us per step in call overheads; this costs ~3 us). Built in ~1 ms per step.

    Inputs: q_w (T D D) the stage weights row by row, mu (T D), r_w (D D), x0 (2D,), h = ds~.
    Outputs (column-major): xs (2D, T), us (D, T - 1), gains (2D D, T - 1) (each gain column-major).
    """
    q_w, mu = ca.SX.sym("q_w", d * d, t), ca.SX.sym("mu", d, t)
    r_w, x0, h = ca.SX.sym("r_w", d * d), ca.SX.sym("x0", 2 * d), ca.SX.sym("h")
    a, b = dynamics(h, d)
    r = ca.reshape(r_w, d, d).T

    def weight(k: int) -> ca.SX:
        return ca.reshape(q_w[:, k], d, d).T

    q_last = weight(t - 1)
    s_mat = ca.blockcat([[q_last, ca.SX.zeros(d, d)], [ca.SX.zeros(d, d), ca.SX.zeros(d, d)]])
    v = ca.vertcat(q_last @ mu[:, t - 1], ca.SX.zeros(d))
    feedback, feedforward = [None] * (t - 1), [None] * (t - 1)
    for k in range(t - 2, -1, -1):
        q = weight(k)
        feedback[k], feedforward[k], s_mat, v = backward_stage(s_mat, v, a, b, r, q, q @ mu[:, k])
    xs, us = [x0], []
    for k in range(t - 1):
        us.append(feedforward[k] - feedback[k] @ xs[-1])
        xs.append(a @ xs[-1] + b @ us[-1])
    return ca.Function("riccati", [q_w, mu, r_w, x0, h],
                       [ca.densify(ca.horzcat(*xs)), ca.densify(ca.horzcat(*us)),
                        ca.densify(ca.horzcat(*[ca.vec(g) for g in feedback]))])


class _RiccatiEvaluator:
    """:func:`_riccati_function` for one (T, D), evaluated through buffers."""

    def __init__(self, t: int, d: int):
        self._fun = Buffered(_riccati_function(t, d))
        self.t, self.d = t, d

    def __call__(self, p: _Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t, d = self.t, self.d
        # h = ds~ is the (0, D) entry of A
        xs, us, gains = self._fun(p.q_w, p.mu, p.r_w, p.x0, p.a[0, d])
        return (xs.reshape(t, 2 * d).copy(), us.reshape(t - 1, d).copy(),
                gains.reshape(t - 1, 2 * d, d).transpose(0, 2, 1).copy())


_evaluators = threading.local()  # their buffers are per thread


def _riccati(p: _Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(xs, us, feedback gains) of the finite-horizon problem p, by the compiled recursion."""
    cache = _evaluators.__dict__
    key = p.mu.shape
    if key not in cache:
        cache[key] = _RiccatiEvaluator(*key)
    return cache[key](p)


def lqr_track(mu: np.ndarray, sigma: np.ndarray, ds: float, *, R: float | np.ndarray = 0.1,
              x0: np.ndarray | None = None, length_scale: float = 1.0,
              infinite_horizon: bool = False, s0: float = 0.0) -> LQRResult:
    """Smooth curve tracking a GMR reference along the arc length (paper eqs. 3-9).

    mu (T, D): reference positions (m) at s_k = s0 + k ds, k = 0..T-1 (eq. 5: the GMR mean);
    sigma (T, D, D): their covariances (m^2), Q_k = sigma_k^-1 (eq. 5, via Cholesky);
    ds: step in s (m); R: control weight, scalar (R I) or (D, D) SPD, dimensionless (paper: 0.1);
    x0 (2D,): initial state [position (m), tangent dx/ds] (default mu[0] with zero tangent; the
    controller passes the trocar point and the unit carrier axis); length_scale: the unit of length
    ell (m) in which R is dimensionless (the controller passes the module rest length L0).

    Cost minimised over u_0..u_{T-2}, with e_k = x_k - mu_k and x_0 fixed (its term is constant):

        J = sum_{k=0}^{T-1} e_k^T sigma_k^-1 e_k ds + ell^2 sum_{k=0}^{T-2} u_k^T R u_k ds,

    i.e. J / ell is eq. 3 written in units of ell (x~ = x/ell, s~ = s/ell, u~ = u ell,
    Q~ = Q ell^2) with every stage weighted by ds~: J/ell = sum e~^T Q~ e~ ds~ + sum u~^T R u~ ds~,
    a Riemann sum of the integral of (e~^T Q~ e~ + u~^T R u~) ds~, so halving ds barely changes the
    optimum, and R = 0.1 weighs a curvature of 1/ell against an error of one standard deviation.

    Finite horizon (default): backward Riccati recursion with feedforward (the
    discrete form of eqs. 6-8) with S_{T-1} = Qbar_{T-1}, v_{T-1} = Qbar_{T-1} mubar_{T-1},
    Kff = (B^T S B + R)^-1 B^T, K = Kff S A, S <- A^T S (A - B K) + Qbar, v <- (A - B K)^T v + Qbar mubar,
    u_k = -K_k X_k + Kff_k v_{k+1}, Qbar = blkdiag(Q, 0), then a forward rollout from x0.
    ``infinite_horizon=True`` (eq. 9): at each step solve the discrete algebraic Riccati equation
    for (A, B, Qbar_k, R) and apply the stationary gain towards [mu_k, 0] (no feedforward).
    """
    p = _problem(mu, sigma, ds, R, x0, length_scale, s0)
    if not infinite_horizon:
        return p.result(*_riccati(p))
    t, d = p.mu.shape
    bt = p.b.T
    feedback = np.empty((t - 1, d, 2 * d))
    feedforward = np.empty((t - 1, d))
    q_bar = p.q_bar()
    for k in range(t - 1):
        s_mat = solve_discrete_are(p.a, p.b, q_bar[k], p.r_w)
        gain = np.linalg.solve(bt @ s_mat @ p.b + p.r_w, bt @ s_mat @ p.a)
        feedback[k] = gain
        feedforward[k] = gain[:, :d] @ p.mu[k]
    xs, us = _rollout(p, feedback, feedforward)
    return p.result(xs, us, feedback)


def lqr_batch(mu: np.ndarray, sigma: np.ndarray, ds: float, *, R: float | np.ndarray = 0.1,
              x0: np.ndarray | None = None, length_scale: float = 1.0,
              s0: float = 0.0) -> LQRResult:
    """The finite-horizon problem of :func:`lqr_track` solved as one least-squares problem.

    With X = Sx X_0 + Su U stacking the states X_0..X_{T-1}:
    U = (Su^T Q Su + R)^-1 Su^T Q (mubar - Sx X_0), Q = blkdiag(Qbar_k), R = blkdiag(R ds~).
    O(T^3 D^3): a test oracle and a reference, not for the control loop. gains are zero (open loop).
    """
    p = _problem(mu, sigma, ds, R, x0, length_scale, s0)
    t, d = p.mu.shape
    n = 2 * d
    powers = [np.eye(n)]
    for _ in range(t - 1):
        powers.append(p.a @ powers[-1])
    sx = np.vstack(powers)
    su = np.zeros((t * n, (t - 1) * d))
    for row in range(1, t):
        for col in range(row):
            su[row * n:(row + 1) * n, col * d:(col + 1) * d] = powers[row - 1 - col] @ p.b
    q_bar = p.q_bar()
    q_big = np.zeros((t * n, t * n))
    target = np.zeros(t * n)
    for k in range(t):
        q_big[k * n:(k + 1) * n, k * n:(k + 1) * n] = q_bar[k]
        target[k * n:k * n + d] = p.mu[k]
    r_big = np.kron(np.eye(t - 1), p.r_w)
    weighted = su.T @ q_big
    u = solve(weighted @ su + r_big, weighted @ (target - sx @ p.x0), assume_a="pos")
    xs = (sx @ p.x0 + su @ u).reshape(t, n)
    return p.result(xs, u.reshape(t - 1, d), np.zeros((t - 1, d, n)))
