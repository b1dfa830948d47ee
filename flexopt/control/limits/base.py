"""What a limit is: linear inequalities on the step dq that the QP must keep (as pink's limits).

Two kinds share one meaning, ``G dq <= h`` with G of shape (k, n_dof):

- the built-in limits, written once symbolically (:class:`Limit`, ``rows(ctx)``) and compiled
  with the tasks into the step function;
- any object with ``inequalities(robot, q, dt) -> (G, h)`` (numpy), the public extension point
  (:class:`UserLimit` documents it): ``make_controller("qp", robot, limits=[...])``,
  ``ctrl.add_limit(limit)``, ``ctrl.remove_limit(limit)``.

Both are stacked as hard rows by the QP builder; when the hard level is infeasible, the fallback
order of :mod:`flexopt.control.priorities` applies to both, and a limit that had to be relaxed
is named in the step result. Units: the rows' own (m or rad per step).
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np


class Limit:
    """A built-in limit: ``name``, ``rows(ctx) -> (G, h)`` symbolic in a StepContext, and the
    name of each row for reports (``labels``; the limit's name by default)."""

    name = "limit"

    def rows(self, ctx) -> tuple[ca.SX, ca.SX]:
        raise NotImplementedError

    def labels(self, layout, n_rows: int) -> list[str]:
        return [self.name] * n_rows

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


@runtime_checkable
class UserLimit(Protocol):
    """The extension point: ``inequalities(robot, q, dt)`` returns (G (k, n_dof), h (k,)) as
    numpy arrays meaning ``G @ dq <= h`` for the step dq taken from q (rad and m) over dt (s).
    An optional ``name`` attribute labels it in step results (default: its class name)."""

    def inequalities(self, robot, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        ...


def limit_name(limit) -> str:
    """The name a limit is reported by."""
    return str(getattr(limit, "name", type(limit).__name__))
