"""The oracle's NLP solved by a warm-started SQP (the oracle: :mod:`.oracle`). Units: m, rad."""
from __future__ import annotations

import casadi as ca
import daqp
import numpy as np

from ..compiled import Buffered

#: The warm SQP (WarmSQP): at most SQP_MAX_ITER iterations; done after a full step no longer than
#: SQP_STEP_TOL in the scaled variables (rad, and m / L0) that lands within SQP_VIOLATION_TOL of
#: every constraint (m, rad^2: IPOPT's constr_viol_tol above). SQP_CONVEX_FLOOR: the smallest
#: eigenvalue of its QPs' Hessian in the scaled variables, against the step weight's 2e-3.
SQP_MAX_ITER, SQP_STEP_TOL, SQP_VIOLATION_TOL, SQP_CONVEX_FLOOR = 12, 1e-9, 1e-10, 1e-6
#: Singular values of the equality rows' Jacobian (scaled variables) below this fraction of the
#: largest are rank deficiency, their directions dropped from the QP.
SQP_RANK_TOL = 1e-6
#: A module counts as outside the port (held straight) when more than this fraction of it is.
SQP_OUTSIDE_MIN = 1e-6
#: Halvings of the SQP's line search, and its Armijo coefficient on the l1 merit function.
SQP_BACKTRACKS, SQP_ARMIJO = 10, 1e-4
#: daqp's primal tolerance: its default (1e-6) would let a step overshoot a bound by that much.
QP_PRIMAL_TOL = 1e-11


class WarmSQP:
    """The oracle's NLP by sequential quadratic programming from a warm start: from one step to
    the next the solution moves little, so a few Newton steps on the KKT conditions reach it
    where IPOPT's barrier, which first pushes the warm start off its active bounds, took 10-40
    iterations. Each iteration solves the QP of the Lagrangian's Hessian (made positive definite
    by clipping its eigenvalues in scaled variables: the epigraph's rows curve the wrong way, and
    t has none) and the linearised constraints (daqp), then backtracks on the l1 merit function.
    ``derivatives``, ``values``: oracle_problem's; ``scale`` (n + 2,): the variables' scales to
    a common unit (1 for rad, 1 / L0 for m); ``bending`` (M, 2): the modules' bending in z."""

    def __init__(self, derivatives: ca.Function, values: ca.Function, lbg: np.ndarray, ubg: np.ndarray,
                 scale: np.ndarray, bending: np.ndarray):
        self._bending = np.asarray(bending, int)  # (M, 2): each module's bending in z
        self._derivatives, self._values = Buffered(derivatives), Buffered(values)
        self.lbg, self.ubg, self.scale = lbg, ubg, scale
        self._outer = np.outer(scale, scale)
        self._eq = lbg == ubg
        self._ineq = ~self._eq
        self.iterations = 0  # of the last solve
        self.failure = ""  # why the last failed solve failed

    def violation(self, g: np.ndarray) -> np.ndarray:
        """Each row's distance from its bounds (m, rad^2; 0 inside)."""
        return np.abs(g - np.clip(g, self.lbg, self.ubg))

    def solve(self, z: np.ndarray, lam: np.ndarray, p: np.ndarray, lbz: np.ndarray,
              ubz: np.ndarray, crossing: bool) -> tuple[np.ndarray, np.ndarray] | None:
        """(z, the constraints' multipliers) at a KKT point from the start z (within lbz, ubz)
        and multipliers lam (CasADi's sign: grad f + jac' lam = 0 on the rows); None when an
        iteration's QP fails, the line search stalls or SQP_MAX_ITER iterations do not converge.
        ``crossing``: whether the trocar's rows hold (a soft body crosses the port)."""
        n_z, big = len(z), 1e30
        z, lam, nu = z.copy(), lam.copy(), 0.0
        eq, ineq, scale = self._eq, self._ineq, self.scale
        n_eq = int(np.sum(eq))
        lam_qp = np.zeros(len(self.lbg))
        for self.iterations in range(1, SQP_MAX_ITER + 1):
            f, g, grad, jac, hess = self._derivatives(z, p, lam)
            f, jac, hess = float(f[0]), jac.reshape(n_z, -1).T, hess.reshape(n_z, n_z)
            w, v = np.linalg.eigh(hess / self._outer)
            hess = (v * np.maximum(w, SQP_CONVEX_FLOOR)) @ v.T * self._outer
            # The trocar's rows (the point s on the port, its distance along the body zero) say
            # that the body from the base to the port is as long as the straight line: every
            # module with a part outside is straight. That is a minimum of arc minus chord,
            # whose gradient vanishes: the QP cannot see it, and its steps bend those modules
            # and are cut down by the line search to nothing. Its implied rows, those modules'
            # bending held at zero, are linear: they go in with the equality rows.
            held = self._bending[np.arange(len(self._bending)) < z[-1] - SQP_OUTSIDE_MIN].ravel() if crossing \
                else self._bending[:0].ravel()
            implied = np.zeros((len(held), n_z))
            implied[np.arange(len(held)), held] = 1.0
            # the equality rows on their range only: the trocar's four rows are one short of
            # independent when the body is straight at the port, and all zero outside it;
            # linearised, such rows contradict each other by rounding and the QP is infeasible
            u, sv, vt = np.linalg.svd(np.vstack([jac[eq], implied]) / scale, full_matrices=False)
            rank = int(np.sum(sv > SQP_RANK_TOL * sv[0]))
            u = u[:, :rank]
            rows = np.vstack([sv[:rank, None] * vt[:rank] * scale, jac[ineq]])
            target = -u.T @ np.concatenate([g[eq], z[held]])
            upper = np.concatenate([ubz - z, target, self.ubg[ineq] - g[ineq]])
            lower = np.concatenate([lbz - z, target, self.lbg[ineq] - g[ineq]])
            sense = np.zeros(len(upper), dtype=np.intc)
            sense[n_z:n_z + rank] = 5  # equality rows: active and immutable
            d, _, flag, info = daqp.solve(hess, grad.copy(), rows, np.clip(upper, -big, big),
                                          np.clip(lower, -big, big), sense, primal_tol=QP_PRIMAL_TOL)
            if flag < 1 or not np.all(np.isfinite(d)):
                self.failure = f"qp exitflag {flag}"
                return None
            multipliers = np.asarray(info["lam"])[n_z:]
            lam_qp[eq] = (u @ multipliers[:rank])[:n_eq]
            lam_qp[ineq] = multipliers[rank:]
            if (np.max(np.abs(d * self.scale)) <= SQP_STEP_TOL
                    and np.max(self.violation(g), initial=0.0) <= SQP_VIOLATION_TOL):
                # a KKT point: the step is rounding, which the merit function can no longer see
                return np.clip(z + d, lbz, ubz), lam_qp.copy()
            # the l1 merit's penalty must exceed every multiplier for the QP's step to descend on it
            nu = max(nu, 1.1 * float(np.max(np.abs(lam_qp), initial=0.0)))
            infeasible = float(np.sum(self.violation(g)))
            merit, slope = f + nu * infeasible, float(grad @ d) - nu * infeasible
            alpha = 1.0
            for _ in range(SQP_BACKTRACKS):
                f_new, g_new = self._values(z + alpha * d, p)
                if f_new[0] + nu * np.sum(self.violation(g_new)) <= merit + SQP_ARMIJO * alpha * slope:
                    break
                alpha *= 0.5
            else:
                self.failure = "line search"
                return None
            z = np.clip(z + alpha * d, lbz, ubz)
            lam += alpha * (lam_qp - lam)
        self.failure = "iterations"
        return None
