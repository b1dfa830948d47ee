"""The QP's backends: daqp called directly, the others through qpsolvers, their answers refined
on the active set they found, and every answer checked against the problem's rows (1e-10, in the
rows' units: m or rad) before a step accepts it.
"""
from __future__ import annotations

import importlib.util
import warnings

import numpy as np

from ..errors import SolverError
from .qp import QPProblem


#: Tolerances that make the iterative backends accurate enough for hard limits: their defaults
#: (1e-3 to 1e-6) leave rows broken by more than a hard limit allows.
SOLVER_OPTIONS: dict[str, dict] = {
    "osqp": dict(eps_abs=1e-9, eps_rel=1e-9, polishing=True, max_iter=50000, verbose=False,
                 raise_error=False),
    "clarabel": dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, verbose=False),
    "piqp": dict(eps_abs=1e-10, eps_rel=1e-10, verbose=False),
    "proxqp": dict(eps_abs=1e-10, eps_rel=0.0, verbose=False),
}


#: Backends whose Python module has the backend's name: found installed without importing
#: qpsolvers (which imports every backend it finds: ~70 ms and ~8 MB a process).
SAME_MODULE = ("daqp", "quadprog", "clarabel", "osqp", "piqp", "ecos", "scs", "cvxopt", "qpalm")


def check_solver(name: str) -> None:
    """Raise SolverError unless ``name`` is an installed qpsolvers backend."""
    if name in SAME_MODULE and importlib.util.find_spec(name) is not None:
        return
    import qpsolvers

    if name not in qpsolvers.available_solvers:
        raise SolverError(f"QP solver {name!r} is not installed; installed: "
                          f"{', '.join(sorted(qpsolvers.available_solvers))}")


def _solve_daqp(problem: QPProblem) -> np.ndarray | None:
    """daqp called directly: equality rows get both bounds equal to b. (The qpsolvers 4.13 wrapper
    leaves their lower bound at -1e30, and daqp then reports some feasible problems infeasible.)"""
    import daqp

    n_box, n_in = len(problem.lb), len(problem.h)
    n_rows = n_box + n_in + len(problem.b)
    big = 1e30
    upper, lower = np.empty(n_rows), np.empty(n_rows)
    np.minimum(problem.ub, big, out=upper[:n_box])
    np.maximum(problem.lb, -big, out=lower[:n_box])
    upper[n_box:n_box + n_in] = problem.h
    lower[n_box:n_box + n_in] = -big
    upper[n_box + n_in:] = lower[n_box + n_in:] = problem.b
    sense = np.zeros(n_rows, dtype=np.intc)
    sense[n_box + n_in:] = 5  # active + immutable: equality
    rows = problem.stacked
    if (rows is None or problem.G.base is not rows or problem.A.base is not rows
            or len(problem.G) + len(problem.A) != len(rows) or problem.G.shape[1] != rows.shape[1]):
        # not build_qp's stacking (or G or A replaced since)
        rows = np.vstack([problem.G, problem.A])
    # primal_tol: daqp's default (1e-6) lets a step overshoot a bound by up to that much
    x, _, exitflag, _ = daqp.solve(problem.P, problem.c, rows, upper, lower, sense, primal_tol=1e-11)
    return x if exitflag > 0 else None


