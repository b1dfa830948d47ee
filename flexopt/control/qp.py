"""The prioritized body QP: built as plain matrices (inspectable, testable), solved by qpsolvers.

Variables x = [dq (n_dof), t (tube slacks, one per tube row)] and, in the tip-scaling stage, alpha.

    minimise   ||A dq - b||^2 / L0^2 + tube_weight (sum t + sum t^2) [+ soft trocar rows in A, b]
    subject to J_tip dq = alpha v dt                   tip task (alpha = 1 unless infeasible)
               N' (P_t + Jt dq) = 0                    trocar (hard, or a row of A when relaxed)
               lb <= dq <= ub, G dq <= h               box, rate, bending and tilt limits
               m_i + g_i' J_i dq <= tube_bound + t_i   linearised Mahalanobis tube, t >= 0

where A, b stack the body tracking rows (paper eq. 11, Algorithm 3, weighted by the covariance
weight), the follow-the-leader rows, the length task dL ~ gain dt (L_nominal - L) and the damping
D dq ~ 0 (see least_squares_rows). Units: rows of A in m.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import qpsolvers
from scipy import sparse

from ..errors import SolverError
from .limits import StepLimits
from .targets import BodyTargets
from .trocar import TrocarTask


@dataclass
class QPProblem:
    """min 1/2 x'Px + c'x s.t. Gx <= h, Ax = b, lb <= x <= ub; plus what the rows mean."""

    P: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    n_dq: int
    cost_rows: tuple[np.ndarray, np.ndarray]  # (A_ls, b_ls): the least-squares part of the cost on dq
    g_names: list[str] = field(default_factory=list)
    tube_points: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    alpha_index: int | None = None


def least_squares_rows(targets: BodyTargets, n_dof: int, length_idx: np.ndarray, length_task: np.ndarray,
                       length_weight: float, damping_scale: np.ndarray, damping: float,
                       gain_dt: float, lateral_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows (A, b) of ||A dq - b||^2, in m:

    - body tracking, sqrt(w_i) (J_i dq - gain dt e_i): the full pull toward the target outside
      the learned variability, none inside it (the minimal intervention principle);
    - follow the leader, sqrt(lateral_weight) (I - t_i t_i') J_i dq ~ 0: inside its tube a body
      point may slide along its own backbone but not sweep sideways, so the body retraces its
      path, into the patient as out of it, instead of folding (t_i the unit tangent);
    - module lengths toward nominal, and damping of D dq.
    """
    w = np.sqrt(targets.weight)[:, None, None]
    rows = [(w * targets.J).reshape(-1, n_dof)]
    rhs = [(w[:, :, 0] * gain_dt * targets.error).reshape(-1)]
    if lateral_weight > 0:
        t = targets.tangent
        lateral = np.eye(3)[None] - t[:, :, None] * t[:, None, :]
        rows.append(np.sqrt(lateral_weight) * (lateral @ targets.J).reshape(-1, n_dof))
        rhs.append(np.zeros(3 * len(t)))
    if length_weight > 0:
        sel = np.zeros((len(length_idx), n_dof))
        sel[np.arange(len(length_idx)), length_idx] = 1.0
        rows.append(np.sqrt(length_weight) * sel)
        rhs.append(np.sqrt(length_weight) * length_task)
    if damping > 0:
        rows.append(np.sqrt(damping) * np.diag(damping_scale))
        rhs.append(np.zeros(n_dof))
    return np.vstack(rows), np.concatenate(rhs)


def tube_rows(targets: BodyTargets, tube_bound: float) -> tuple[np.ndarray, np.ndarray]:
    """The linearised tube of every controlled point, (G (N, n_dof), h (N,)) with
    G_i dq <= h_i meaning m_i + g_i' J_i dq <= tube_bound, g_i = dm_i/dP_i = -Sigma_i^-1 e_i / m_i
    (m_i the Mahalanobis distance of the point from its target, e_i = target - P_i)."""
    white = np.linalg.solve(targets.covariance, targets.error[..., None])[..., 0]
    grad = -white / np.maximum(targets.mahalanobis, 1e-300)[:, None]
    return np.einsum("ni,nij->nj", grad, targets.J), tube_bound - targets.mahalanobis


