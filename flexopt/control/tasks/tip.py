"""The surgeon's tip tasks: the tip moves by the commanded step (paper §5.1, the primary task), and
its frame turns toward a commanded direction or orientation (paper §6.2: the retraction aligns the
tip with the path's tangent)."""
from __future__ import annotations

from ..protocol import Task


class TipTask(Task):
    """J_tip dq = v dt (m): the tip follows the surgeon's command exactly (hard level), or the
    largest feasible fraction alpha of it when the hard limits forbid the whole (the fallback)."""

    name = "tip"
    compiled = True
    #: The rows the tip-scaling stage scales by alpha (J_tip dq = alpha v dt).
    scalable = True

    def qp_rows(self, ctx):
        return ctx.J_tip, ctx.input("tip_step", 3)


class _TurnTask(Task):
    """A task of the step's orientation command (orientation.TipTurn), of the kind ``name``."""

    compiled = True

    def present(self, state) -> bool:
        """Whether the step's command is of this kind (TipTurn.task)."""
        return state.turn is not None and state.turn.task == self.name


class TipOrientationTask(_TurnTask):
    """W_tip dq = r (rad, world axes): the tip's frame turns by the rotation vector r of this step
    (flexopt.control.orientation.rotation_step), 3 rows: the full 6-D tip pose with the tip task."""

    name = "orientation"

    def qp_rows(self, ctx):
        return ctx.input("W_tip", 3, ctx.n_dof), ctx.input("tip_rotation", 3)


class TipDirectionTask(_TurnTask):
    """N' W_tip dq = N' r (rad): the tip's tangent t (the z axis of its frame) turns by the rotation
    vector r (normal to t), N the frame's x and y axes. Turning about t itself leaves t where it
    is, so 2 rows: the tangent has 2 degrees of freedom."""

    name = "direction"

    def qp_rows(self, ctx):
        normals = ctx.input("R_tip", 3, 3)[:, :2]
        return normals.T @ ctx.input("W_tip", 3, ctx.n_dof), normals.T @ ctx.input("tip_rotation", 3)
