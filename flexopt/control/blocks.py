"""The QP's blocks of one step: every task's and limit's rows at the step, placed by the priorities.

Two kinds of object give rows. The built-ins compiled into the step function (their ``qp_rows``
symbolic: :data:`flexopt.control.tasks_function.TASKS`, :data:`~flexopt.control.tasks_function.LIMITS`)
are read from its outputs (``state.rows``); the others (user limits and tasks, the point limits,
the retraction's own) are evaluated at the step state, once per step (:func:`evaluate`). Then,
for each attempt of the fallback order, :func:`step_blocks` gives each its block: the kind and
weight that :mod:`flexopt.control.priorities` gives its place for that attempt, in the table's
stacking order. :func:`flexopt.control.qp.build_qp` stacks them. What the placing reads of the
table, the settings and the step function's layout is worked out once per controller and
attempt (:class:`BlockPlan`): a step only reads its rows.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from operator import itemgetter
from typing import Any, NamedTuple

import numpy as np

from . import priorities
from .priorities import Attempt, weight_value
from .correction import on_boundary
from .protocol import Rows, as_rows, defining_method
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
    ``points`` ({place: limit}) at ``state``, checked: finite rows of n_dof columns; a user
    limit broken by at most correction.TOLERANCE at q is on its boundary (correction.on_boundary)."""
    if not (limits or tasks or points):  # (the common step: nothing to evaluate)
        return StepRows()
    n = state.robot.n_dof
    g, h, labels = [], [], []
    for limit in limits:
        out = (limit.inequalities(state.robot, state.q.copy(), state.dt) if limit.compiled
               else limit.qp_rows(state))
        rows = as_rows(out, f"limit {limit.name!r}", n, defining_method(limit))
        g.append(rows.G)
        h.append(on_boundary(rows.h))  # touched at round-off: on the boundary, not broken
        labels += [limit.name] * len(rows.h)
    user = Rows(np.vstack(g), np.concatenate(h), labels) if labels else None
    evaluated = []
    for task in tasks:
        out = task.qp_rows(state)
        if out is not None:
            evaluated.append((task, as_rows(out, f"task {task.name!r}", n, defining_method(task))))
    return StepRows(user, evaluated, {name: limit.qp_rows(state) for name, limit in points.items()})


def present(state, step_rows: StepRows, orientation_hard: bool) -> dict[str, bool]:
    """What an attempt may relax (Attempt.relax) that is in this step: the trocar's rows, user
    limits or hard user tasks, a hard orientation task."""
    return {"trocar": state.crossing,
            "user": step_rows.user is not None or any(task.priority == "hard" for task, _ in step_rows.tasks),
            "orientation": state.turn is not None and orientation_hard}


class BlockPlan:
    """What :func:`step_blocks` reads of the priorities table, the ``settings``, L0
    (``length_unit``, m) and the step function's ``row_layout`` (tasks_function.RowLayout), for a
    controller's life: each place's kind, weight and rank under each attempt
    (:class:`Placement`, made when first asked for) and the names of the rows it reads. The
    weights are read from ``settings`` when a placement is made: a controller makes its plan
    again when its settings are replaced (``ctrl.settings = ...``), not when one is changed in place."""

    def __init__(self, settings, length_unit: float, row_layout):
        self.settings, self.length_unit, self.row_layout = settings, length_unit, row_layout
        self._placements: dict[tuple[tuple[str, ...], bool], Placement] = {}
        self._labels: dict[tuple[str, int], list[str]] = {}

    def placement(self, attempt: Attempt, orientation_hard: bool) -> Placement:
        """The places under ``attempt`` (what it relaxes), a commanded orientation hard or not."""
        key = (attempt.relax, orientation_hard)
        placement = self._placements.get(key)
        if placement is None:
            placement = self._placements[key] = Placement(self, attempt.relax, orientation_hard)
        return placement

    def labels(self, limit, layout, n_rows: int) -> list[str]:
        """``limit.labels(layout, n_rows)``, made once per number of rows (one robot's layout)."""
        key = (limit.name, n_rows)
        labels = self._labels.get(key)
        if labels is None:
            labels = self._labels[key] = limit.labels(layout, n_rows)
        return labels

    def place(self, where: str, relaxed, soft: bool = False, weight: float | None = None,
              unit: float = 1.0) -> Place:
        """The block at ``where`` of its own ``weight`` and ``unit``: of the kind the table gives
        it there, or of its relaxed kind with the relaxed weight when ``where`` is in ``relaxed``
        (or ``soft``: a task soft this attempt)."""
        if where in relaxed or soft:
            kind = priorities.RELAXED_KIND[where]
            weight = weight_value(priorities.RELAXED_WEIGHT[_RELAXED_BY[where]], self.settings)
            if kind == "relaxed":  # per L0 of the rows
                weight, unit = weight / self.length_unit, self.length_unit
            elif where in priorities.ORIENTATION:  # rows in rad: times L0, in m as the rest of the cost
                weight = weight * self.length_unit ** 2
        else:
            kind = priorities.KIND[where]
        order = priorities.STACK_ORDER.get(kind)
        return Place(kind, weight, unit, order.index(where) if order is not None else 0, where in relaxed or soft)