def build_qp(cost_rows: tuple[np.ndarray, np.ndarray], tip_jacobian: np.ndarray, tip_step: np.ndarray, limits: StepLimits, targets: BodyTargets,
             tube: tuple[np.ndarray, np.ndarray], trocar: TrocarTask | None, *,
             trocar_hard: bool, trocar_weight: float, tube_bound: float, tube_weight: float,
             length_unit: float, scale_tip: bool = False, tip_scale: float = 1.0) -> QPProblem:
    """Assemble the QP of one control step (no solving): see the module docstring.

    ``cost_rows`` (A, b) give the least-squares cost; ``tube`` the tube rows of every controlled point (:func:`tube_rows`), of which those near or
    beyond their bound enter the QP. The least-squares cost is divided by ``length_unit``^2 (m^2;
    the controller passes L0) so that the Hessian is O(1) and the relative weights (trocar, tube)
    are dimensionless: this keeps the problem well conditioned for every backend. ``scale_tip``
    adds the variable alpha in [0, 1] (J_tip dq = alpha v dt) and makes (1 - alpha)^2 dominate
    the rest of the cost, scaled by 1e-6: the first stage of the lexicographic fallback. Otherwise
    the tip row uses ``tip_scale``.
    """
    a_ls, b_ls = cost_rows
    ata, atb = a_ls.T @ a_ls, a_ls.T @ b_ls
    n = ata.shape[0]
    if trocar is not None and not trocar_hard:
        # the rows sqrt(w) (Jt dq + offset) ~ 0 appended to the cost
        ata = ata + trocar_weight * trocar.jacobian.T @ trocar.jacobian
        atb = atb - trocar_weight * trocar.jacobian.T @ trocar.offset
    # tube rows where a point is near or beyond its bound (the linearisation is meaningful there)
    tube_pts = np.zeros(0, int)
    if tube_bound > 0:
        tube_pts = np.flatnonzero((targets.mahalanobis >= 0.5 * tube_bound) & (targets.delta > 0))
    n_t = len(tube_pts)
    n_x = n + n_t + (1 if scale_tip else 0)
    unit2 = length_unit ** 2
    g_names = list(limits.names) + [f"tube{i}" for i in tube_pts]
    if n_x == n:  # the usual step: no slack, no alpha; the limits as they are
        P, c, G, h = (2.0 / unit2) * ata, (-2.0 / unit2) * atb, limits.G, limits.h
        a_eq = tip_jacobian.copy()
    else:
        P = np.zeros((n_x, n_x))
        c = np.zeros(n_x)
        P[:n, :n] = 2.0 / unit2 * ata
        c[:n] = -2.0 / unit2 * atb
        P[n:n + n_t, n:n + n_t] = 2.0 * tube_weight * np.eye(n_t)
        c[n:n + n_t] = tube_weight
        # inequalities: the limits, then one tube row per point with its slack
        G = np.zeros((len(limits.h) + n_t, n_x))
        G[:len(limits.h), :n] = limits.G
        G[len(limits.h):, :n] = tube[0][tube_pts]
        G[len(limits.h) + np.arange(n_t), n + np.arange(n_t)] = -1.0
        h = np.concatenate([limits.h, tube[1][tube_pts]])
        a_eq = np.zeros((3, n_x))
        a_eq[:, :n] = tip_jacobian
    # equalities
    b_eq = np.zeros(3)
    alpha_index = None
    if scale_tip:
        alpha_index = n_x - 1
        a_eq[:, alpha_index] = -tip_step
        P *= 1e-6
        c *= 1e-6
        P[alpha_index, alpha_index] = 2.0
        c[alpha_index] = -2.0
    else:
        b_eq = tip_scale * tip_step
    if trocar is not None and trocar_hard:
        # rows scaled to unit norm: near the base of module 1 the port point barely moves
        # (rows of 1e-7 m/rad), and a solver's tolerance on such a row is no tolerance at all;
        # a row that nothing moves and that holds already (0 = 0) is left out
        norms = np.linalg.norm(trocar.jacobian, axis=1)
        keep = (norms > 1e-12) | (np.abs(trocar.offset) > 1e-12)
        scale = 1.0 / np.maximum(norms[keep], 1e-12)
        extra = np.zeros((int(keep.sum()), n_x))
        extra[:, :n] = scale[:, None] * trocar.jacobian[keep]
        a_eq = np.vstack([a_eq, extra])
        b_eq = np.concatenate([b_eq, -scale * trocar.offset[keep]])
    lb, ub = limits.lb, limits.ub
    if n_x > n:
        lb = np.concatenate([lb, np.zeros(n_t), [0.0] if scale_tip else []])
        ub = np.concatenate([ub, np.full(n_t, np.inf), [1.0] if scale_tip else []])
    return QPProblem(P, c, G, h, a_eq, b_eq, lb, ub, n, (cost_rows[0], cost_rows[1]), g_names,
                     tube_pts, alpha_index)


