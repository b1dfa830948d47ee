"""What a limit and a task are: one protocol for the built-ins and for a user's own (as pink's).

A **limit** is a function g of the configuration whose every entry must stay <= 0, in SI units
(m, rad):

    g(q) <= 0  is safe;   in the QP, to first order in the step dq:   G dq <= h,  G = dg/dq,  h = -g(q).

A **task** is a function e of the configuration that should be 0:

    A dq ~ b,   A = de/dq,   b = -gain e(q),

met exactly (``priority = "hard"``, an equality of the hard level) or in the least squares
``weight ||A dq - b||^2`` (``priority = "soft"``, rows in m; the QP divides them by L0^2).

Both are written once, either in CasADi or in numpy. ``constraint(robot, q)`` (``error(robot, q)``)
is first called with a CasADi symbol q: a definition that returns CasADi expressions (SX, or an
array of them) is compiled into a CasADi function with its Jacobian by automatic
differentiation, evaluated at every step; any other is numpy, differentiated by central finite
differences, or by ``jacobian(robot, q)`` when the object has one.

The one optional hook, :meth:`Limit.qp_rows` (:meth:`Task.qp_rows`): an object whose QP rows are
not the plain first-order rows of its g (e) gives them itself, e.g. the inscribed polygons of the
bending limits, the tube's linearised Mahalanobis rows, the explored-space rule. ``step`` is the
:class:`~flexopt.control.context.StepContext` of CasADi symbols for an object with ``compiled =
True`` (the built-ins: called once, when the step function is built), else the step's
:class:`~flexopt.control.step_state.StepState` (numbers, called at every step). It returns
``(G, h)`` (``(A, b)``) or a :class:`Rows`. Where each object sits in the QP is the priorities
table's business (:mod:`flexopt.control.priorities`).

The older forms are still accepted by ``add_limit`` and ``add_task``: an object with
``inequalities(robot, q, dt) -> (G, h)`` is a limit, one with ``residual(robot, q, dt) -> (A, b)``
(or None: no rows this step) and a ``weight`` is a soft task.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from ..errors import ConfigError, InputError
from ..robot import Robot
from ..robot.configuration import Layout
from .context import StepContext, robot_constants
from .linearise import linearised
from .step_state import StepState

#: What a definition is written in: numbers, or CasADi symbols.
Value = np.ndarray | ca.SX


@dataclass
class Rows:
    """Rows of one limit (G dq <= h) or task (A dq ~ b) at a step: G (k, n_dof), h (k,); the name
    of each row for reports (``labels``; the object's name by default), the point of each row
    (``points``, point limits), and the limit's own measure at q (m; e.g. the largest distance
    from the explored path)."""

    G: np.ndarray
    h: np.ndarray
    labels: list[str] | None = None
    points: np.ndarray | None = None
    measure: float = 0.0


class Limit:
    """Base class of every limit: ``name``, ``constraint(robot, q) -> g`` with g <= 0 safe (SI
    units), or the hook ``qp_rows(step)`` (module docstring)."""

    name: str = "limit"
    #: Whether ``qp_rows`` is symbolic, compiled into the step function (the built-ins).
    compiled: bool = False

    def constraint(self, robot: Robot, q: Value) -> Any:
        """g(q) (k,): every entry <= 0 when q is safe; CasADi or numpy (module docstring)."""
        raise NotImplementedError(f"limit {self.name!r} defines no constraint(robot, q)")

    def qp_rows(self, step: StepState | StepContext) -> tuple[Value, Value] | Rows:
        """(G, h) at the step: G = dg/dq, h = -g(q) (first order in dq)."""
        g, jac = linearised(self, "constraint", step.robot)(step.robot, step.q)
        return jac, -g

    def labels(self, layout: Layout, n_rows: int) -> list[str]:
        """The name of each row in reports (the limit's name)."""
        return [self.name] * n_rows

    def inequalities(self, robot: Robot, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The rows (G, h) as numbers at q, without a controller."""
        if not self.compiled:
            rows = as_rows(self.qp_rows(StepState(robot, q, dt)))
            return rows.G, rows.h
        ctx = StepContext(robot.layout, ())
        g, h = self.qp_rows(ctx)
        constants = {"q": q, **robot_constants(robot)}
        missing = [name for name in ctx.inputs if name not in constants]
        if missing:
            raise ConfigError(f"limit {self.name!r} needs the step's {', '.join(missing)}: it is a "
                              "limit of the controller's step, not of q alone")
        fun = ca.Function(self.name, list(ctx.inputs.values()), [ca.densify(g), ca.densify(h)])
        out = fun(*[constants[name] for name in ctx.inputs])
        return np.asarray(out[0]), np.asarray(out[1]).ravel()

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Task:
    """Base class of every task: ``name``, ``weight``, ``priority`` ("soft" or "hard"), ``gain``,
    ``error(robot, q) -> e`` (desired 0, SI units), or the hook ``qp_rows(step)``."""

    name: str = "task"
    weight: float = 1.0
    priority: str = "soft"
    gain: float = 1.0
    compiled: bool = False

    def error(self, robot: Robot, q: Value) -> Any:
        """e(q) (k,), desired 0; CasADi or numpy (module docstring)."""
        raise NotImplementedError(f"task {self.name!r} defines no error(robot, q)")

    def qp_rows(self, step: StepState | StepContext) -> tuple[Value, Value] | Rows | None:
        """(A, b) at the step: A = de/dq, b = -gain e(q); None for no rows this step."""
        e, jac = linearised(self, "error", step.robot)(step.robot, step.q)
        return jac, -self.gain * e

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class InequalitiesLimit(Limit):
    """The older form of a limit: ``source.inequalities(robot, q, dt) -> (G, h)``."""

    method = "inequalities"

    def __init__(self, source):
        self.source, self.name = source, object_name(source)

    def qp_rows(self, step):
        return self.source.inequalities(step.robot, step.q.copy(), step.dt)


class ResidualTask(Task):
    """The older form of a soft task: ``source.residual(robot, q, dt) -> (A, b)`` or None, and
    ``source.weight`` (read at every step)."""

    method = "residual"

    def __init__(self, source):
        self.source, self.name = source, object_name(source)

    @property
    def weight(self) -> float:
        return float(self.source.weight)

    def qp_rows(self, step):
        return self.source.residual(step.robot, step.q.copy(), step.dt)


class _DuckLimit(Limit):
    """Any object with ``constraint`` (and optionally ``jacobian``), not derived from Limit."""

    def __init__(self, source):
        _adopt(self, source, "constraint")


class _DuckTask(Task):
    """Any object with ``error`` (and ``weight``, optionally ``priority``, ``gain``, ``jacobian``)."""

    def __init__(self, source):
        _adopt(self, source, "error")

    weight = property(lambda self: float(getattr(self.source, "weight", 1.0)))
    priority = property(lambda self: getattr(self.source, "priority", "soft"))
    gain = property(lambda self: float(getattr(self.source, "gain", 1.0)))


def _adopt(wrapper, source, method: str) -> None:
    """``wrapper`` stands for ``source``: its name, its definition ``method`` and its
    ``jacobian`` when it has one."""
    wrapper.source, wrapper.name = source, object_name(source)
    setattr(wrapper, method, getattr(source, method))
    if callable(getattr(source, "jacobian", None)):
        wrapper.jacobian = source.jacobian


@runtime_checkable
class UserLimit(Protocol):
    """The older form of a limit: ``inequalities(robot, q, dt)`` returns (G (k, n_dof), h (k,)) as
    numpy arrays meaning ``G @ dq <= h`` for the step dq taken from q (rad and m) over dt (s); an
    optional ``name`` labels it in step results (default: its class name)."""

    def inequalities(self, robot, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        ...


def _defines(obj, base: type, method: str) -> bool:
    return getattr(type(obj), method, None) is not getattr(base, method) or method in vars(obj)


def as_limit(obj) -> Limit:
    """``obj`` as a Limit of this protocol (an older form wrapped), or ConfigError naming what it lacks."""
    if isinstance(obj, Limit):
        if _defines(obj, Limit, "constraint") or _defines(obj, Limit, "qp_rows"):
            return obj
        if _defines(obj, Limit, "inequalities"):  # a subclass that gives the older form only
            return InequalitiesLimit(obj)
    else:
        if callable(getattr(obj, "constraint", None)):
            return _DuckLimit(obj)
        if callable(getattr(obj, "inequalities", None)):
            return InequalitiesLimit(obj)
    raise ConfigError(f"limit {object_name(obj)!r} has no constraint(robot, q) (nor qp_rows(step), nor the older "
                      f"inequalities(robot, q, dt)); got {obj!r}")


def as_task(obj) -> Task:
    """``obj`` as a Task of this protocol (an older form wrapped), or ConfigError naming what it lacks."""
    if isinstance(obj, Task) and (_defines(obj, Task, "error") or _defines(obj, Task, "qp_rows")):
        task = obj
    elif not isinstance(obj, Task) and callable(getattr(obj, "error", None)):
        task = _DuckTask(obj)
    elif not isinstance(obj, Task) and callable(getattr(obj, "residual", None)) and hasattr(obj, "weight"):
        task = ResidualTask(obj)
    else:
        raise ConfigError(f"task {object_name(obj)!r} has no error(robot, q) (nor qp_rows(step), nor the older "
                          f"residual(robot, q, dt) with a weight); got {obj!r}")
    if task.priority not in ("soft", "hard"):
        raise ConfigError(f"task {task.name!r}: priority must be soft or hard, got {task.priority!r}")
    return task


def as_rows(out, label: str = "", n_dof: int | None = None, what: str = "qp_rows") -> Rows:
    """A hook's answer as Rows, checked when ``n_dof`` is given: finite, G (k, n_dof), h (k,);
    InputError naming ``label`` (e.g. "limit 'x'") and the method ``what``."""
    if isinstance(out, Rows):
        rows = out
    else:
        g, h = out
        rows = Rows(np.atleast_2d(np.asarray(g, float)), np.atleast_1d(np.asarray(h, float)))
    if n_dof is not None:
        g, h = rows.G, rows.h
        if g.shape != (len(h), n_dof) or h.ndim != 1:
            letters = ("A", "b") if label.startswith("task") else ("G", "h")
            raise InputError(f"{label}: {what} must return {letters[0]} of shape (k, {n_dof}) and "
                             f"{letters[1]} of shape (k,), got {g.shape} and {h.shape}")
        if not (np.isfinite(g).all() and np.isfinite(h).all()):
            raise InputError(f"{label}: {what} returned a value that is not finite (NaN or inf) at this step's q: "
                             "check its definition there")
    return rows


def remove_object(items: list, item, kind: str) -> None:
    """Remove ``item`` itself (or the adapter of it; not an equal one) from ``items``; ConfigError
    naming ``kind`` ("limit", "task") if absent."""
    for i, mine in enumerate(items):
        if mine is item or getattr(mine, "source", None) is item:
            del items[i]
            return
    raise ConfigError(f"{kind} {object_name(item)!r} is not one of this controller's {kind}s")


def defining_method(obj) -> str:
    """The method of ``obj`` (a Limit or Task of this protocol) whose numbers its rows come from,
    for errors: its own ``qp_rows``, an older form's (``inequalities``, ``residual``), else its
    definition (``constraint``, ``error``)."""
    method = getattr(obj, "method", None)
    if method is not None:
        return method
    base = Limit if isinstance(obj, Limit) else Task
    if _defines(obj, base, "qp_rows"):
        return "qp_rows"
    return "constraint" if base is Limit else "error"


def object_name(obj) -> str:
    """The name a limit or task is reported by (its ``name``, else its class name)."""
    return str(getattr(obj, "name", type(obj).__name__))
