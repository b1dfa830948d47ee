"""Hard limits of the body QP (SI units): the built-ins, the extension point, and checks of a
configuration against the robot's limits."""
from __future__ import annotations

import math

import numpy as np

from ...robot import Robot
from .arm import OutsideLimit
from .base import Limit, UserLimit, limit_name
from .bounds import StepBounds, rate_bounds
from .polygon import BendingLimit, TiltLimit
from .tube import TubeLimit

__all__ = ["BendingLimit", "Limit", "OutsideLimit", "StepBounds", "TiltLimit", "TubeLimit", "UserLimit",
           "active_limits", "limit_name", "limit_violation", "project_to_limits", "rate_bounds"]


def _circles(robot: Robot):
    """(index pair, radius) of every round limit: the tilt (none on an arm), then each module's
    bending."""
    layout = robot.layout
    tilt = [(layout.pivot, robot.max_pivot)] if layout.pivot else []
    return tilt + [(tuple(p), robot.max_bending) for p in layout.bending]


def limit_violation(robot: Robot, q: np.ndarray) -> float:
    """Largest violation of any hard limit at q (0 inside): box in q's units, circles in rad."""
    layout = robot.layout
    box = max(float((robot.lower - q).max()), float((q - robot.upper).max()))
    bend = float(np.hypot(q[layout.bending[:, 0]], q[layout.bending[:, 1]]).max()) - robot.max_bending
    tilt = math.hypot(*q[list(layout.pivot)]) - robot.max_pivot if layout.pivot else 0.0
    return max(box, bend, tilt, 0.0)


def project_to_limits(robot: Robot, q: np.ndarray) -> np.ndarray:
    """The nearest-by-coordinates configuration inside every hard limit (clip the box, shrink
    bending and tilt vectors radially onto their circles)."""
    out = np.clip(q, robot.lower, robot.upper)
    for idx, radius in _circles(robot):
        v = out[list(idx)]
        norm = np.hypot(*v)
        if norm > radius:
            out[list(idx)] = v * (radius / norm)
    return out


def active_limits(names: list[str], lb: np.ndarray, ub: np.ndarray, G: np.ndarray, h: np.ndarray,
                  row_names: list[str], dq: np.ndarray, tol: float = 1e-9) -> list[str]:
    """Names of the limits that bind the step dq: coordinates at a bound (by their names), then
    the distinct limits with a row of G dq <= h at its value."""
    at_bound = [names[j] for j in np.flatnonzero((dq <= lb + tol) | (dq >= ub - tol))]
    slack = h - G @ dq
    return at_bound + sorted({row_names[i] for i in np.flatnonzero(slack <= tol)})