class Place(NamedTuple):
    """A block's kind, weight and unit at its place under an attempt (BlockPlan.place); rank: its
    place in the stacking order of its kind; relaxed: the weight is the relaxed one."""

    kind: str
    weight: float | None
    unit: float
    rank: int
    relaxed: bool


class Placement:
    """The places of one attempt (``relax``: Attempt.relax; ``orientation_hard``: whether a
    commanded orientation is hard), worked out by ``plan``: ``tasks`` the built-in hard tasks
    (present, block name, the names of their rows, scalable, place), ``at`` the other places,
    ``slacked`` the slacked places in force (:class:`Slacked`)."""

    def __init__(self, plan: BlockPlan, relax: tuple[str, ...], orientation_hard: bool):
        relaxed = {place for name in relax for place in priorities.RELAXES[name]}
        self.tasks = []
        for task, name, unit_rows, scalable, is_present in _HARD_TASKS:
            hard = task.name not in relaxed and (task.name not in priorities.ORIENTATION or orientation_hard)
            keys = ((f"{task.name}.A_unit", f"{task.name}.b_unit", f"{task.name}.norms", f"{task.name}.b")
                    if hard and unit_rows else (f"{task.name}.A", f"{task.name}.b"))
            self.tasks.append((is_present, name, keys, scalable, plan.place(task.name, relaxed, soft=not hard)))
        self.at = {where: plan.place(where, relaxed) for where in ("bounds", "hard", "user", "soft", "task", "hard_task")}
        self.slacked = []
        for name, weight in priorities.SLACKED.items():
            partner = priorities.WITH.get(name)
            if partner is not None and partner in relaxed:
                continue
            limit = _COMPILED_LIMITS.get(name)
            keys = None if limit is None else (f"{name}.G", f"{name}.h",
                                               f"{name}.active" if callable(getattr(limit, "active", None)) else None)
            unit = 1.0 if name in priorities.DIMENSIONLESS else plan.length_unit
            self.slacked.append(Slacked(name, limit, keys, getattr(limit, "skip_unreachable", False),
                                        None if partner is None else _PRESENT[partner],
                                        name in priorities.SHARED_SLACK, name in priorities.OVER_TIP,
                                        plan.place(name, relaxed, weight=weight_value(weight, plan.settings) / unit,
                                                   unit=unit)))


class Slacked(NamedTuple):
    """A slacked place in force under an attempt (Placement.slacked): its compiled limit (None:
    a point limit, StepRows.points), the names of its rows G, h and active (None: all rows), its
    skip_unreachable, the present(state) of the place it is in force with (None: always)."""

    name: str
    limit: Any
    keys: tuple[str, str, str | None] | None
    skip_unreachable: bool
    partner: Any
    shared: bool
    over_tip: bool
    place: Place


