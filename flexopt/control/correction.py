"""Curved hard limits held after the step, not only to first order (units: m, rad).

The QP holds a limit g(q) <= 0 through its first-order rows at q, G dq <= -g(q) with G = dg/dq
(:mod:`flexopt.control.protocol`). Where g is curved in q, the step lands past the limit by the
second-order term, g(q + dq) = g(q) + G dq + 1/2 dq' H dq + ...: tens of micrometres on a ball a
body point keeps out of. After the QP, :func:`hold` evaluates every curved hard limit at
q + dq; only when one is broken by more than :data:`TOLERANCE` does it correct the step, by the
second-order correction of SQP (Nocedal & Wright, Numerical Optimization, 2nd ed., §15.6): the
QP's own linear rows kept, the curved rows linearised again where the step landed,

    minimise   ||D (dq' - dq)||^2 / L0^2                     (D: a step's coordinates in m)
    subject to A dq' = A dq                                  the trocar, the hard tasks as the step has them
               J (dq' - dq_k) = goal - P_tip(q + dq_k)       the tip on the step's goal, to second order
                                                             (not on a step whose tip command was
                                                             stopped at a zone: its zone rows hold it)
               lb <= dq' <= ub                               box and rates
               G dq' <= h                                    every row of the step's QP without a slack
               G_k (dq' - dq_k) <= -g(q + dq_k)              each curved limit held, at q + dq_k

from dq_0 = dq, a few times (:data:`ITERATIONS`, each from the last dq_k) until every curved
limit is within TOLERANCE at q + dq_k. It is a least-norm projection of the QP's step: the tip
stays on the goal the QP's step was solved for (tip + J dq + its second-order miss,
fallback.second_order), nothing the QP held is given up, and only the coordinates the curved
rows need move. A step whose curved limits hold already (every step of a scene without them) is
the QP's, unchanged.

The curved limits are the user limits defined by ``constraint(robot, q)`` (a limit with its own
``qp_rows`` or the older ``inequalities`` gives rows of the step, not a g of q, and keeps them),
not relaxed at the step, and the controller's point limits (the explored-space rule, the
forbidden zones: :meth:`flexopt.control.qp_controller.QPController.point_limits`) whose slack
at the step is 0 (within TOLERANCE), each by its own rows at q + dq (``qp_rows``: h = -g). When
the correction finds no step (its QP infeasible: a limit that cannot be held without breaking
another hard row) or does not reach TOLERANCE within its iterations, the QP's step is kept and
the step's status carries :data:`UNHELD`.
"""
from __future__ import annotations

import numpy as np

from .fallback import answer
from .linearise import linearised
from .protocol import Limit, Rows, as_rows
from .qp import QPProblem
from .step_state import StepState

#: How far past a hard limit (m, the limit's units) a configuration may be and still count as
#: holding it: after the step (the correction's aim), at the step's q (a row violated by round-off
#: is on its boundary: :func:`on_boundary`), and in a relaxed user limit's slack.
TOLERANCE = 1e-9
#: Relinearisations of the correction at most (one was enough at every corrected step of
#: tests/test_correction.py's ball of 5 cm: the miss left, of the correction's own second order,
#: was 7e-11 m at most).
ITERATIONS = 3
#: The status reason of a step whose curved hard limits could not be held to TOLERANCE.
UNHELD = "limit_unheld"


def curved(limit: Limit) -> bool:
    """Whether ``limit`` is a g of q that :func:`hold` holds after the step: a user limit
    defined by ``constraint(robot, q)``, with the base class's first-order rows."""
    return not limit.compiled and getattr(type(limit), "qp_rows", None) is Limit.qp_rows


def on_boundary(h: np.ndarray) -> np.ndarray:
    """The right-hand sides h = -g (m) of hard rows with a violation of at most TOLERANCE at q
    set to 0: a limit touched at round-off (g = +4e-14) is on its boundary, which a step may keep
    to (G dq <= 0), not broken (G dq <= -4e-14, infeasible when nothing moves g)."""
    touched = (h < 0.0) & (h >= -TOLERANCE)
    return np.where(touched, 0.0, h) if touched.any() else h


def held_limits(user: list[Limit], points: dict[str, Limit], problem: QPProblem, x: np.ndarray,
                relaxed: list[str]) -> list[tuple[Limit, np.ndarray | None]]:
    """The curved hard limits of a step (module docstring), each with the points whose rows it
    holds (None: all its rows): of the user limits ``user``, those defined by a constraint and
    not ``relaxed`` (by name) at the step; of the point limits ``points`` (by place), those
    whose slack in the step's answer ``x`` to ``problem`` is at most TOLERANCE, on the points
    they had rows for at the step (a point that joins a limit's rows with the step, e.g. one
    that enters the patient, is the next step's: its row there is slacked)."""
    out: list[tuple[Limit, np.ndarray | None]] = [(limit, None) for limit in user
                                                  if curved(limit) and limit.name not in relaxed]
    for name, limit in points.items():
        block = problem.blocks.get(name)
        at = problem.row_points.get(name)
        if at is not None and len(at) and (block is None or x[block].max(initial=0.0) <= TOLERANCE):
            out.append((limit, at))
    return out


