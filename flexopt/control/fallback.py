"""How the QP controller solves one problem: the backends in turn, the slacks made least when the
rows can all be kept, and a second-order correction of the tip (units: m, rad).

The order of the attempts themselves (what gives way when the hard level is infeasible) is the
priorities table's (:data:`flexopt.control.priorities.FALLBACK`); these functions solve one
attempt's problem as well as it can be solved.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .priorities import LEAST_SLACK_ORDER, LEAST_SLACK_RATIO
from .qp import QPProblem
from .solvers import solve_qp


def backups(settings) -> tuple[str, ...]:
    """settings.backup_solver as names, without the solver itself."""
    backup = settings.backup_solver
    names = () if backup is None else (backup,) if isinstance(backup, str) else tuple(backup)
    return tuple(name for name in names if name != settings.solver)


def answer(problem: QPProblem, settings) -> np.ndarray | None:
    """The solver's answer, or the first backup solver's that has one (settings.backup_solver)."""
    x = solve_qp(problem, settings.solver)
    for name in backups(settings) if x is None else ():
        x = solve_qp(problem, name)
        if x is not None:
            break
    return x


def solve(problem: QPProblem, settings, length_unit: float) -> np.ndarray | None:
    """The answer, slacks lexicographically first (:func:`least_slack`), or None."""
    x = answer(problem, settings)
    if x is None or "alpha" in problem.blocks:
        return x
    return least_slack(problem, x, settings, length_unit)


def least_slack(problem: QPProblem, x: np.ndarray, settings, length_unit: float) -> np.ndarray:
    """``x``, or, when it has a slacked block's slack above 1e-9 although the rows can all be
    kept, the least-cost step that keeps them: a penalty, however heavy, trades a little
    slack for a lot of tracking when the tracking cost is large, and the rows are hard
    (their slack is 0 whenever they can be kept). Two more QPs, only at such steps: the
    slacks, weighed in priorities.LEAST_SLACK_ORDER (per ``length_unit`` L0, m), with the cost
    as a 1e-6 tie-break; then the cost with the blocks that found at 0 held there. A block that
    cannot be kept stays penalised: a least largest violation chased to the last millimetre
    swings the body from one worst point to the next."""
    slacks = largest_slacks(problem, x)
    if not slacks or max(slacks.values()) <= 1e-9:
        return x
    c = 1e-6 * problem.c
    for rank, name in enumerate(LEAST_SLACK_ORDER):
        if name in problem.blocks:
            c[problem.blocks[name]] += LEAST_SLACK_RATIO ** (len(LEAST_SLACK_ORDER) - 1 - rank) / length_unit
    first = answer(dataclasses.replace(problem, P=1e-6 * problem.P, c=c), settings)
    kept = [] if first is None else [problem.blocks[name] for name, slack in largest_slacks(problem, first).items()
                                     if slack <= 1e-9]
    if not kept:
        return x
    ub = problem.ub.copy()
    for block in kept:
        ub[block] = 1e-10
    second = answer(dataclasses.replace(problem, ub=ub), settings)
    return second if second is not None else x


def second_order(robot, q: np.ndarray, tip: np.ndarray, x: np.ndarray, problem: QPProblem, settings,
                 tol: float) -> tuple[np.ndarray, np.ndarray]:
    """(x, the tip's second-order miss (3,) m that x's step was solved for): when the tip
    at q + dq misses tip + J_tip dq by more than ``tol`` (m), the same QP once more with that
    miss taken off the tip rows (a second-order correction, as in SQP): a fast null-space
    motion on an arm's long lever moved the tip 0.16 mm off its command while every row
    held to first order. One forward kinematics (~3 us) a step; one more QP at such steps."""
    n, tip_rows = problem.n_dq, problem.eq_rows["tip"]
    dq = x[:n]
    reached = robot.fixed_points(q + dq, (float(robot.n_modules),))[0]
    miss = reached - tip - problem.A[tip_rows, :n].dot(dq)
    if np.sqrt(miss.dot(miss)) <= tol:
        return x, np.zeros(3)
    b = problem.b.copy()
    b[tip_rows] -= miss
    corrected = solve(dataclasses.replace(problem, b=b), settings, robot.rest_length)
    if corrected is None or slacks_more(problem, corrected, x):
        return x, np.zeros(3)
    return corrected, miss


def slacks_more(problem: QPProblem, x: np.ndarray, than: np.ndarray) -> bool:
    """Whether ``x`` slacks a hard block by more than 1e-9 past where ``than`` has it: the
    hard rows outrank a second-order refinement of the tip, and the shifted tip rows can
    make a row that the first-order step kept infeasible by a micrometre."""
    theirs = largest_slacks(problem, than)
    return any(slack > max(theirs[name], 1e-9) for name, slack in largest_slacks(problem, x).items())


def largest_slacks(problem: QPProblem, x: np.ndarray) -> dict[str, float]:
    """The largest slack (m) of each block of priorities.LEAST_SLACK_ORDER in ``problem`` (the
    point limits and the port's slip) in its answer ``x``, in that order."""
    return {name: float(x[problem.blocks[name]].max()) for name in LEAST_SLACK_ORDER if name in problem.blocks}
