"""Limits of the body QP (SI units): the built-ins, one concept a module, each a
:class:`~flexopt.control.protocol.Limit`; and checks of a configuration against the robot's limits."""
from __future__ import annotations

import math

import numpy as np

from ...robot import Robot
from ...robot.actuation import bend_within_range, strain_excess
from ..protocol import Limit, UserLimit
from .arm import OutsideLimit
from .bounds import StepBounds, rate_bounds
from .chambers import ChamberLimit
from .polygon import BendingLimit, TiltLimit
from .slip import TrocarSlipLimit
from .tube import TubeLimit

__all__ = ["BendingLimit", "ChamberLimit", "Limit", "OutsideLimit", "StepBounds", "TiltLimit", "TrocarSlipLimit", "TubeLimit",
           "UserLimit", "active_limits", "limit_violation", "project_to_limits", "rate_bounds"]

try:  # np.clip's ufunc, without np.clip's Python wrapper: the same numbers, a few us less a step
    from numpy._core.umath import clip
except ImportError:  # numpy < 2
    from numpy.core.umath import clip


def limit_violation(robot: Robot, q: np.ndarray) -> float:
    """Largest violation of any hard limit at q (0 inside): box in q's units, circles in rad, an
    actuated model's chambers (in place of its bending circles) in strain."""
    layout = robot.layout
    box = max(float((robot.lower - q).max()), float((q - robot.upper).max()))
    bx, by = layout.bending_columns
    if robot.actuation is None:
        bend = float(np.hypot(q[bx], q[by]).max()) - robot.max_bending
    else:
        bend = strain_excess(robot.actuation, robot.rest_length, q[layout.bending], q[layout.lengths])
    if layout.pivot:
        ix, iy = layout.pivot
        tilt = math.hypot(q[ix], q[iy]) - robot.max_pivot
    else:
        tilt = 0.0
    return max(box, bend, tilt, 0.0)


def project_to_limits(robot: Robot, q: np.ndarray) -> np.ndarray:
    """The nearest-by-coordinates configuration inside every hard limit (clip the box, shrink
    bending and tilt vectors radially onto their circles; on an actuated model each module's
    length clipped to its chambers' range and its bending vector shrunk radially until every
    chamber is in range, ``actuation.bend_within_range``)."""
    out = clip(q, robot.lower, robot.upper)
    layout = robot.layout
    if layout.pivot:
        ix, iy = layout.pivot
        norm = np.hypot(out[ix], out[iy])
        if norm > robot.max_pivot:
            scale = robot.max_pivot / norm
            out[ix], out[iy] = out[ix] * scale, out[iy] * scale
    if robot.actuation is not None:  # the chambers bound the bend in place of the circles
        _chambers_in_range(robot, out)
        return out
    # the modules' circles at once (disjoint pairs: the same numbers as one circle at a time)
    bx, by = layout.bending_columns
    x, y = out[bx], out[by]
    norm = np.hypot(x, y)
    over = norm > robot.max_bending
    if over.any():
        scale = robot.max_bending / norm[over]
        out[bx[over]], out[by[over]] = x[over] * scale, y[over] * scale
    return out


def _chambers_in_range(robot: Robot, q: np.ndarray) -> None:
    """Put every chamber of q (inside its box) in its strain range, in place."""
    spec, layout = robot.actuation, robot.layout
    shortest, longest = spec.length_range(robot.rest_length)
    lengths = np.clip(q[layout.lengths], shortest, longest)
    q[layout.lengths] = lengths
    q[layout.bending] = bend_within_range(spec, robot.rest_length, q[layout.bending], lengths)


def active_limits(names: list[str], lb: np.ndarray, ub: np.ndarray, G: np.ndarray, h: np.ndarray,
                  row_names: list[str], dq: np.ndarray, tol: float = 1e-9) -> list[str]:
    """Names of the limits that bind the step dq: coordinates at a bound (by their names), then
    the distinct limits with a row of G dq <= h at its value."""
    bound = dq <= lb + tol
    bound |= dq >= ub - tol
    at_bound = [names[j] for j in bound.nonzero()[0].tolist()] if bound.any() else []
    binding = (h - G.dot(dq) <= tol).nonzero()[0].tolist()
    return at_bound + sorted({row_names[i] for i in binding}) if binding else at_bound
