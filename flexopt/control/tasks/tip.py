"""The surgeon's tip task: the tip moves by the commanded step (paper §5.1, the primary task)."""
from __future__ import annotations

from .base import Task


class TipTask(Task):
    """J_tip dq = v dt (m): the tip follows the surgeon's command exactly (hard level), or the
    largest feasible fraction alpha of it when the hard limits forbid the whole (the fallback)."""

    name = "tip"

    def rows(self, ctx):
        return ctx.J_tip, ctx.input("tip_step", 3)
