"""The QP's blocks of one step: every task's and limit's rows at the step, placed by the priorities.

Two kinds of object give rows. The built-ins compiled into the step function (their ``qp_rows``
symbolic: :data:`flexopt.control.tasks_function.TASKS`, :data:`~flexopt.control.tasks_function.LIMITS`)
are read from its outputs (``state.rows``); the others (user limits and tasks, the point limits,
the retraction's own) are evaluated at the step state, once per step (:func:`evaluate`). Then,
for each attempt of the fallback order, :func:`step_blocks` gives each its block: the kind and
weight that :mod:`flexopt.control.priorities` gives its place for that attempt, in the table's
stacking order. :func:`flexopt.control.qp.build_qp` stacks them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from . import priorities
from .priorities import Attempt, weight_value
from .protocol import Rows, as_rows
from .qp import Block
from .tasks_function import LIMITS, TASKS


@dataclass
class StepRows:
    """The rows of the objects evaluated at a step (numbers): the user limits' stacked (one label
    per row, or None without rows), each task's that has rows, the point limits' by name."""

    user: Rows | None = None
    tasks: list = field(default_factory=list)
    points: dict[str, Rows] = field(default_factory=dict)


def evaluate(state, limits, tasks, points: dict) -> StepRows:
    """Every limit of ``limits`` (stacked: the place "user"), task of ``tasks`` and point limit of
    ``points`` ({place: limit}) at ``state``, checked: finite rows of n_dof columns."""
    n = state.robot.n_dof
    g, h, labels = [], [], []
    for limit in limits:
        out = (limit.inequalities(state.robot, state.q.copy(), state.dt) if limit.compiled
               else limit.qp_rows(state))
        rows = as_rows(out, f"limit {limit.name!r}", n, getattr(limit, "method", "qp_rows"))
        g.append(rows.G)
        h.append(rows.h)
        labels += [limit.name] * len(rows.h)
    user = Rows(np.vstack(g), np.concatenate(h), labels) if labels else None
    evaluated = []
    for task in tasks:
        out = task.qp_rows(state)
        if out is not None:
            evaluated.append((task, as_rows(out, f"task {task.name!r}", n, getattr(task, "method", "qp_rows"))))
    return StepRows(user, evaluated, {name: limit.qp_rows(state) for name, limit in points.items()})


def present(state, step_rows: StepRows, orientation_hard: bool) -> dict[str, bool]:
    """What an attempt may relax (Attempt.relax) that is in this step: the trocar's rows, user
    limits or hard user tasks, a hard orientation task."""
    return {"trocar": state.crossing,
            "user": step_rows.user is not None or any(task.priority == "hard" for task, _ in step_rows.tasks),
            "orientation": state.turn is not None and orientation_hard}


def step_blocks(state, step_rows: StepRows, attempt: Attempt, settings, row_layout,
                orientation_hard: bool) -> list[Block]:
    """The blocks of the step for ``attempt``, in the priorities' stacking order (see the module
    docstring); ``row_layout``: the step function's (stepfunction.RowLayout);
    ``orientation_hard``: whether a commanded orientation is hard (QPController.orientation_hard)."""
    length_unit = state.robot.rest_length
    relaxed = {place for name in attempt.relax for place in priorities.RELAXES[name]}
    rows = state.rows
    placed: list[tuple[str, Block]] = []

    def place(where: str, block: Block, soft: bool = False) -> None:
        """``block`` at ``where``: of the kind the table gives it there, or of its relaxed kind
        with the relaxed weight when the attempt relaxes it (or ``soft``: a task soft this step)."""
        if where in relaxed or soft:
            block.kind = priorities.RELAXED_KIND[where]
            weight = weight_value(priorities.RELAXED_WEIGHT[_RELAXED_BY[where]], settings)
            if block.kind == "relaxed":  # per L0 of the rows
                block.weight, block.unit = weight / length_unit, length_unit
            else:  # rows in rad: times L0, in m as the rest of the cost
                block.weight = weight * length_unit ** 2 if where in priorities.ORIENTATION else weight
        else:
            block.kind = priorities.KIND[where]
        placed.append((where, block))

    for task, name, unit_rows, scalable, is_present in _HARD_TASKS:  # the built-in hard tasks
        if is_present(state):
            hard = task.name not in relaxed and (task.name not in priorities.ORIENTATION or orientation_hard)
            if hard and unit_rows:
                a, b, norms = rows[f"{task.name}.A_unit"], rows[f"{task.name}.b_unit"], rows[f"{task.name}.norms"]
                if norms.min() <= 1e-12:  # a row that nothing moves and that holds already (0 = 0) is left out
                    keep = (norms > 1e-12) | (np.abs(rows[f"{task.name}.b"]) > 1e-12)
                    a, b = a[keep], b[keep]
            else:
                a, b = rows[f"{task.name}.A"], rows[f"{task.name}.b"]
            place(task.name, Block(name, "", a, b, scalable=scalable), soft=not hard)
    lb, ub = rows["bounds.lb"], rows["bounds.ub"]
    place("bounds", Block("bounds", "", lb, ub))
    place("hard", Block("hard", "", rows["hard.G"], rows["hard.h"], labels=row_layout.hard_names,
                        parts=row_layout.hard_blocks))
    if step_rows.user is not None:
        user = step_rows.user
        place("user", Block("user", "", user.G, user.h, labels=user.labels, over_tip="user" in priorities.OVER_TIP))
    for name, weight in priorities.SLACKED.items():
        partner = priorities.WITH.get(name)
        if partner is not None and not (_PRESENT[partner](state) and partner not in relaxed):
            continue
        if name in _COMPILED_LIMITS:
            limit = _COMPILED_LIMITS[name]
            g, h, labels, points = rows[f"{name}.G"], rows[f"{name}.h"], None, None
            if f"{name}.active" in rows:  # the rows near their bound only (named by point)
                active = rows[f"{name}.active"]
                points = (active > 0.5).nonzero()[0]
                g, h = g[points], h[points]
                every = _labels(limit, state.layout, len(active))
                labels = [every[i] for i in points]
            if getattr(limit, "skip_unreachable", False) and len(h):
                reach = np.maximum(-lb, ub)
                if all(h[i] > np.abs(g[i]).dot(reach) for i in range(len(h))):
                    continue
        elif name in step_rows.points:
            point_rows = step_rows.points[name]
            g, h, labels, points = point_rows.G, point_rows.h, None, point_rows.points
        else:
            continue
        unit = 1.0 if name in priorities.DIMENSIONLESS else length_unit
        place(name, Block(name, "", g, h, weight=weight_value(weight, settings) / unit, unit=unit,
                          shared=name in priorities.SHARED_SLACK, labels=labels, points=points,
                          over_tip=name in priorities.OVER_TIP))
    place("soft", Block("soft", "", rows["cost.A"], rows["cost.b"], parts=row_layout.cost_blocks))
    used = {block.name for _, block in placed}
    for task, task_rows in step_rows.tasks:
        if task.priority == "hard":
            name = task.name
            while name in used:
                name += "'"
            used.add(name)
            place("hard_task", Block(name, "", task_rows.G, task_rows.h))
        else:
            place("task", Block(task.name, "", task_rows.G, task_rows.h, weight=float(task.weight)))
    order = priorities.STACK_ORDER
    return [block for _, block in sorted(placed, key=lambda item: order[item[1].kind].index(item[0])
                                         if item[1].kind in order else 0)]


#: The name of Attempt.relax that relaxes each place.
_RELAXED_BY = {place: name for name, places in priorities.RELAXES.items() for place in places}


def _always(state) -> bool:
    return True


#: What step_blocks reads of the built-ins, read once: each hard task with its block's name, its
#: unit_rows, scalable and present (whether it has rows at a state); each task's present; the
#: compiled limits by name.
_HARD_TASKS = tuple((task, "orientation" if task.name in priorities.ORIENTATION else task.name,
                     getattr(task, "unit_rows", False), getattr(task, "scalable", False),
                     getattr(task, "present", _always)) for task in TASKS if task.name in priorities.KIND)
_PRESENT = {task.name: getattr(task, "present", _always) for task in TASKS}
_COMPILED_LIMITS = {limit.name: limit for limit in LIMITS}


@lru_cache(maxsize=64)
def _labels(limit, layout, n_rows: int) -> list[str]:
    return limit.labels(layout, n_rows)