def step_blocks(state, step_rows: StepRows, attempt: Attempt, plan: BlockPlan,
                orientation_hard: bool) -> list[Block]:
    """The blocks of the step for ``attempt``, in the priorities' stacking order (see the module
    docstring); ``plan``: the controller's (:class:`BlockPlan`); ``orientation_hard``: whether a
    commanded orientation is hard (QPController.orientation_hard)."""
    placement = plan.placement(attempt, orientation_hard)
    rows = state.rows
    placed: list[tuple[int, Block]] = []
    for is_present, name, keys, scalable, (kind, weight, unit, rank, _) in placement.tasks:  # the built-in hard tasks
        if is_present(state):
            if len(keys) == 4:  # rows of unit norm
                a, b, norms = rows[keys[0]], rows[keys[1]], rows[keys[2]]
                # a row that nothing moves and that holds already (0 = 0) is left out (the least
                # norm found in Python: numpy's min of two numbers costs 2 us more)
                if _at_most(norms.tolist(), 1e-12):
                    keep = (norms > 1e-12) | (np.abs(rows[keys[3]]) > 1e-12)
                    a, b = a[keep], b[keep]
            else:
                a, b = rows[keys[0]], rows[keys[1]]
            placed.append((rank, Block(name, kind, a, b, weight, unit, scalable=scalable)))
    at, layout = placement.at, plan.row_layout
    lb, ub = rows["bounds.lb"], rows["bounds.ub"]
    kind, weight, unit, rank, _ = at["bounds"]
    placed.append((rank, Block("bounds", kind, lb, ub, weight, unit)))
    kind, weight, unit, rank, _ = at["hard"]
    placed.append((rank, Block("hard", kind, rows["hard.G"], rows["hard.h"], weight, unit, labels=layout.hard_names,
                               parts=layout.hard_blocks)))
    user = step_rows.user
    if user is not None:
        kind, weight, unit, rank, _ = at["user"]
        placed.append((rank, Block("user", kind, user.G, user.h, weight, unit, labels=user.labels,
                                   over_tip="user" in priorities.OVER_TIP)))
    for name, limit, keys, skip_unreachable, partner, shared, over_tip, place in placement.slacked:
        if partner is not None and not partner(state):
            continue
        if limit is not None:
            g, h, labels, points = rows[keys[0]], rows[keys[1]], None, None
            if keys[2] is not None:  # the rows near their bound only (named by point)
                active = rows[keys[2]]
                points = (active > 0.5).nonzero()[0]
                if len(points):
                    g, h = g[points], h[points]
                    every = plan.labels(limit, state.layout, len(active))
                    labels = [every[i] for i in points]
                else:
                    g, h, labels = g[:0], h[:0], []
            if skip_unreachable and len(h):
                reach, size = np.maximum(-lb, ub), np.abs(g)
                if all(bound > size[i].dot(reach) for i, bound in enumerate(h.tolist())):
                    continue
        else:
            point_rows = step_rows.points.get(name)
            if point_rows is None:
                continue
            g, h, labels, points = point_rows.G, point_rows.h, None, point_rows.points
        kind, weight, unit, rank, _ = place
        placed.append((rank, Block(name, kind, g, h, weight, unit, shared=shared, labels=labels, points=points,
                                   over_tip=over_tip)))
    kind, weight, unit, rank, _ = at["soft"]
    placed.append((rank, Block("soft", kind, rows["cost.A"], rows["cost.b"], weight, unit, parts=layout.cost_blocks)))
    if step_rows.tasks:
        used = {block.name for _, block in placed}
        for task, task_rows in step_rows.tasks:
            name = task.name  # a block's own name: tasks of one class are told apart by a prime
            while name in used:
                name += "'"
            used.add(name)
            if task.priority == "hard":
                kind, weight, unit, rank, _ = at["hard_task"]
                placed.append((rank, Block(name, kind, task_rows.G, task_rows.h, weight, unit)))
            else:
                kind, weight, unit, rank, relaxed = at["task"]
                placed.append((rank, Block(name, kind, task_rows.G, task_rows.h,
                                           weight if relaxed else float(task.weight), unit)))
    placed.sort(key=itemgetter(0))  # by rank (a stable sort: each kind in the order given)
    # an object without rows at this step (no tube row near its bound, no point near a zone, a
    # user task of no rows) has no block this step; the builder refuses an empty block
    return [block for _, block in placed if len(block.b) or block.parts is not None]


def _at_most(values: list[float], bound: float) -> bool:
    """min(values) <= bound, as numpy's min has it: False when one is NaN."""
    return min(values) <= bound and not any(map(math.isnan, values))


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
