"""The prioritized body QP: stacked from the named rows of the step function (inspectable,
testable), solved by qpsolvers' backends.

Variables x = [dq (n_dof), slacks of the slacked rows (explored space, forbidden zones, tube,
relaxed user limits), alpha (when the tip is scaled)]; :attr:`QPProblem.blocks` names them.

    minimise   sum_k w_k ||A_k dq - b_k||^2 / L0^2 + sum over slacked blocks w (sum t + sum t^2) [+ relaxed rows]
    subject to J_tip dq = alpha v dt                   tip task (alpha = 1 unless scaled)
               N' (P_t + Jt dq) = 0                    trocar (hard, or a penalty when relaxed)
               |t' (P_t + Jt dq)| <= trocar_slip + t   the port point's slip (m), t >= 0, with the trocar
               lb <= dq <= ub, G dq <= h               step bounds, tilt, bending, user limits
               n_i' J_i dq <= delta - d_i + t_i        explored-space rule (m), t >= 0
               -g_i' J_i dq <= s_i - r + t_i           forbidden zones (m), t >= 0
               m_i + g_i' J_i dq <= tube_bound + t_i   linearised Mahalanobis tube, t >= 0

What goes where is :mod:`flexopt.control.priorities`; this module only stacks. The least-squares
cost is divided by L0^2 (m^2) so that the Hessian is O(1) and the relative weights are
dimensionless: this keeps the problem well conditioned for every backend.
"""
from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import qpsolvers
from scipy import sparse

from ..errors import SolverError
from .priorities import RELAXED_WEIGHT, SHARED_SLACK, SLACKED, Attempt, weight_value
from .limits.points import PointRows
from .targets import BodyTargets


@dataclass
class QPProblem:
    """min 1/2 x'Px + c'x s.t. Gx <= h, Ax = b, lb <= x <= ub; plus what the rows mean.

    blocks: slices of x by name ("dq", "tube", "user" slacks, "alpha"); eq_rows and g_rows:
    slices of the rows of A and G by name ("tip", "orientation", "trocar"; "tilt", "bending", "tube", "user");
    g_names: the limit each row of G belongs to; cost_rows: the soft level's stacked rows (A, b)
    in m; tube_points: the controlled points whose tube row is in; user_names: the user limits'
    names, one per row of the "user" block; targets: the body targets of the step; cost_blocks:
    the rows of each soft task in cost_rows (by the names of priorities.SOFT)."""

    P: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    n_dq: int
    blocks: dict[str, slice]
    eq_rows: dict[str, slice]
    g_rows: dict[str, slice]
    g_names: list[str]
    cost_rows: tuple[np.ndarray, np.ndarray]
    tube_points: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    user_names: list[str] = field(default_factory=list)
    targets: BodyTargets | None = None
    cost_blocks: dict[str, slice] = field(default_factory=dict)
    #: [G; A] as one matrix, G and A its views (build_qp): what daqp takes, without a copy
    stacked: np.ndarray | None = field(default=None, repr=False)

    @property
    def hard_rows(self) -> slice:
        """The rows of G without a slack (the polygons and the user limits): a leading block."""
        starts = [self.g_rows[name].start for name in SLACKED if name in self.g_rows]
        return slice(0, min(starts, default=len(self.h)))

    @property
    def alpha_index(self) -> int | None:
        """Index of alpha in x, or None when the tip is not scaled."""
        block = self.blocks.get("alpha")
        return None if block is None else block.start


def _slices(pieces: list[tuple[str, np.ndarray, np.ndarray]]) -> tuple[dict[str, slice], int]:
    """The rows of each named piece (name, A, b) when they are stacked, and their total."""
    slices, start = {}, 0
    for name, a, _ in pieces:
        slices[name] = slice(start, start + len(a))
        start += len(a)
    return slices, start


def _extended(a: np.ndarray, size: int, fill: float) -> np.ndarray:
    """``a`` followed by ``fill`` up to ``size`` entries."""
    out = np.empty(size)
    out[:len(a)] = a
    out[len(a):] = fill
    return out


