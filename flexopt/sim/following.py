"""Whether a step followed the surgeon, and what the actuators did (units: m, Pa, N).

A step whose tip, recorded for that step after the plant moved, lies more than the problem's
``tip_tolerance`` from the step's reference could not follow it: its status is joined with
``cannot_follow:REASON`` (flexopt.control.priorities.join_status), REASON the first that holds of

- ``chamber_limit``: a chamber (tendon) of the command is at an end of its strain range (within
  :data:`STRAIN_TOLERANCE`): the module cannot bend or stretch further that way;
- ``pressure_limit``: a pressure the command needs is at 0 or at its maximum (a tension at its
  maximum), or past it and clipped there (within :data:`FORCE_TOLERANCE` of the maximum): the actuators cannot make
  more of it (on a loaded body, the feedforward asks for more than the chambers give);
- ``sag``: the plant's tip lies more than the tolerance from the commanded arc's, or the
  commanded arc's tip is within the tolerance: the body does not take the commanded shape (its
  weight, its lag);
- ``command``: the body is on the commanded arc and that arc misses the reference (the
  controller's other limits, its rates; the step's own status says which gave way).

The tip error is the step's own: the status of step k describes step k.
"""
from __future__ import annotations

import numpy as np

from ..control.limits.pressure import MARGIN
from ..control.priorities import join_status

#: The reason's stem: a status reason reads "cannot_follow:sag".
CANNOT_FOLLOW = "cannot_follow"
#: The reasons, in the order they are tried.
REASONS = ("chamber_limit", "pressure_limit", "sag", "command")
#: How near an end of its strain range a chamber counts as at it (strain, dimensionless).
STRAIN_TOLERANCE = 1e-6
#: How near 0 or the maximum a force counts as at it, as a fraction of the maximum (twice the
#: margin the controller keeps from each end, limits.pressure.MARGIN).
FORCE_TOLERANCE = 2 * MARGIN


def follow_reason(tip_error: float, commanded_error: float, actuation_error: float, tolerance: float,
                  spec=None, chamber_strain: np.ndarray | None = None,
                  forces: np.ndarray | None = None) -> str | None:
    """The reason a step did not follow (module docstring), or None when its ``tip_error`` (m)
    is within ``tolerance`` (m); ``commanded_error`` (m): the commanded arc's tip from the
    reference, ``actuation_error`` (m): from the plant's tip; ``spec`` (ActuationSpec or None), the command's ``chamber_strain`` (M, n) and the
    ``forces`` (M, n) it needs (Pa or N, before clipping)."""
    if not tip_error > tolerance:
        return None
    if spec is not None:
        lo, hi = spec.strain
        if np.any((chamber_strain <= lo + STRAIN_TOLERANCE) | (chamber_strain >= hi - STRAIN_TOLERANCE)):
            return "chamber_limit"
        top = spec.max_force
        # a tendon at 0 is the slackest of its module (the least tensions): not a limit reached
        empty = forces <= FORCE_TOLERANCE * top if spec.type == "pneumatic" else False
        if np.any(empty | (forces >= (1 - FORCE_TOLERANCE) * top)):
            return "pressure_limit"
    return "sag" if commanded_error <= tolerance or actuation_error > tolerance else "command"


def honest_status(status: str, reason: str | None) -> str:
    """The step's ``status`` with ``cannot_follow:REASON`` joined when ``reason`` is given."""
    return status if reason is None else join_status(status, f"{CANNOT_FOLLOW}:{reason}")
