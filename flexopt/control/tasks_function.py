"""The tasks-and-limits function of a control step: every built-in task's and limit's rows,
written once symbolically (their ``qp_rows(ctx)``, :mod:`.tasks`, :mod:`.limits`), compiled
together (sizes: the layout, the controlled points, the polygons), placed by the priorities
(:mod:`.priorities`): the hard tasks' rows, the soft level's rows stacked with their weights, the
bounds, every limit's rows and the body targets. Units: m, rad.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca

from ..errors import ConfigError
from ..robot.configuration import Layout
from . import priorities
from .context import StepContext, row_major
from .limits import BendingLimit, ChamberLimit, OutsideLimit, StepBounds, TiltLimit, TubeLimit
from .limits.slip import TrocarSlipLimit
from .tasks import (BendingSpreadTask, BodyTrackingTask, DampingTask, FollowTheLeaderTask, ModuleLengthTask,
                    RemoteCentreTask, TipDirectionTask, TipDistanceTask, TipOrientationTask, TipTask, TrocarTask)


#: The built-in tasks and limits of the step (the priorities place them), compiled together.
TASKS = (TipTask(), TrocarTask(), TipDirectionTask(), TipOrientationTask(), BodyTrackingTask(), FollowTheLeaderTask(),
         ModuleLengthTask(), DampingTask(), TipDistanceTask(), BendingSpreadTask(), RemoteCentreTask())
LIMITS = (TrocarSlipLimit(), StepBounds(), TiltLimit(16), BendingLimit(16), OutsideLimit(), TubeLimit())


def limits_of(sides: int, chambers: int = 0) -> tuple:
    """The built-in limits, polygons with ``sides`` sides; on a model with ``chambers`` actuators
    a module (> 0) their rows (limits.chambers) in place of the bending polygons."""
    out = []
    for limit in LIMITS:
        if isinstance(limit, BendingLimit) and chambers:
            out.append(ChamberLimit(chambers))
        else:
            out.append(type(limit)(sides) if hasattr(limit, "sides") else limit)
    return tuple(out)


@dataclass(frozen=True)
class RowLayout:
    """Where the rows of the tasks function's stacked outputs come from: the label of each row of
    ``hard.G`` (the built-in limits without a slack), the rows of each such limit, and the rows of
    each soft task in ``cost.A``."""

    hard_names: list[str]
    hard_blocks: dict[str, slice]
    cost_blocks: dict[str, slice]


@dataclass(frozen=True)
class TasksFunction:
    """The compiled tasks-and-limits function, the shapes of its outputs and its row layout."""

    function: ca.Function
    shapes: dict[str, tuple[int, int]]
    layout: RowLayout


@lru_cache(maxsize=64)
def tasks_function(layout: Layout, sigma: tuple[float, ...], sides: int, chambers: int = 0) -> TasksFunction:
    """The hard tasks' rows (``tip.A``, ``tip.b``, ``trocar.A``, ``trocar.b``), the soft level's
    rows stacked with their weights (``cost.A``, ``cost.b``, weights as in priorities.SOFT; the
    rows of each task are ``cost_blocks``), the bounds (``bounds.lb``, ``bounds.ub``), every limit's rows
    (``NAME.G``, ``NAME.h``; the tube's ``tube.active``; with ``chambers`` actuators a module, the
    chambers' rows in place of the bending polygons) and the body targets (``target`` (N, 3),
    ``covariance`` (N, 9), ``error``, ``mahalanobis``, ``weight``, ``V``)."""
    ctx = StepContext(layout, sigma)
    out: dict[str, ca.SX] = {}
    placed = priorities.HARD_EQUALITIES + priorities.ORIENTATION + tuple(name for name, _ in priorities.SOFT)
    for task in TASKS:  # a built-in task no level names would be dropped without a word
        if task.name not in placed:
            raise ConfigError(f"built-in task {task.name!r} has no place in the priorities "
                              f"(HARD_EQUALITIES, ORIENTATION or SOFT of control/priorities.py)")
    tasks = {task.name: task.qp_rows(ctx) for task in TASKS}
    for name in priorities.HARD_EQUALITIES + priorities.ORIENTATION:
        out[f"{name}.A"], out[f"{name}.b"] = tasks[name]
    soft_a, soft_b, cost_blocks, start = [], [], {}, 0
    for name, weight in priorities.SOFT:
        root = ca.sqrt(ctx.param(weight) if isinstance(weight, str) else weight)
        soft_a.append(root * tasks[name][0])
        soft_b.append(root * tasks[name][1])
        cost_blocks[name] = slice(start, start + tasks[name][0].shape[0])
        start = cost_blocks[name].stop
    # the normal equations are formed in numpy (build_qp): as CasADi expressions they made the
    # generated C 4x slower to compile for a run time that numpy's BLAS already gives
    out["cost.A"], out["cost.b"] = ca.vertcat(*soft_a), ca.vertcat(*soft_b)
    for task in TASKS:  # rows scaled to unit norm, with the norms for the rows that nothing moves
        if getattr(task, "unit_rows", False):
            a_t, b_t = tasks[task.name]
            norms = ca.vertcat(*[ca.norm_2(a_t[i, :]) for i in range(a_t.shape[0])])
            unit = 1.0 / ca.fmax(norms, 1e-12)
            out[f"{task.name}.norms"], out[f"{task.name}.A_unit"], out[f"{task.name}.b_unit"] = (
                norms, ca.diag(unit) @ a_t, unit * b_t)
    # every built-in limit: the bounds, the slacked ones apart, the hard rows of the others
    # stacked (hard.G dq <= hard.h)
    hard_names, hard_blocks, hard_g, hard_h = [], {}, [], []
    for limit in limits_of(sides, chambers):
        if limit.name not in priorities.HARD_LIMITS + tuple(priorities.SLACKED):
            raise ConfigError(f"built-in limit {limit.name!r} has no place in the priorities "
                              f"(HARD_LIMITS or SLACKED of control/priorities.py)")
        g, h = limit.qp_rows(ctx)
        if priorities.KIND.get(limit.name) == "bounds":
            out[f"{limit.name}.lb"], out[f"{limit.name}.ub"] = g, h
        elif limit.name in priorities.SLACKED:
            out[f"{limit.name}.G"], out[f"{limit.name}.h"] = g, h
        else:
            hard_blocks[limit.name] = slice(len(hard_names), len(hard_names) + g.shape[0])
            hard_names += limit.labels(layout, g.shape[0])
            hard_g.append(g)
            hard_h.append(h)
    out["hard.G"], out["hard.h"] = ca.vertcat(*hard_g), ca.vertcat(*hard_h)
    for limit in limits_of(sides, chambers):  # the rows that enter the QP, where a limit says so
        if callable(getattr(limit, "active", None)):
            out[f"{limit.name}.active"] = limit.active(ctx)
    body = ctx.body
    out.update({"target": ca.horzcat(*body.target), "covariance": ca.horzcat(*[ca.vec(c) for c in body.covariance]),
                "error": ca.horzcat(*body.error), "mahalanobis": ca.vertcat(*body.mahalanobis),
                "weight": ca.vertcat(*body.weight), "V": ca.horzcat(*body.V)})
    # (N, 3) quantities above are CasADi's (3, N), i.e. row-major (N, 3) already
    shapes = {}
    for name, expr in out.items():
        per_point = name in ("target", "error", "V", "covariance")
        shapes[name] = (expr.shape[1], expr.shape[0]) if per_point else expr.shape
        if not per_point:
            out[name] = row_major(expr)
    inputs = ctx.inputs
    fun = ca.Function("flexopt_tasks", list(inputs.values()), [ca.densify(v) for v in out.values()],
                      list(inputs), list(out))
    return TasksFunction(fun, shapes, RowLayout(hard_names, hard_blocks, cost_blocks))