def hold(state: StepState, x: np.ndarray, problem: QPProblem, limits: list[tuple[Limit, np.ndarray | None]],
         settings, length_unit: float, miss: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
    """(x, held): the QP's answer ``x`` to ``problem`` at ``state`` with its step corrected so
    that every limit of ``limits`` (:func:`held_limits`) holds within TOLERANCE at q + dq
    (module docstring), and whether it does; ``x`` itself when they hold already, or when the
    correction fails (held False). ``length_unit``: L0 (m); ``miss``: the tip's second-order
    miss (3,) m that x's step was solved for (fallback.second_order), None for none."""
    if not limits:
        return x, True
    n = problem.n_dq
    rows = _broken(state, x[:n], limits)
    if rows is None:
        return x, True
    lb, ub = problem.lb[:n], problem.ub[:n]
    start = np.clip(x[:n], lb, ub)
    base = _projection(problem, x, start, state.step_scale / length_unit)
    tip_rows = problem.eq_rows.get("tip")
    if tip_rows is not None and state.tip_stopped:
        # a tip stopped at a zone's first-order boundary: its goal is that boundary, whose
        # curvature (and the bend's margin) the tip's zone rows hold instead
        keep = np.setdiff1d(np.arange(len(base.b)), np.arange(len(base.b))[tip_rows])
        base = _qp(base.P, base.c, base.G, base.h, base.A[keep], base.b[keep], base.lb, base.ub)
        tip_rows = None
    if tip_rows is not None:  # the tip's own goal, where the QP's step meant to put it
        goal = state.tip + problem.A[tip_rows, :n].dot(start) + (0.0 if miss is None else miss)
    dq = start
    for _ in range(ITERATIONS):
        g1 = np.vstack([r.G for r in rows])
        h1 = np.concatenate([r.h for r in rows]) + g1.dot(dq)
        b = base.b
        if tip_rows is not None:  # the tip on its goal, to second order
            b = b.copy()
            b[tip_rows] = base.A[tip_rows].dot(dq) + goal - _tip(state, dq)
        corrected = answer(_qp(base.P, base.c, np.vstack([base.G, g1]), np.concatenate([base.h, h1]),
                               base.A, b, lb, ub), settings)
        if corrected is None:
            return x, False
        dq = np.clip(corrected, lb, ub)
        rows = _broken(state, dq, limits)
        if rows is None:
            out = x.copy()
            out[:n] = dq
            return out, True
    return x, False


def _tip(state: StepState, dq: np.ndarray) -> np.ndarray:
    """The tip at q + dq, m."""
    robot = state.robot
    return robot.fixed_points(state.q + dq, (float(robot.n_modules),))[0]


def _broken(state: StepState, dq: np.ndarray, limits: list[tuple[Limit, np.ndarray | None]]) -> list[Rows] | None:
    """The rows at q + dq of every limit of ``limits`` when one of them is broken there by more
    than TOLERANCE, else None. A constraint's g alone is evaluated first (its Jacobian, a
    numpy limit's finite differences, only when one is broken)."""
    moved = StepState(state.robot, state.q + dq, state.dt, lambda: state.compiled)
    checked = [_check(limit, points, moved) for limit, points in limits]
    if all(worst <= TOLERANCE for worst, _ in checked):
        return None
    return [_rows(limit, points, moved) if rows is None else rows
            for (limit, points), (_, rows) in zip(limits, checked)]


def _check(limit: Limit, points: np.ndarray | None, state: StepState) -> tuple[float, Rows | None]:
    """(the largest g of ``limit`` at the state's q, m; its rows there if they were needed for it)."""
    if curved(limit):
        g = linearised(limit, "constraint", state.robot).value(state.robot, state.q)
        return float(g.max(initial=-np.inf)), None
    rows = _rows(limit, points, state)
    return float(-rows.h.min(initial=np.inf)), rows


def _rows(limit: Limit, points: np.ndarray | None, state: StepState) -> Rows:
    """The limit's rows at the state, those of ``points`` only (None: all)."""
    rows = as_rows(limit.qp_rows(state), f"limit {limit.name!r}", state.robot.n_dof)
    if points is None or rows.points is None:
        return rows
    keep = np.isin(rows.points, points)
    return Rows(rows.G[keep], rows.h[keep], points=rows.points[keep])


def _projection(problem: QPProblem, x: np.ndarray, dq: np.ndarray, scale: np.ndarray) -> QPProblem:
    """The correction's QP without its curved rows (module docstring): the step's equalities as
    ``dq`` meets them (alpha fixed at ``x``'s), those of its inequalities that hold at ``x``
    without a slack (a row that a slack breaks is not held at this step: its penalty is the
    next step's), each at most as tight as ``dq`` meets it (the solver's own 1e-10), the cost
    ||scale (dq' - dq)||^2."""
    n = problem.n_dq
    g = problem.G[:, :n]
    slack = -problem.G[:, n:].dot(x[n:])
    kept = slack <= TOLERANCE
    g = g[kept]
    h = np.maximum(problem.h[kept], g.dot(dq))
    a = problem.A[:, :n]
    weight = 2.0 * np.maximum(scale, 1e-12) ** 2
    return _qp(np.diag(weight), -weight * dq, g, h, a, a.dot(dq), problem.lb[:n], problem.ub[:n])


def _qp(P, c, G, h, A, b, lb, ub) -> QPProblem:
    """min 1/2 x'Px + c'x s.t. Gx <= h, Ax = b, lb <= x <= ub, of the step's variables x = dq only."""
    n = len(lb)
    return QPProblem(P, c, G, h, A, b, lb, ub, n, {"dq": slice(0, n)}, {}, {}, [], (np.zeros((0, n)), np.zeros(0)))
