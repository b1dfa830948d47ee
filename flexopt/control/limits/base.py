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

from ...errors import ConfigError


class Limit:
    """A built-in limit: ``name``, ``rows(ctx) -> (G, h)`` symbolic in a StepContext, and the
    name of each row for reports (``labels``; the limit's name by default)."""

    name = "limit"

    def rows(self, ctx) -> tuple[ca.SX, ca.SX]:
        raise NotImplementedError

    def labels(self, layout, n_rows: int) -> list[str]:
        return [self.name] * n_rows

    def inequalities(self, robot, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The same rows as numbers at q, as a user limit gives them (the extension point's
        signature): for the limits that need q and the robot's constants only; one that needs
        the learned model (the tube) raises ConfigError."""
        from ..context import StepContext

        ctx = StepContext(robot.layout, ())
        g, h = self.rows(ctx)
        constants = {"q": q, "max_pivot": robot.max_pivot, "max_bending": robot.max_bending,
                     "radius": robot.radius, "length_scale": robot.rest_length}
        missing = [name for name in ctx.inputs if name not in constants]
        if missing:
            raise ConfigError(f"limit {self.name!r} needs the step's {', '.join(missing)}: it is a "
                              "limit of the controller's step, not of q alone")
        fun = ca.Function(self.name, list(ctx.inputs.values()), [ca.densify(g), ca.densify(h)])
        out = fun(*[constants[name] for name in ctx.inputs])
        return np.asarray(out[0]), np.asarray(out[1]).ravel()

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