#: Tolerances that make the iterative backends accurate enough for hard limits (reference notes §5).
SOLVER_OPTIONS: dict[str, dict] = {
    "osqp": dict(eps_abs=1e-9, eps_rel=1e-9, polishing=True, max_iter=50000, verbose=False,
                 raise_error=False),
    "clarabel": dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, verbose=False),
    "piqp": dict(eps_abs=1e-10, eps_rel=1e-10, verbose=False),
    "proxqp": dict(eps_abs=1e-10, eps_rel=0.0, verbose=False),
}


def check_solver(name: str) -> None:
    """Raise SolverError unless ``name`` is an installed qpsolvers backend."""
    if name not in qpsolvers.available_solvers:
        raise SolverError(f"QP solver {name!r} is not installed; installed: "
                          f"{', '.join(sorted(qpsolvers.available_solvers))}")


def _solve_daqp(problem: QPProblem) -> np.ndarray | None:
    """daqp called directly: equality rows get both bounds equal to b. (The qpsolvers 4.13 wrapper
    leaves their lower bound at -1e30, and daqp then reports some feasible problems infeasible.)"""
    import daqp

    n_box, n_in = len(problem.lb), len(problem.h)
    big = 1e30
    upper = np.concatenate([np.minimum(problem.ub, big), problem.h, problem.b])
    lower = np.concatenate([np.maximum(problem.lb, -big), np.full(n_in, -big), problem.b])
    sense = np.zeros(len(upper), dtype=np.intc)
    sense[n_box + n_in:] = 5  # active + immutable: equality
    # primal_tol: daqp's default (1e-6) lets a step overshoot a bound by up to that much
    x, _, exitflag, _ = daqp.solve(problem.P, problem.c, np.vstack([problem.G, problem.A]),
                                   upper, lower, sense, primal_tol=1e-11)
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
    # array methods, not np.all / np.max: this runs on every accepted step
    return bool(np.isfinite(x).all() and (problem.G @ x - problem.h <= tol).all()
                and (np.abs(problem.A @ x - problem.b) <= tol).all()
                and (x >= problem.lb - tol).all() and (x <= problem.ub + tol).all())


def solve_qp(problem: QPProblem, solver: str) -> np.ndarray | None:
    """Solve ``problem`` with a backend (daqp directly, the others through qpsolvers, then refined
    on their active set); None when it reports no (finite) solution or the answer breaks a
    constraint by more than 1e-10 (in the constraint's units: m or rad), so that every accepted
    step meets the 1e-9 contract."""
    try:
        if solver == "daqp":
            x = _solve_daqp(problem)
        else:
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
