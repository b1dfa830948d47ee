"""What a task is: a residual that is linear in the step dq (in the spirit of pink's tasks).

A task is written once, symbolically, in the symbols of a :class:`~flexopt.control.context.
StepContext`; the step function compiles every task of a controller together. Its rows mean
``A dq ~ b`` (metres, or the units its docstring gives): at the hard level as an equality, at the
soft level as the least-squares cost ``weight ||A dq - b||^2``. Where it sits and with which
weight is not the task's business: see :mod:`flexopt.control.priorities`.
"""
from __future__ import annotations

import casadi as ca


class Task:
    """Base class: ``name`` (its key in the priorities and in a QP's blocks) and ``rows``."""

    name = "task"

    def rows(self, ctx) -> tuple[ca.SX, ca.SX]:
        """(A (k, n_dof), b (k,)) of this step, symbolic in ``ctx``'s inputs."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