def _refine(problem: QPProblem, x: np.ndarray, guess_tol: float = 1e-6) -> np.ndarray | None:
    """Exact solution on the active set that an iterative backend found: variables at a bound
    are fixed there, and the equality-constrained QP of the binding rows (within ``guess_tol``)
    is solved for the others. Interior-point and ADMM answers are only accurate to their
    tolerance; hard limits at 1e-9 need the vertex itself. None if the guessed active set is not
    optimal (a multiplier of the wrong sign)."""
    act = problem.G @ x >= problem.h - guess_tol
    at_lb = x <= problem.lb + guess_tol
    at_ub = (x >= problem.ub - guess_tol) & ~at_lb
    fixed = at_lb | at_ub
    free = ~fixed
    out = np.where(at_lb, problem.lb, np.where(at_ub, problem.ub, 0.0))
    c_all = np.vstack([problem.A, problem.G[act]])
    d_all = np.concatenate([problem.b, problem.h[act]]) - c_all[:, fixed] @ out[fixed]
    c_mat = c_all[:, free]
    p_ff = problem.P[np.ix_(free, free)]
    grad = problem.c[free] + problem.P[np.ix_(free, fixed)] @ out[fixed]
    m = len(d_all)
    kkt = np.block([[p_ff, c_mat.T], [c_mat, np.zeros((m, m))]])
    sol = np.linalg.lstsq(kkt, np.concatenate([-grad, d_all]), rcond=None)[0]
    x_free = sol[:free.sum()]
    x_free += np.linalg.lstsq(c_mat, d_all - c_mat @ x_free, rcond=None)[0]  # rows exact
    out[free] = x_free
    # multipliers: rows of G push with mu >= 0; a variable at its upper bound needs a
    # non-positive reduced gradient, one at its lower bound a non-negative one
    mu = sol[free.sum() + len(problem.b):]
    reduced = problem.P @ out + problem.c + c_all.T @ sol[free.sum():]
    scale = max(1.0, float(np.max(np.abs(sol[free.sum():]), initial=0.0)))
    if (np.min(mu, initial=0.0) < -1e-9 * scale or np.any(reduced[at_lb] < -1e-9 * scale)
            or np.any(reduced[at_ub] > 1e-9 * scale)):
        return None
    return out


def _polish(problem: QPProblem, x: np.ndarray) -> np.ndarray:
    """The exact active-set solution near x, or x itself when no guess of the active set works."""
    # the looser the iterate, the wider the band in which constraints count as binding
    for guess in (1e-7, 1e-6, 1e-5, 1e-4):
        refined = _refine(problem, x, guess)
        if refined is not None and _feasible(problem, refined, 1e-10):
            return refined
    return x


def _feasible(problem: QPProblem, x: np.ndarray, tol: float) -> bool:
    # array methods, not np.all / np.max: this runs on every accepted step; a row's largest
    # residual <= tol is every residual <= tol (and NaN fails both)
    if not np.isfinite(x).all():
        return False
    if len(problem.h) and not (problem.G.dot(x) - problem.h).max() <= tol:
        return False
    if len(problem.b) and not np.abs(problem.A.dot(x) - problem.b).max() <= tol:
        return False
    return bool((x >= problem.lb - tol).all() and (x <= problem.ub + tol).all())


def solve_qp(problem: QPProblem, solver: str) -> np.ndarray | None:
    """Solve ``problem`` with a backend (daqp directly, the others through qpsolvers, then refined
    on their active set); None when it reports no (finite) solution or the answer breaks a
    constraint by more than 1e-10 (in the constraint's units: m or rad), so that every accepted
    step meets the 1e-9 contract."""
    try:
        if solver == "daqp":
            x = _solve_daqp(problem)
        else:
            import qpsolvers  # (the backends but daqp: imported when first asked)
            from scipy import sparse

            matrices = [problem.P, problem.G, problem.A]
            if solver not in qpsolvers.dense_solvers:  # what these backends take natively
                matrices = [sparse.csc_matrix(m) for m in matrices]
            qp = qpsolvers.Problem(matrices[0], problem.c, matrices[1], problem.h, matrices[2],
                                   problem.b, problem.lb, problem.ub)
            with warnings.catch_warnings():
                # a backend's "infeasible" / "iteration limit" notice: the caller is told by the
                # return value and reports it in StepResult.status
                warnings.simplefilter("ignore", UserWarning)
                # an iterate that stopped at its iteration limit may still sit on the right active set
                x = qpsolvers.solve_problem(qp, solver=solver, **SOLVER_OPTIONS.get(solver, {})).x
            if x is not None and np.all(np.isfinite(x)):
                x = _polish(problem, x)
    except Exception:  # a backend that raises on an infeasible problem means "no solution"
        return None
    if x is None or not _feasible(problem, x, 1e-10):
        return None
    return x