def build_qp(rows: Mapping[str, np.ndarray], layout, *, crossing: bool, attempt: Attempt, settings,
             length_unit: float, user: list[tuple[str, np.ndarray, np.ndarray]] = (),
             tip_scale: float = 1.0, targets: BodyTargets | None = None,
             points: Mapping[str, PointRows] | None = None, orientation: str | None = None,
             orientation_hard: bool = True, costs: list[tuple[str, np.ndarray, np.ndarray, float]] = ()) -> QPProblem:
    """Assemble the QP of one control step from the step function's named ``rows`` (no solving):
    see the module docstring. ``layout``: where the stacked rows come from (stepfunction.RowLayout);
    ``crossing``: a soft body crosses the port (the trocar rows apply);
    ``attempt``: what the hard level relaxes and whether the tip is scaled (priorities.FALLBACK);
    ``user``: the user limits' rows (name, G, h); ``points``: the point limits' rows by name
    ("explored", "forbidden": limits.points); ``tip_scale``: the executed fraction of the tip
    command when it is not a variable; ``orientation``: the orientation task of the step's
    command ("direction", "orientation"; priorities.ORIENTATION) or None, hard with the tip when
    ``orientation_hard`` and the attempt does not relax it, else a penalty of weight
    orientation_weight on its rows times L0; ``costs``: the user tasks' soft rows (name, A, b in
    m, weight), added to the least squares. The tip-scaling stage adds alpha in [0, 1]
    (J_tip dq = alpha v dt) and makes (1 - alpha)^2 dominate the rest of the cost, scaled by 1e-6:
    the first stage of the lexicographic fallback."""
    lb, ub = rows["bounds.lb"], rows["bounds.ub"]
    n = len(lb)
    unit2 = length_unit ** 2
    a_ls, b_ls = rows["cost.A"], rows["cost.b"]
    a_lt = a_ls.T
    hess, grad = a_lt.dot(a_ls), a_lt.dot(b_ls)  # (ndarray.dot: matmul's numbers, less overhead)
    if crossing and "trocar" in attempt.relax:
        w = weight_value(RELAXED_WEIGHT["trocar"], settings)
        a_t, b_t = rows["trocar.A"], rows["trocar.b"]
        hess, grad = hess + w * a_t.T @ a_t, grad + w * a_t.T @ b_t
    for _, a_u, b_u, w in costs:
        hess, grad = hess + w * a_u.T @ a_u, grad + w * a_u.T @ b_u
    orientation_rows = None
    if orientation is not None:
        a_o, b_o = rows[f"{orientation}.A"], rows[f"{orientation}.b"]
        if orientation_hard and "orientation" not in attempt.relax:
            orientation_rows = (a_o, b_o)
        else:  # rows in rad: times L0, in m as the rest of the cost
            w = weight_value(RELAXED_WEIGHT["orientation"], settings) * unit2
            hess, grad = hess + w * a_o.T @ a_o, grad + w * a_o.T @ b_o
    # inequalities: the polygons and the user limits (the hard rows), then the slacked rows (last:
    # the hard rows are then a leading block of G)
    pieces = [("hard", rows["hard.G"], rows["hard.h"])]
    names = list(layout.hard_names)
    user_names = [name for name, g, _ in user for _ in range(len(g))]
    if user_names:
        pieces.append(("user", np.vstack([g for _, g, _ in user]), np.concatenate([h for _, _, h in user])))
        names += user_names
    # the slacked rows last, in the order of priorities.SLACKED: (name, rows, weight, unit)
    tube_pts = (rows["tube.active"] > 0.5).nonzero()[0]
    slacked = []
    for name, weight in SLACKED.items():
        labels = None  # the tube's rows are named by point, the others by their block
        if name == "tube":  # the rows near their bound only
            if not len(tube_pts):
                continue
            g, h_rows, unit = rows["tube.G"][tube_pts], rows["tube.h"][tube_pts], 1.0
            labels = [f"tube{i}" for i in tube_pts]
        elif name == "trocar_slip":  # with the trocar, while it is hard (tasks.trocar)
            if not crossing or "trocar" in attempt.relax:
                continue
            g, h_rows, unit = rows["trocar.slip.G"], rows["trocar.slip.h"], length_unit
            # the rows can bind only where the step's first-order reach takes the slide to its
            # bound (a straight body outside has a row of 0): elsewhere their slack and the
            # least-slack pass cost about 3 % of the step (benchmarks/ab.py) for nothing
            if h_rows.min() > np.abs(g[0]).dot(np.maximum(-lb, ub)):
                continue
        elif points and name in points and len(points[name].h):
            g, h_rows, unit = points[name].G, points[name].h, length_unit  # (rows' points: .points)
        else:
            continue
        if len(h_rows):
            pieces.append((name, g, h_rows))
            names += labels or [name] * len(h_rows)
            count = 1 if name in SHARED_SLACK else len(h_rows)
            slacked.append((name, count, weight_value(weight, settings) / unit, unit))
    # the inequality rows and then the equality rows are written into one matrix [G; A] (as the
    # solver takes them; G and A are views of it): one allocation, the slacks' columns included
    piece_rows, n_g = _slices(pieces)
    g_rows = dict(piece_rows)
    h = np.concatenate([b for _, _, b in pieces]) if len(pieces) > 1 else pieces[0][2].copy()
    del g_rows["hard"]
    g_rows.update(layout.hard_blocks)  # the built-in limits within it, by name
    # variables: dq, then the slacks of the slacked blocks, then alpha
    if "user" in attempt.relax and user_names:
        w = weight_value(RELAXED_WEIGHT["user"], settings) / length_unit  # per L0 of the rows
        # breaking a user limit costs more than scaling the tip: exempt from the 1e-6 below (a
        # micrometre of it already outweighs the whole of alpha's term; a weight 1e6 times more
        # made P's diagonal 1e15 and every backend failed on problems an LP finds feasible)
        slacked.append(("user", len(user_names), w, length_unit))
    blocks, start = {"dq": slice(0, n)}, n
    for name, count, _, _ in slacked:
        if count:
            blocks[name] = slice(start, start + count)
            start += count
    if attempt.scale_tip:
        blocks["alpha"] = slice(start, start + 1)
        start += 1
    n_x = start
    P, c = np.zeros((n_x, n_x)), np.zeros(n_x)  # room for the slacks and alpha
    np.multiply(hess, 2.0 / unit2, out=P[:n, :n])
    np.multiply(grad, -2.0 / unit2, out=c[:n])
    if n_x > n:  # the slacks and alpha from 0, unbounded above (alpha's 1 is set below)
        lb, ub = _extended(lb, n_x, 0.0), _extended(ub, n_x, np.inf)
    # equalities: the tip, then the orientation while it is hard, then the trocar while it is hard
    b_tip = rows["tip.b"]
    eq = [("tip", rows["tip.A"], b_tip if attempt.scale_tip else tip_scale * b_tip)]
    if orientation_rows is not None:
        eq.append(("orientation",) + orientation_rows)
    if crossing and "trocar" not in attempt.relax:
        # rows scaled to unit norm: near the base of module 1 the port point barely moves
        # (rows of 1e-7 m/rad), and a solver's tolerance on such a row is no tolerance at all;
        # a row that nothing moves and that holds already (0 = 0) is left out
        a_t, b_t, norms = rows["trocar.A_unit"], rows["trocar.b_unit"], rows["trocar.norms"]
        if norms.min() <= 1e-12:
            keep = (norms > 1e-12) | (np.abs(rows["trocar.b"]) > 1e-12)
            a_t, b_t = a_t[keep], b_t[keep]
        eq.append(("trocar", a_t, b_t))
    eq_rows, n_eq = _slices(eq)
    stacked = np.zeros((n_g + n_eq, n_x))
    for rows_of, (_, a, _) in zip(piece_rows.values(), pieces):
        stacked[rows_of, :a.shape[1]] = a
    for rows_of, (_, a, _) in zip(eq_rows.values(), eq):
        stacked[n_g + rows_of.start:n_g + rows_of.stop, :a.shape[1]] = a
    G, a_eq = stacked[:n_g], stacked[n_g:]
    b_eq = np.concatenate([b for _, _, b in eq])
    for name, count, w, unit in slacked:
        if name in blocks:
            block, rows_of = blocks[name], g_rows[name]
            P.flat[block.start * (n_x + 1):block.stop * (n_x + 1):n_x + 1] = 2.0 * w / unit  # its diagonal
            c[block] = w
            # one slack per row, or one for the whole block (its largest violation)
            if count > 1:
                G[np.arange(rows_of.start, rows_of.stop), np.arange(block.start, block.stop)] = -1.0
            else:
                G[rows_of, block.start] = -1.0
    if attempt.scale_tip:
        alpha = blocks["alpha"].start
        a_eq[eq_rows["tip"], alpha] = -b_tip
        b_eq[eq_rows["tip"]] = 0.0
        # keeping a limit's rows costs more than scaling the tip: the slacks of the limits on
        # places (user limits, explored space, forbidden zones, the port) are exempt from the 1e-6
        scaled = np.ones(n_x, bool)
        for name in ("user", "explored", "forbidden", "trocar_slip"):
            if name in blocks:
                scaled[blocks[name]] = False
        P[np.ix_(scaled, scaled)] *= 1e-6
        c[scaled] *= 1e-6
        P[alpha, alpha], c[alpha] = 2.0, -2.0
        ub[alpha] = 1.0
    return QPProblem(P, c, G, h, a_eq, b_eq, lb, ub, n, blocks, eq_rows, g_rows, names,
                     (a_ls, b_ls), tube_pts, user_names, targets, dict(layout.cost_blocks),
                     stacked)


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
